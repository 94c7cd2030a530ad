"""The coupled step of this checkout against another commit, interleaved on one host.

    .venv/bin/python benches/coupled_ab.py --against b7f574a             # prints the table
    .venv/bin/python benches/coupled_ab.py --against b7f574a --threads 1 2 --rounds 12 --docs

Builds ``--against`` once into a cached environment (``benches/against.py``), starts
one worker per engine and thread count (``benches/ab_worker.py``), builds the same
scene in each (the thesis scene by default: ``inclined_fall_pipe(60 deg, 550 rocks)``
at the thesis's numerics), takes ``--warmup`` steps in each, then ``--rounds`` rounds
in which every engine takes ``--per-round`` steps in turn, so that both are timed in
the same minutes of a host whose speed drifts. Reports medians over all timed steps:
the wall time per step and per simulated second, the pressure solve's cycles, each
phase group, and the ratio of the two engines (old / new: > 1 means this checkout is
faster). The CPU model and the load are printed with the table.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path
from ifprs.studies.docs import cpu_model, git_commit, write_section

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
from against import describe, ensure_env  # benches/against.py (the script's folder is on sys.path)

HEADING = "Coupled step against the previous engine (same host, interleaved)"

# phase groups of the engine's timers (Simulation.phase_times names)
GROUPS = {
    "pressure (setup, hierarchy, solve, correction)": ("fluid.poisson setup", "fluid.multigrid hierarchy", "fluid.poisson solve", "fluid.correction + continuity"),
    "momentum (inputs, predictor, explicit operator, commit)": ("fluid.stability check", "fluid.inputs", "fluid.predictor", "fluid.explicit operator (ghosts, LES, fluxes, N, V)", "fluid.commit"),
    "cell outputs": ("fluid.outputs",),
    "coupling (spread, sample + forces)": ("coupling.spread", "coupling.sample + forces"),
    "DEM": ("dem.integrate", "dem.neighbour lists", "dem.pair contacts", "dem.walls + gather"),
}


class Worker:
    def __init__(self, python: Path, label: str, threads: int):
        self.label, self.threads = label, threads
        env = dict(os.environ, PYTHONPATH="")
        self.p = subprocess.Popen([str(python), str(HERE / "ab_worker.py")], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env, cwd=str(HERE))
        self.steps: list[dict] = []

    def ask(self, req: dict) -> dict:
        self.p.stdin.write(json.dumps(req) + "\n")
        self.p.stdin.flush()
        line = self.p.stdout.readline()
        if not line:
            raise RuntimeError(f"worker {self.label} ({self.threads} threads) died")
        return json.loads(line)

    def close(self) -> None:
        try:
            self.p.stdin.write(json.dumps({"cmd": "quit"}) + "\n")
            self.p.stdin.flush()
        except OSError:
            pass
        self.p.wait(timeout=60)


def summarise(steps: list[dict]) -> dict:
    med = lambda xs: statistics.median(xs)  # noqa: E731
    out = {"wall": med([s["wall"] for s in steps]), "dt": med([s["dt"] for s in steps]), "cycles": med([s["cycles"] for s in steps])}
    for g, names in GROUPS.items():
        out[g] = med([sum(s["phases"].get(n, 0.0) for n in names) for s in steps])
    return out


def scene_dict(a) -> dict:
    from ifprs import scenes

    kw = {"tank_above_m": a.tank_above_m} if a.tank_above_m is not None else {}
    d = scenes.inclined_fall_pipe(angle_deg=a.angle, n_particles=a.particles, dt_s=a.dt_s, **kw).to_dict()
    if a.pressure_tolerance is not None:
        d["fluid"]["pressure_tolerance"] = a.pressure_tolerance
    if a.courant_max is not None:
        d["fluid"]["courant_max"] = a.courant_max
    return d


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", required=True, help="the commit to compare with (built once into target/against/)")
    ap.add_argument("--threads", type=int, nargs="+", default=[2])
    ap.add_argument("--warmup", type=int, default=15)
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--per-round", type=int, default=3)
    ap.add_argument("--angle", type=float, default=60.0)
    ap.add_argument("--particles", type=int, default=550)
    ap.add_argument("--dt-s", type=float, default=2e-3)
    ap.add_argument("--pressure-tolerance", type=float, default=None)
    ap.add_argument("--courant-max", type=float, default=None)
    ap.add_argument("--tank-above-m", type=float, default=0.12, help="tank height above the mouth (default 0.12 m: the thesis scene of the benchmark tables, the preset's default until the tank check on the thesis grid)")
    ap.add_argument("--docs", action="store_true", help=f"write the table into docs/benchmarks.md ({HEADING!r})")
    ap.add_argument("--heading", default=HEADING)
    a = ap.parse_args(argv)
    old_py = ensure_env(a.against)
    new_py = ROOT / ".venv" / "bin" / "python"
    scene = scene_dict(a)
    load0 = os.getloadavg()
    workers = []
    dropped: set[str] = set()
    for t in a.threads:
        for label, py in (("old", old_py), ("new", new_py)):
            w = Worker(py, label, t)
            rep = w.ask({"cmd": "build", "scene": scene, "threads": t})
            for k in rep.get("dropped", []):
                dropped.add(f"{k} (unknown to the {label} engine)")
            w.ask({"cmd": "step", "n": a.warmup})
            workers.append(w)
    for r in range(a.rounds):
        order = workers if r % 2 == 0 else workers[::-1]
        for w in order:
            w.steps += w.ask({"cmd": "step", "n": a.per_round})["steps"]
    for w in workers:
        w.close()
    load1 = os.getloadavg()
    res = {(w.label, w.threads): summarise(w.steps) for w in workers}
    lines = [
        f"{cpu_model()}, {os.cpu_count()} logical CPUs; load average before / after {' '.join(f'{x:.1f}' for x in load0)} / {' '.join(f'{x:.1f}' for x in load1)}. "
        f"Old: {describe(a.against)}; new: {git_commit(ROOT)} (this checkout, its `.venv`). Scene: `inclined_fall_pipe(angle_deg={a.angle:g}, n_particles={a.particles}, dt_s={a.dt_s:g})`"
        + (f", pressure_tolerance {a.pressure_tolerance:g}" if a.pressure_tolerance is not None else "")
        + (f", courant_max {a.courant_max:g}" if a.courant_max is not None else "")
        + (f", tank_above_m {a.tank_above_m:g}" if a.tank_above_m is not None else "")
        + f"; {a.warmup} warm-up steps, then {a.rounds} interleaved rounds of {a.per_round} steps per engine; medians over the {a.rounds * a.per_round} timed steps. "
        f"`.venv/bin/python benches/coupled_ab.py {' '.join(argv or sys.argv[1:])}`",
        "",
        "| threads | engine | step [ms] | wall s per simulated s | MG-PCG cycles | " + " | ".join(f"{g} [ms]" for g in GROUPS) + " |",
        "|---:|---|---:|---:|---:|" + "---:|" * len(GROUPS),
    ]
    if dropped:
        lines[0] += f" Scene keys dropped where an engine does not know them (their values are that engine's fixed behaviour): {', '.join(sorted(dropped))}."
    for t in a.threads:
        for label in ("old", "new"):
            s = res[(label, t)]
            lines.append(f"| {t} | {label} | {1e3 * s['wall']:.1f} | {s['wall'] / s['dt']:.1f} | {s['cycles']:.0f} | " + " | ".join(f"{1e3 * s[g]:.1f}" for g in GROUPS) + " |")
        o, n = res[("old", t)], res[("new", t)]
        lines.append(f"| {t} | **old / new** | **{o['wall'] / n['wall']:.2f}x** | | | " + " | ".join(f"{o[g] / n[g]:.2f}x" if n[g] > 0 else "" for g in GROUPS) + " |")
    if len(a.threads) >= 2:
        t1, t2 = a.threads[0], a.threads[1]
        for label in ("old", "new"):
            lines.append(f"\nSpeed-up {t1} -> {t2} threads, {label}: {res[(label, t1)]['wall'] / res[(label, t2)]['wall']:.2f}x.")
    body = "\n".join(lines)
    print(body)
    if a.docs:
        write_section(ROOT / "docs" / "benchmarks.md", a.heading, body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
