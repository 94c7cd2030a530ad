"""Running scenes: :class:`Simulation` orchestrates an engine.

The engine (Rust, ``ifprs._core.Engine``) only steps. A :class:`Simulation`
holds callbacks and writers, each with a schedule (:class:`TimeInterval`,
:class:`IterationInterval`, :class:`WallTimeInterval`); the run loop finds
the next time any schedule fires, lets the engine advance to the first step
boundary at or after it, then runs what is due (at the step's actual time).
The engine's steps never depend on where the loop stops: two runs that differ
only in their output schedule, or a run interrupted by a checkpoint and a
restore, take the same steps and reach the same state bit for bit. Only
``run(until, exact=True)`` shortens the last steps to end exactly on ``until``.
Computation happens with the GIL released and in short slices, so Ctrl-C
stops a run between two steps and leaves a consistent state.
"""

from __future__ import annotations

import math
import time as _time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Optional, Sequence, Union

import pyarrow as pa

from . import _core, rundir
from .errors import OutputError, SceneError
from .progress import Progress
from .scene import Scene, diameter_range
from .writers import scene_writers

SceneLike = Union[Scene, Mapping[str, Any], str, Path]


MAX_THREADS = 4096

# scene lists that record_scenes() blocks collect into
_RECORDERS: list[list] = []


@contextmanager
def record_scenes() -> Iterator[list]:
    """Collects the scene of every :class:`Simulation` built inside the ``with`` block
    (``ifprs verify`` keeps the scenes each verification case ran with its golden output)."""
    got: list = []
    _RECORDERS.append(got)
    try:
        yield got
    finally:
        _RECORDERS.remove(got)


def check_threads(threads: Any) -> Optional[int]:
    """``threads`` as the engine takes it: None (all cores) or an integer 1..MAX_THREADS
    (numpy integers included); anything else is a :class:`SceneError` naming it."""
    if threads is None:
        return None
    if isinstance(threads, bool) or not hasattr(threads, "__index__"):
        raise SceneError(f"threads = {threads!r}: expected a whole number of worker threads from 1 to {MAX_THREADS}, or None for all cores", key="threads", value=threads, limit=f"1..{MAX_THREADS}")
    n = int(threads.__index__())
    if not 1 <= n <= MAX_THREADS:
        raise SceneError(f"threads = {n}: the number of worker threads must be from 1 to {MAX_THREADS} (or None for all cores)", key="threads", value=n, limit=f"1..{MAX_THREADS}")
    return n


# ---------------------------------------------------------------- schedules
class Schedule:
    """When a callback or writer runs."""

    def next_time(self, sim: "Simulation") -> float:  # pragma: no cover - interface
        """Next simulated time at which this schedule must fire (inf if not time-based)."""
        return math.inf

    def steps_to_next(self, sim: "Simulation") -> Optional[int]:
        """Steps until this schedule must fire (None if not step-based)."""
        return None

    def due(self, sim: "Simulation") -> bool:  # pragma: no cover - interface
        raise NotImplementedError

    def mark(self, sim: "Simulation") -> None:
        """Called after the schedule fired."""


@dataclass
class TimeInterval(Schedule):
    """Fires at the first step boundary at or after each multiple of ``interval_s`` simulated
    seconds (the steps are not shortened to land on it: outputs never change the run)."""

    interval_s: float

    def __post_init__(self):
        if not self.interval_s > 0:
            raise SceneError(f"TimeInterval.interval_s = {self.interval_s} must be > 0")
        self._next: Optional[float] = None

    def _ensure(self, sim: "Simulation") -> None:
        if self._next is None:
            self._next = (math.floor(sim.time / self.interval_s + 1e-9) + 1) * self.interval_s

    def next_time(self, sim):
        self._ensure(sim)
        return self._next

    def due(self, sim):
        self._ensure(sim)
        return sim.time >= self._next - 1e-12 * max(1.0, abs(self._next))

    def mark(self, sim):
        self._ensure(sim)
        while self._next <= sim.time + 1e-12 * max(1.0, abs(sim.time)):
            self._next += self.interval_s


