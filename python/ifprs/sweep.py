"""Parameter sweeps through Dask (``ifprs sweep sweep.toml [--scheduler ADDRESS]``).

A sweep file names a preset (or a scene file), fixed arguments, a grid of
values whose Cartesian product is run, and extra single cases:

.. code-block:: toml

    name = "ifp-study"
    preset = "inclined_fall_pipe"     # a function of ifprs.scenes, or give scene = "file.toml"
    output = "runs/ifp-study"
    until_s = 5.0

    [fixed]
    seed = 1

    [grid]
    angle_deg = [30, 45, 60, 75, 90]
    n_particles = [275, 550]
    cd_factor = [1.0, 3.0]

    [[extra]]
    angle_deg = 90
    n_particles = 550
    cd_factor = 2.0

Every case runs as one Dask task: on a local cluster by default (one worker
per core, one engine thread per worker), or on the cluster whose scheduler
address is given, so the same command scales to many machines. Each task
writes what its scene's ``[output]`` table asks for to ``output/<case>/``
(``scene.toml``, ``parquet/``, ``vtk/``; ``snapshot_every_s`` in the sweep sets
``output.every_s`` of every case, and ``checkpoints = true`` keeps each case's last
checkpoint, which a sweep does not by default; an ``[analysis]`` table sets the
measurement, e.g. ``test_length_m`` for a pipe scaled from the lab's) and returns a
summary row (parameters, wall time, cost per simulated second, and for pipe
scenes the steady mean speed, production, cluster statistics and flow
class). Rows are collected into ``output/summary.parquet``, rewritten after
every finished case; ``--resume`` skips the cases that already have an ``ok``
row there, so a long study can be stopped and continued. A failing case
does not stop the others: its row carries ``status = "failed"`` and the
error, and the command reports it with its scene.

A case may set ``label = "..."``: the label is then the case's name (its
output directory and summary row) in place of the list of its parameters,
and it never reaches the scene. Two cases with the same name are refused.
"""

from __future__ import annotations

import itertools
import json
import shutil
import time
import tomllib
import traceback
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

import pyarrow as pa
import pyarrow.parquet as pq

from . import analysis as an
from . import scenes
from .errors import SceneError
from .scene import Scene
from .simulation import Simulation

ALLOWED_KEYS = {"name", "preset", "scene", "output", "until_s", "fixed", "pinned", "grid", "extra", "snapshot_every_s", "threads_per_case", "checkpoints", "analysis"}
#: Keys of a sweep's ``[analysis]`` table: the measurement's settings of the pipe summary
#: (``test_length_m``: the test section, default the lab's 1.44 m; ``window_s``: the steady
#: window's smoothing, default 0.1 s; a pipe scaled from the lab needs its own).
ANALYSIS_KEYS = {"test_length_m", "window_s"}


