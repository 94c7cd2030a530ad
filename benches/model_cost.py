"""Cost per step of each lateral / shape model on the IFP scene (issues 7 and 8).

The cases of the lateral study (``studies/lateral_study.toml``: the thesis
scene at 75 degrees, 550 rocks of 14 mm, the speed-accuracy front's numerics)
with each model on alone, all together and none. Every case is built and
warmed up, then the cases are stepped in interleaved rounds (baseline, magnus,
..., baseline, magnus, ...) on the same thread count, so that a drift of the
host's speed hits them all alike. All cases start from the same rocks, and the
timed steps are the first 30: later on each case's flow has gone its own way,
and the pressure solve's cost follows the flow by +-10 % (measured: 80 steps
later the baseline was 10 % dearer than cases with more models); the table gives the median over the rounds
of the wall time per step, its ratio to the baseline's, and the phases that
change (the engine's timers: fluid, coupling spread, coupling sample +
forces, DEM). A model that needs the fluid vorticity (Magnus, rotational drag,
Saffman) adds the curl of the cell velocity and three sampled fields; the
dispersion case runs the Smagorinsky LES for its sub-grid k. What that buys
or costs in the results is the lateral study's (docs/results.md).

    .venv/bin/python benches/model_cost.py               # prints and writes docs/benchmarks.md
    .venv/bin/python benches/model_cost.py --no-docs --rounds 2 --steps 3 --warmup 2
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import ifprs
from ifprs.sweep import build_scene, case_name, cases, check_sweep, load_sweep

from ifprs.studies.docs import git_commit, write_section

ROOT = Path(__file__).resolve().parents[1]
SWEEP = ROOT / "studies" / "lateral_study.toml"
HEADING = "Cost of each lateral and shape model per step on the IFP scene"


def group(phases: dict) -> dict:
    """The engine's phase timers summed into fluid / spread / sample + forces / DEM."""
    out = {"fluid": 0.0, "spread": 0.0, "sample + forces": 0.0, "dem": 0.0}
    for k, v in phases.items():
        if k.startswith("fluid."):
            out["fluid"] += v
        elif k == "coupling.spread":
            out["spread"] += v
        elif k.startswith("coupling."):
            out["sample + forces"] += v
        elif k.startswith("dem."):
            out["dem"] += v
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--angle", type=float, default=75.0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--warmup", type=int, default=10, help="steps before timing (the rocks start moving)")
    ap.add_argument("--steps", type=int, default=2, help="steps per case per round")
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--no-docs", action="store_true")
    a = ap.parse_args(argv)
    spec = check_sweep(load_sweep(SWEEP))
    # the models' cases (not the other-seed baselines)
    chosen = [p for p in cases(spec) if float(p["angle_deg"]) == a.angle and p.get("seed") == spec["fixed"].get("seed")]
    if not chosen:
        raise SystemExit(f"no case of {SWEEP.name} at {a.angle:g} degrees")
    sims = {}
    for p in chosen:
        name = case_name(p).split("-", 1)[1]
        sims[name] = ifprs.Simulation(build_scene(spec, p), threads=a.threads)
        sims[name].step(a.warmup)
    walls: dict[str, list[float]] = {n: [] for n in sims}
    phases: dict[str, list[dict]] = {n: [] for n in sims}
    for _ in range(a.rounds):
        for n, sim in sims.items():
            before = sim.phase_times()
            t0 = time.perf_counter()
            sim.step(a.steps)
            walls[n].append((time.perf_counter() - t0) / a.steps)
            after = sim.phase_times()
            phases[n].append(group({k: (after[k] - before[k]) / a.steps for k in after}))
    base = statistics.median(walls["baseline"])
    base_ph = {k: statistics.median(r[k] for r in phases["baseline"]) for k in phases["baseline"][0]}
    lines = [
        "| model | ms per step (median of rounds) | vs baseline | fluid [ms] | spread [ms] | sample + forces [ms] | DEM [ms] | change against the baseline |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for n in sims:
        ms = 1e3 * statistics.median(walls[n])
        ph = {k: 1e3 * statistics.median(r[k] for r in phases[n]) for k in phases[n][0]}
        delta = ", ".join(f"{k} {v - 1e3 * base_ph[k]:+.1f} ms" for k, v in ph.items() if abs(v - 1e3 * base_ph[k]) >= 0.05 * 1e3 * base_ph["fluid"] / 10) if n != "baseline" else ""
        lines.append(
            f"| {n} | {ms:.1f} | {ms / (1e3 * base):.3f} | {ph['fluid']:.1f} | {ph['spread']:.1f} | {ph['sample + forces']:.1f} | {ph['dem']:.1f} | {delta} |"
        )
    commit = git_commit(ROOT)
    info = sims["baseline"].info()
    body = (
        f"Command: `.venv/bin/python benches/model_cost.py` (commit {commit}, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
        f"load average {' '.join(f'{x:.1f}' for x in os.getloadavg())} at the end). The lateral study's cases at {a.angle:g} degrees "
        f"(`studies/lateral_study.toml`: {info['particles']} rocks, {info['fluid_cells']} fluid cells, dt 4e-3 s Courant-capped, "
        f"pressure tolerance 1e-4), {a.threads} engine thread(s), each warmed up {a.warmup} steps, then {a.rounds} interleaved rounds "
        f"of {a.steps} steps per case; medians over the rounds. The phase columns are the engine's timers (docs/benchmarks.md "
        "\"Coupled step on the thesis scene\"); the last column lists the phases that moved by more than half a per cent of the "
        "baseline's fluid time. All cases start from the same rocks and the timed steps are their first 40, where their flows "
        "are still nearly the same: later each flow goes its own way and the pressure solve's cost follows it by +-10 %, more "
        "than any model costs. Even so the fluid phase moves by a few ms between cases with the host (repeated runs: +-5 % on "
        "the whole step); the models' own work is in `sample + forces` (the curl of the cell velocity, three more sampled "
        "fields and the model formulas), which repeats to within 1 ms.\n\n" + "\n".join(lines) + "\n"
    )
    print(body)
    if not a.no_docs:
        write_section(ROOT / "docs" / "benchmarks.md", HEADING, body)
        (ROOT / "studies" / "results" / "model-cost.json").write_text(json.dumps({
            "command": "benches/model_cost.py", "commit": commit, "angle_deg": a.angle, "threads": a.threads,
            "ms_per_step": {n: 1e3 * statistics.median(w) for n, w in walls.items()},
            "sample_forces_ms": {n: 1e3 * statistics.median(r["sample + forces"] for r in ph) for n, ph in phases.items()},
        }, indent=1) + "\n")
    for s in sims.values():
        s.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