@dataclass
class IterationInterval(Schedule):
    """Fires every ``n`` steps."""

    n: int

    def __post_init__(self):
        if self.n < 1:
            raise SceneError(f"IterationInterval.n = {self.n} must be >= 1")

    def steps_to_next(self, sim):
        return self.n - sim.step_count % self.n

    def due(self, sim):
        return sim.step_count % self.n == 0


@dataclass
class WallTimeInterval(Schedule):
    """Fires every ``interval_s`` seconds of wall-clock time."""

    interval_s: float

    def __post_init__(self):
        self._last = _time.perf_counter()

    def due(self, sim):
        return _time.perf_counter() - self._last >= self.interval_s

    def mark(self, sim):
        self._last = _time.perf_counter()


def _as_schedule(every: Union[Schedule, float, int, None], default: Schedule) -> Schedule:
    if every is None:
        return default
    if isinstance(every, Schedule):
        return every
    if isinstance(every, int) and not isinstance(every, bool):
        return IterationInterval(every)
    return TimeInterval(float(every))


@dataclass
class _Hook:
    fn: Callable[["Simulation"], Any]
    schedule: Schedule
    name: str


@dataclass
class StepReport:
    """What the engine reported for the last step."""

    time_s: float
    step: int
    dt_s: float
    data: dict

    def __getitem__(self, key: str) -> Any:
        return self.data[key]