def load_sweep(path: str | Path) -> dict:
    """Reads and checks a sweep file."""
    p = Path(path)
    try:
        spec = tomllib.loads(p.read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise SceneError(f"sweep file {p}: {e}") from e
    return check_sweep(spec, base=p.parent)


def check_sweep(spec: dict, base: Path = Path(".")) -> dict:
    unknown = sorted(set(spec) - ALLOWED_KEYS)
    if unknown:
        raise SceneError(f"unknown key '{unknown[0]}' in the sweep file; allowed keys: {', '.join(sorted(ALLOWED_KEYS))}")
    if ("preset" in spec) == ("scene" in spec):
        raise SceneError("sweep: give exactly one of 'preset' (a function of ifprs.scenes) or 'scene' (a scene file)")
    if "preset" in spec:

        if not callable(getattr(scenes, spec["preset"], None)) or spec["preset"].startswith("_"):
            raise SceneError(f"sweep.preset = {spec['preset']!r} is not a preset of ifprs.scenes")
    out = dict(spec)
    out.setdefault("name", "sweep")
    out.setdefault("output", f"runs/{out['name']}")
    out.setdefault("fixed", {})
    # ``[pinned]``: values given to every case like ``[fixed]`` but left out of the case
    # names, so a study whose record was run with a preset default can keep that value
    # when the default changes (its cases keep their names and their scenes)
    out.setdefault("pinned", {})
    if not isinstance(out["pinned"], dict):
        raise SceneError("sweep.pinned must be a table of preset arguments (or dotted scene keys)")
    clash = sorted(set(out["pinned"]) & set(out["fixed"]))
    if clash:
        raise SceneError(f"sweep: '{clash[0]}' is both pinned and fixed; give it in one of them")
    out.setdefault("grid", {})
    out.setdefault("extra", [])
    out.setdefault("threads_per_case", 1)
    for k, v in out["grid"].items():
        if not isinstance(v, list) or not v:
            raise SceneError(f"sweep.grid.{k} must be a non-empty list of values")
    out.setdefault("analysis", {})
    bad = sorted(set(out["analysis"]) - ANALYSIS_KEYS)
    if bad:
        raise SceneError(f"unknown key 'analysis.{bad[0]}' in the sweep file; allowed: {', '.join(sorted(ANALYSIS_KEYS))}")
    for k, what in (("test_length_m", "length in metres"), ("window_s", "time in seconds")):
        v = out["analysis"].get(k)
        if v is not None and not (isinstance(v, (int, float)) and v > 0):
            raise SceneError(f"sweep.analysis.{k} = {v!r} must be a positive {what}")
    if "until_s" in out and not (isinstance(out["until_s"], (int, float)) and out["until_s"] > 0):
        raise SceneError(f"sweep.until_s = {out['until_s']!r} must be a positive time in seconds")
    if "scene" in out:
        out["scene"] = str((base / out["scene"]).resolve())
    return out


def cases(spec: dict) -> list[dict]:
    """The parameter sets of a sweep: the grid's Cartesian product, then the extras."""
    keys = list(spec["grid"])
    combos = [dict(zip(keys, vals)) for vals in itertools.product(*(spec["grid"][k] for k in keys))] if keys else []
    out = [{**spec["fixed"], **c} for c in combos] + [{**spec["fixed"], **e} for e in spec["extra"]]
    if not out:
        out = [dict(spec["fixed"])]
    seen: dict[str, dict] = {}
    for p in out:
        name = case_name(p)
        if name in seen:  # both would write the same output directory
            raise SceneError(f"sweep: two cases have the name {name!r} ({seen[name]} and {p}); give each a distinct 'label'")
        seen[name] = p
    return out


def select_cases(todo: list[dict], only: Sequence[str]) -> list[dict]:
    """The cases whose parameters match every filter of ``only``: ``KEY=VALUE``
    (the case sets KEY to VALUE) or ``KEY!=VALUE`` (it does not; a case that
    leaves KEY unset passes). Values are compared as numbers where both parse
    as numbers."""
    want = []
    for f in only:
        if "=" not in f:
            raise SceneError(f"sweep --only {f!r}: expected KEY=VALUE or KEY!=VALUE, e.g. angle_deg=75")
        k, v = f.split("=", 1)
        neg = k.endswith("!")
        want.append((k.rstrip("!").strip(), v.strip(), neg))

    def same(a: Any, b: str) -> bool:
        try:
            return float(a) == float(b)
        except (TypeError, ValueError):
            return str(a) == b

    known = {k for p in todo for k in p}
    for k, _, _ in want:
        if k not in known:
            raise SceneError(f"sweep --only {k}=...: no case sets '{k}'; the cases set: {', '.join(sorted(known))}")
    return [p for p in todo if all((k in p and same(p[k], v)) != neg for k, v, neg in want)]


def case_name(params: dict) -> str:
    """The case's ``label`` if it has one, else its parameters as ``key=value`` in key order."""
    if "label" in params:
        label = str(params["label"]).strip().replace("/", "_")
        if not label or label in (".", ".."):
            raise SceneError(f"sweep: label {params['label']!r} cannot name a case; use letters, digits, '-' or '_'")
        return label
    parts = []
    for k, v in sorted(params.items()):
        parts.append(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}")
    return ",".join(parts).replace("/", "_") or "case"


def case_params(spec: dict, params: dict) -> dict:
    """A case's values as its scene gets them: the sweep's ``[pinned]`` values under the
    case's own, without its ``label`` (a name, not a parameter)."""
    return {**spec.get("pinned", {}), **{k: v for k, v in params.items() if k != "label"}}


def build_scene(spec: dict, params: dict):
    """The scene of one case."""

    params = case_params(spec, params)
    if "preset" in spec:
        # plain keys are the preset's arguments; dotted keys ("fluid.pressure_tolerance")
        # then set a value of the scene it built, as for a scene file
        scene = getattr(scenes, spec["preset"])(**{k: v for k, v in params.items() if "." not in k}).to_dict()
        params = {k: v for k, v in params.items() if "." in k}
    else:
        scene = Scene.load(spec["scene"]).to_dict()
    for k, v in params.items():  # dotted keys address nested tables: "coupling.gamma"
        d = scene
        *head, last = k.split(".")
        for h in head:
            d = d.setdefault(h, {})
        d[last] = v
    return Scene(scene)


def run_case(spec: dict, params: dict) -> dict:
    """Runs one case (in a Dask worker); never raises: failures become a row."""

    name = case_name(params)
    row: dict[str, Any] = {"case": name, "params": json.dumps(params, sort_keys=True), "status": "ok", "error": ""}
    t0 = time.perf_counter()
    try:
        scene = build_scene(spec, params)
        until = float(spec.get("until_s", scene["time"]["end_s"]))
        out = Path(spec["output"]) / name
        if out.exists():  # a case run again (resumed after a failure) starts from an empty directory
            shutil.rmtree(out)
        d = scene.to_dict()
        if spec.get("snapshot_every_s") is not None:  # the sweep's interval for every case
            d["output"]["every_s"] = float(spec["snapshot_every_s"])
        # a sweep resumes by case (--resume), not from checkpoints: a case keeps its last
        # checkpoint only when the sweep says `checkpoints = true` (one thesis-grid
        # checkpoint is ~220 MB, a 27-case study ~6 GB)
        d["output"]["checkpoint"] = bool(spec.get("checkpoints", False))
        scene = Scene(d)
        row["scene_hash"] = scene.hash()
        sim = Simulation(scene, threads=spec.get("threads_per_case", 1))
        try:
            # the case scene's [output] table says what is written (scene.toml, parquet/, vtk/)
            sim.run(until=until, progress=False, out=out)
        finally:
            sim.close()  # the snapshots written so far stay readable after a failure
        wall = time.perf_counter() - t0
        row.update(simulated_s=sim.time, steps=sim.step_count, wall_s=wall, wall_s_per_simulated_s=wall / max(sim.time, 1e-300))

        if an.has_pipe(scene):
            row.update(an.pipe_summary(scene, out, **spec.get("analysis", {})))
    except Exception as e:  # noqa: BLE001 - a sweep reports every failure and goes on
        row.update(status="failed", error=f"{type(e).__name__}: {e}", traceback=traceback.format_exc(), wall_s=time.perf_counter() - t0)
    return row


def _write_summary(rows: list[dict], path: Path) -> pa.Table:
    rows = sorted(rows, key=lambda r: r["case"])
    cols = sorted({k for r in rows for k in r})
    table = pa.table({c: [r.get(c) for r in rows] for c in cols})
    tmp = path.with_suffix(".parquet.tmp")
    pq.write_table(table, tmp)
    tmp.replace(path)  # atomic: a reader never sees half a file
    return table


def finished_cases(output: str | Path) -> list[dict]:
    """The rows of ``output/summary.parquet`` whose case ran to the end (status ok)."""
    path = Path(output) / "summary.parquet"
    if not path.exists():
        return []
    return [r for r in pq.read_table(path).to_pylist() if r.get("status") == "ok"]


def run_sweep(
    spec: dict,
    scheduler: Optional[str] = None,
    n_workers: Optional[int] = None,
    progress: Callable[[dict], None] = lambda r: None,
    resume: bool = False,
    only: Sequence[str] = (),
) -> pa.Table:
    """Runs every case on a Dask cluster and writes ``output/summary.parquet``.

    The summary is rewritten after every finished case, so a sweep stopped
    part-way keeps the rows of the cases it finished; with ``resume`` the
    cases that already have an ``ok`` row there are not run again (failed
    cases are). ``only`` (``KEY=VALUE`` filters) runs the matching cases;
    the rows of the others already in the summary are kept."""
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError as e:  # pragma: no cover
        raise SceneError("sweeps need dask.distributed: pip install 'dask[distributed]'") from e
    out = Path(spec["output"])
    out.mkdir(parents=True, exist_ok=True)
    (out / "sweep.json").write_text(json.dumps(spec, indent=2, default=str))
    kept = {r["case"]: r for r in finished_cases(out)} if (resume or only) else {}
    todo = select_cases(cases(spec), only) if only else cases(spec)
    if only and not todo:
        raise SceneError(f"sweep --only {' '.join(only)}: no case of the sweep matches")
    names = {case_name(p) for p in todo}
    if resume:
        todo = [p for p in todo if case_name(p) not in kept]
    rows = [r for name, r in kept.items() if resume or name not in names]
    if not todo:
        return _write_summary(rows, out / "summary.parquet")
    cluster = None
    if scheduler is None:
        import os

        # The dashboard on a free port (":0"): None means the default 8787, and a
        # second sweep on the same machine (or a test beside a running sweep) then
        # warns and its cluster fails to start under warnings-as-errors.
        cluster = LocalCluster(n_workers=n_workers or max(1, (os.cpu_count() or 1) // max(1, spec.get("threads_per_case", 1))), threads_per_worker=1, processes=True, dashboard_address=":0")
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        futures = [client.submit(run_case, spec, p, key=f"ifprs-{i}-{case_name(p)}", pure=False) for i, p in enumerate(todo)]
        for f in as_completed(futures):
            r = f.result()
            rows.append(r)
            _write_summary(rows, out / "summary.parquet")
            progress(r)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return _write_summary(rows, out / "summary.parquet")


__all__ = ["load_sweep", "check_sweep", "cases", "case_name", "run_case", "run_sweep", "build_scene", "finished_cases", "select_cases"]