# ------------------------------------------------------------- simulation
class Simulation:
    """A scene being simulated.

    >>> sim = Simulation(scene)                # doctest: +SKIP
    >>> sim.run(until=1.0, progress=True)      # doctest: +SKIP
    >>> sim.particles().to_pandas()            # doctest: +SKIP

    ``scene`` is a :class:`~ifprs.scene.Scene`, a dict with the same
    structure, or a path to a TOML file. ``threads`` sets the number of
    worker threads (default: all cores); results do not depend on it beyond
    floating-point reduction order. To switch off the fluid-force terms a
    probe run finds negligible, prune the scene first
    (``scene, notes = ifprs.prune(scene, probe_s)``, what ``ifprs run --auto-off``
    does) and simulate the pruned scene.
    """

    def __init__(self, scene: SceneLike, *, threads: Optional[int] = None, _engine: Any = None):
        threads = check_threads(threads)
        if isinstance(scene, (str, Path)):
            scene = Scene.load(scene)
        elif not isinstance(scene, Scene):
            scene = Scene(scene)
        self.scene: Scene = scene
        self._engine = _engine if _engine is not None else _core.Engine(scene.to_toml(), scene.hash(), threads)
        for r in _RECORDERS:
            r.append(scene)
        self._callbacks: list[_Hook] = []
        self._writers: list[_Hook] = []
        self._last_report: Optional[dict] = None
        self._callback_errors: list[BaseException] = []
        self._stopped: Optional[str] = None
        # (run directory, checkpoint record) of a simulation made by resume()
        self._resumed_from: Optional[tuple[Path, dict]] = None

    # -- state ---------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return self._engine.time

    @property
    def step_count(self) -> int:
        """Number of fluid (outer) steps taken."""
        return self._engine.step_count

    @property
    def stopped(self) -> Optional[str]:
        """Why the run stopped before its end where the scene says so (a particle left the
        fluid grid with ``fluid.particles_leaving = "stop"``), or None. A stopped
        simulation takes no more steps: :meth:`run` and :meth:`step` return at once."""
        return self._stopped

    @property
    def last_report(self) -> Optional[dict]:
        """Diagnostics of the last step (momentum balance, Courant number, sub-steps, ...)."""
        return self._last_report

    def insertion_report(self) -> list[dict]:
        """What each inserter of the scene delivered so far against what it was set to.

        Per ``insertion[i]``: ``set_rate_kg_s``, ``active_s`` (its time window so far),
        ``expected_kg`` (rate times that window), ``delivered_kg`` and ``particles``,
        ``owed_kg`` (mass it could not place yet) and ``warning`` (None, or why the delivery
        fell short of the set rate by more than 5 % and more than one rock)."""

        out = []
        mats = {m["name"]: m for m in self.scene["materials"]}
        for i, (ins, (n, kg, owed)) in enumerate(zip(self.scene["insertion"], self._engine.insertion_totals())):
            active = max(0.0, min(ins["end_s"], self.time) - ins["start_s"])
            expected = ins["mass_rate_kg_s"] * active
            d_max = diameter_range(ins["diameter"])[1]
            rock_kg = mats[ins["material"]]["density_kg_m3"] * math.pi / 6.0 * d_max**3
            warning = None
            if expected > 0 and kg < 0.95 * expected - rock_kg:
                warning = (
                    f"insertion[{i}] delivered {kg:.4g} kg in {active:.4g} s, {100 * kg / expected:.3g} % of the "
                    f"{expected:.4g} kg its mass_rate_kg_s = {ins['mass_rate_kg_s']:g} sets: its region has no room "
                    "for the rocks at that rate (a larger insertion.region, a lower mass_rate_kg_s, or a region inside the walls)"
                )
            out.append(dict(index=i, set_rate_kg_s=ins["mass_rate_kg_s"], active_s=active, expected_kg=expected, delivered_kg=kg, particles=n, owed_kg=owed, warning=warning))
        return out

    def info(self) -> dict:
        """Resolved parameters, counts, predicted cost and warnings."""
        return self._engine.info()

    def phase_times(self) -> dict[str, float]:
        """Wall time [s] since the engine was built in each timed phase of a step:
        ``fluid.<phase>`` (predictor, poisson solve, ...), ``coupling.spread``,
        ``coupling.sample + forces`` and ``dem.<phase>`` (integrate, neighbour
        lists, pair contacts, walls + gather). Differences over a stretch of
        steps give that stretch's breakdown (``benches/coupled_step.py``)."""
        return dict(self._engine.phase_times())

    # -- hooks ----------------------------------------------------------
    def add_callback(self, fn: Callable[["Simulation"], Any], every: Union[Schedule, float, int, None] = None, name: Optional[str] = None) -> None:
        """Runs ``fn(sim)`` on a schedule (default: every step). Exceptions raised
        in a callback stop the run after the current step and are re-raised."""
        self._callbacks.append(_Hook(fn, _as_schedule(every, IterationInterval(1)), name or getattr(fn, "__name__", "callback")))

    def add_writer(self, writer: Any, every: Union[Schedule, float, int, None] = None) -> None:
        """Adds an output writer (an object with ``write(sim)`` and ``close()``)."""
        self._writers.append(_Hook(writer.write, _as_schedule(every, TimeInterval(self.scene["output"]["every_s"])), type(writer).__name__))
        self._writer_objects = getattr(self, "_writer_objects", []) + [writer]

    # -- stepping -------------------------------------------------------
    def pressure_system(self) -> bytes:
        """Takes one step and returns that step's pressure-Poisson system (operator,
        right-hand side and tolerance) in the binary format of the Rust
        ``ifprs_fvm::PressureSystem`` (read by ``benches/pressure_solve.rs`` and the
        HYPRE driver ``benches/peers/hypre``). The step itself is an ordinary step."""
        self._engine.capture_pressure_system()
        for _ in range(100):
            self.step(1)
            data = self._engine.captured_pressure_system()
            if data is not None:
                return data
        raise SceneError("pressure_system(): no step with a non-zero velocity scale in 100 steps (the fluid is at rest)")

    def step(self, n: int = 1) -> StepReport:
        """Advances ``n`` fluid steps (each with its DEM sub-cycles)."""
        if n < 1:
            raise SceneError(f"step(n={n}): n must be >= 1")
        rep = self._engine.advance(n, math.inf, math.inf)
        self._stopped = rep.get("stopped")
        if rep["steps"] > 0:
            self._last_report = rep
            self._run_hooks(force=False)
        return StepReport(self.time, self.step_count, rep.get("dt_s", float("nan")), rep)

    def run(
        self,
        until: Optional[float] = None,
        *,
        progress: bool = True,
        callbacks: Sequence[Callable[["Simulation"], Any]] = (),
        every: Union[Schedule, float, int, None] = None,
        writers: Iterable[Any] = (),
        exact: bool = False,
        out: Optional[Union[str, Path]] = None,
        mode: str = "new",
    ) -> "Simulation":
        """Runs until simulated time ``until`` [s] (default: the scene's ``time.end_s``).

        The run stops at the first step boundary at or after ``until``, so that
        ``run(until=a); run(until=b)``, a checkpoint and restore in between, or other
        output schedules take the same steps as one ``run(until=b)``. ``exact=True``
        shortens the last steps (to no less than half a step) to end exactly on
        ``until``; the steps after that differ from an uninterrupted run.
        ``callbacks`` run on ``every`` (a schedule, a float in seconds, or an int in
        steps; default every step). Ctrl-C stops between two steps and raises
        ``KeyboardInterrupt`` with the simulation in a consistent state.
        ``out``: a run directory; the scene is saved there (``scene.toml``) and the
        writers its ``[output]`` table asks for write there on its ``output.every_s``
        schedule (:func:`ifprs.writers.scene_writers`; ``mode`` as for the writers:
        ``"new"`` refuses a directory that holds another run's snapshots); unless
        ``output.checkpoint = false`` the run keeps its last checkpoint there (at the end,
        on Ctrl-C, every ``output.checkpoint_every_s``), from which :meth:`resume`
        continues. A scene with ``fluid.particles_leaving = "stop"`` ends the run early when a
        particle leaves the fluid grid: the run returns at that step boundary and
        :attr:`stopped` says which particle left where.
        """
        t_end = float(self.scene["time"]["end_s"] if until is None else until)
        if not math.isfinite(t_end):
            raise SceneError(f"run(until={until}): until must be a finite time in seconds")
        # a run stops at the first step boundary at or after its until, so the time may lie up to
        # one step past an until asked for before: only an until further back is a mistake
        last_dt = (self._last_report or {}).get("dt_s", 0.0) or 0.0
        if t_end < self.time - last_dt - 1e-12 * max(1.0, abs(self.time)):
            raise SceneError(f"run(until={t_end:g}): the simulation is already at t = {self.time:g} s; until must be a later time")
        for cb in callbacks:
            self.add_callback(cb, every)
        checkpoints, checkpoint_hook = None, None
        if out is not None:
            here = self._resumed_from is not None and self._resumed_from[0] == Path(out).resolve()
            own = scene_writers(self.scene, out, "append" if here else mode)
            if here:
                rundir.rewind(own, self._resumed_from[1])
                self._resumed_from = None
            writers = list(writers) + own
            Path(out).mkdir(parents=True, exist_ok=True)
            self.scene.save(Path(out) / "scene.toml")
            if self.scene["output"]["checkpoint"]:
                checkpoints = rundir.RunCheckpoints(out, own)
                every_s = self.scene["output"].get("checkpoint_every_s")
                if every_s:
                    # a callback: runs after the writers of the same step, never on the initial state
                    checkpoint_hook = _Hook(checkpoints.write, TimeInterval(every_s), "checkpoint")
                    self._callbacks.append(checkpoint_hook)
        for w in writers:
            self.add_writer(w)
        bar = Progress(self.time, t_end, steps_start=self.step_count) if progress else None
        failed = False
        try:
            self._run_hooks(force=False, initial=True)
            while self.time < t_end - 1e-12 * max(1.0, abs(t_end)):
                hooks = self._callbacks + self._writers
                target = min([t_end] + [h.schedule.next_time(self) for h in hooks])
                # a step-based hook stops the slice on its step (else it would fire only
                # when a slice happened to end on it)
                steps = min([2**62] + [n for n in (h.schedule.steps_to_next(self) for h in hooks) if n is not None])
                # Compute in slices of ~0.25 s wall time with the GIL released; between
                # slices Python handles signals (Ctrl-C) at a step boundary.
                rep = self._engine.advance(steps, target, 0.25, t_end if exact else math.inf)
                self._stopped = rep.get("stopped")
                if rep["steps"] > 0:
                    self._last_report = rep
                    self._run_hooks(force=False)
                if bar is not None:
                    bar.update(self.time, self.step_count)
                if self._stopped is not None:
                    break
        except KeyboardInterrupt:
            raise
        except BaseException:
            failed = True
            raise
        finally:
            if bar is not None:
                bar.close(self.time, self.step_count)
            if checkpoint_hook is not None:
                self._callbacks.remove(checkpoint_hook)
            if checkpoints is not None and not failed:
                checkpoints.write(self)  # at the end, and on Ctrl-C (the state is between two steps)
        return self

    def _run_hooks(self, force: bool, initial: bool = False) -> None:
        for h in self._writers + self._callbacks:
            if initial and not isinstance(h.schedule, TimeInterval):
                continue
            if initial:
                # write the initial state once for time-based writers
                if h in self._writers and self.step_count == 0:
                    h.fn(self)
                continue
            if force or h.schedule.due(self):
                h.fn(self)
                h.schedule.mark(self)

    def close(self) -> None:
        """Closes all writers (flushes their files)."""
        for w in getattr(self, "_writer_objects", []):
            w.close()

    # -- snapshots ------------------------------------------------------
    def particles(self, forces: bool = False) -> pa.Table:
        """Particle snapshot as a ``pyarrow.Table`` that shares the engine's memory.

        Columns (SI, units in field metadata): id, x, y, z, u, v, w, omega_x,
        omega_y, omega_z, diameter, density, and with a fluid u_f, v_f, w_f
        (undisturbed fluid velocity at the particle) and alpha_f (fluid
        fraction at the particle); with ``forces=True`` also the force
        components. Schema metadata: time_s, step, scene_hash, engine_version.
        """
        return _table(self._engine.particles_batch(forces))

    def fields(self) -> pa.Table:
        """Fluid field snapshot (cell centres, velocity, pressure, alpha_c, solid mask)."""
        return _table(self._engine.fields_batch())

    # -- checkpoints ----------------------------------------------------
    def checkpoint(self, path: Union[str, Path]) -> Path:
        """Writes a checkpoint from which :meth:`restore` continues bit for bit.

        The file holds the scene and the complete engine state (particles,
        contact history, fluid fields and time-stepping history, inserter
        generators, ...); a run restored with the same number of threads
        continues exactly as if it had not stopped. Callbacks, writers and
        progress bars are Python-side and not saved.
        """
        p = Path(path)
        if p.is_dir():
            raise OutputError(f"checkpoint({str(path)!r}): is a directory; give a file path (e.g. {str(p / 'run.ifprs-checkpoint')!r})")
        if not p.parent.is_dir():
            raise OutputError(f"checkpoint({str(path)!r}): the directory {str(p.parent)!r} does not exist (create it first)")
        data = self._engine.checkpoint()
        tmp = p.with_suffix(p.suffix + ".tmp")
        try:
            tmp.write_bytes(data)
            tmp.replace(p)
        except BaseException as e:  # a full disk, or Ctrl-C while writing: no temporary stays
            tmp.unlink(missing_ok=True)
            if isinstance(e, OSError):
                raise OutputError(f"checkpoint({str(path)!r}): cannot write it: {e.strerror or e}") from e
            raise
        return p

    @classmethod
    def restore(cls, path: Union[str, Path], *, threads: Optional[int] = None) -> "Simulation":
        """Continues a run from a checkpoint written by :meth:`checkpoint`.

        Use the thread count of the saved run for a bit-for-bit continuation.
        A truncated, corrupted or foreign file raises
        :class:`~ifprs.errors.OutputError`.
        """
        try:
            data = Path(path).read_bytes()
        except OSError as e:
            raise OutputError(f"cannot read checkpoint {path}: {e}") from e
        engine = _core.Engine.from_checkpoint(data, threads)
        scene = Scene.from_toml(engine.scene_toml())
        sim = cls(scene, threads=threads, _engine=engine)
        if engine.step_count > 0:
            sim._last_report = engine.last_report()
        return sim

    @classmethod
    def resume(cls, directory: Union[str, Path], *, threads: Optional[int] = None) -> "Simulation":
        """Continues the run of the run directory ``directory`` from its last checkpoint
        (what ``ifprs run --resume`` does): the next ``run(out=directory)`` drops the
        snapshots written after that checkpoint (a killed run's) and appends to the
        series, so that the series is the uninterrupted run's bit for bit (with the
        saved run's ``threads``, recorded in the checkpoint). Raises
        :class:`~ifprs.errors.OutputError` when the directory holds no checkpoint."""
        path, meta = rundir.latest_checkpoint(directory)
        sim = cls.restore(path, threads=threads)
        sim._resumed_from = (Path(directory).resolve(), meta)
        return sim


def _table(batch: Any) -> pa.Table:
    rb = pa.record_batch(batch)
    return pa.Table.from_batches([rb])


__all__ = ["Simulation", "TimeInterval", "IterationInterval", "WallTimeInterval", "StepReport"]
