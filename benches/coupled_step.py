"""Cost of one full coupled step on the thesis's scene (issue: coupling benchmarks).

The inclined fall pipe preset at 60 degrees with 550 particles of 14 mm
(7.5 mm cells in the pipe, graded to 30 mm in the tank; ``ifprs info`` gives
the grid), stepped with a fixed dt = 2e-3 s after a start-up, with 1 and 2
rayon threads in the same run. Reports the median per step of each phase the
engine times (momentum, pressure, coupling transfers = spreading + sampling +
force assembly, and the rest = DEM sub-cycles and bookkeeping) and the wall
time per simulated second. The preset lives in Python (``ifprs.scenes``), so
this benchmark is a script rather than a cargo bench.

    .venv/bin/python benches/coupled_step.py            # prints and writes docs/benchmarks.md
    .venv/bin/python benches/coupled_step.py --no-docs --steps 10
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import ifprs
from ifprs import scenes

from ifprs.studies.docs import git_commit, write_section

ROOT = Path(__file__).resolve().parents[1]
HEADING = "Coupled step on the thesis scene"
PHASES = ("time_momentum_s", "time_pressure_s", "time_coupling_s")


def measure(threads: int, steps: int, warmup: int, scene) -> dict:
    """Median per step of the engine's phase timers, the wall time, the pressure cycles,
    DEM sub-steps and dt over ``steps`` steps after ``warmup`` steps of ``scene``."""
    sim = ifprs.Simulation(scene, threads=threads)
    info = sim.info()
    sim.step(warmup)
    rows = []
    before = sim.phase_times()
    for _ in range(steps):
        t0 = time.perf_counter()
        sim.step(1)
        wall = time.perf_counter() - t0
        r = sim.last_report
        row = {k: r[k] for k in PHASES}
        row["wall"] = wall
        row["rest"] = wall - sum(row[k] for k in PHASES)
        row["cycles"] = r["pressure_cycles"]
        row["substeps"] = r["dem_substeps"]
        row["dt"] = r["dt_s"]
        rows.append(row)
    mean_wall = statistics.fmean(r["wall"] for r in rows)
    med = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
    med["info"] = info
    med["mean_wall"] = mean_wall
    after = sim.phase_times()
    # mean per step of every timed phase (the engine's timers are cumulative)
    med["phases"] = {k: (after[k] - before[k]) / steps for k in after}
    return med


def phase_table(res: dict) -> str:
    """Mean per step of each timed phase of the engine, per thread count, and its share of the step."""
    threads = list(res)
    names = list(res[threads[0]]["phases"])
    lines = [
        "| phase | " + " | ".join(f"{t} thread(s) [ms] | share" for t in threads) + " |",
        "|---|" + "---:|---:|" * len(threads),
    ]
    for n in names:
        cells = []
        for t in threads:
            ms = 1e3 * res[t]["phases"][n]
            cells.append(f"{ms:.1f} | {100 * res[t]['phases'][n] / res[t]['mean_wall']:.0f} %")
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    untimed = [1e3 * (res[t]["mean_wall"] - sum(res[t]["phases"].values())) for t in threads]
    lines.append("| not timed (Python call, bookkeeping) | " + " | ".join(f"{u:.1f} | {100 * u / (1e3 * res[t]['mean_wall']):.0f} %" for u, t in zip(untimed, threads)) + " |")
    return "\n".join(lines)


# Minimum memory traffic of each phase per step, as the code is written (read from the
# code, not measured: this VM exposes no hardware counters): (passes over the fluid
# cells' spans, 8 Nf bytes each; whole-box passes, 8 N bytes each; bytes per cell of
# the box surface - ghost fills, boundary and cut-node loops; passes per MG-PCG cycle;
# bytes per particle - the kernel supports of 14 mm rocks at 7.5 mm cells, ~630 cells). Each pass is one array streamed once; a loop that reads an
# array the previous loop just read counts it again (every working set exceeds L2).
# Coarse multigrid levels add 0.15 Nf of cells. Element counts, not 64-byte lines: the
# pipe's rows are ~14 cells long and unaligned, so line traffic is ~1.4x these numbers.
TRAFFIC = {
    "fluid.inputs": (21, 0, 417, 0, 0),  # 7 inputs read + 5 padded written, face alpha x3; 5 cell ghost fills
    "fluid.predictor": (33, 0, 288, 0, 0),  # 9 read + 2 written per component; box-boundary writes, cut nodes
    "fluid.poisson setup": (12, 0, 0, 0, 0),  # ap, af, cf -> t per component
    "fluid.multigrid hierarchy": (13 + 19 * 0.15, 0, 0, 0, 0),  # diagonals and the coarse levels' coefficients
    "fluid.poisson solve": (21, 5.7, 0, 109 + 92 * 0.15, 0),  # rhs once, 2 serial zero-mean projections, V(3,3) + PCG per cycle
    "fluid.correction + continuity": (25, 0, 0, 0, 0),
    "fluid.commit": (4, 2, 83, 0, 0),  # pressure update, alpha_prev copy (whole box), pressure ghosts
    "fluid.explicit operator (ghosts, LES, fluxes, N, V)": (52, 1, 999, 0, 0),  # fluxes, advection, viscous terms; face ghost fills, cut nodes
    "fluid.outputs": (40, 0, 89, 0, 0),  # the sampled cell fields
    # zeroing 5 fields, one slab pass (reads 5 fields + kappa, writes alpha), the force densities and K
    # copied (whole box; 31 passes before commit e33a820 fused them); the support cells
    "coupling.spread": (0, 19, 0, 0, 26.5e3),
    "coupling.sample + forces": (0, 0, 0, 0, 16.4e3),  # gathers 13 fields over the supports (floor: each support cell once)
}


def traffic_table(res: dict, info: dict, dram_gb_s: float, l3_gb_s: float) -> str:
    """Per phase: the model's minimum bytes per step (``TRAFFIC``), the bandwidth that
    implies at the measured time, and its fraction of the machine's DRAM and in-cache
    triad bandwidth, per thread count."""
    nx, ny, nz = info["grid_shape"]
    n, nf = info["cells"], info["fluid_cells"]
    surface = 2 * (nx * ny + ny * nz + nx * nz)
    threads = list(res)
    lines = [
        "| phase | model traffic [MB/step] | " + " | ".join(f"{t} thread(s): GB/s, of DRAM / in-cache triad" for t in threads) + " |",
        "|---|---:|" + "---:|" * len(threads),
    ]
    total_mb = 0.0
    for name, (fluid_passes, box_passes, per_surface, per_cycle, per_particle) in TRAFFIC.items():
        cycles = res[threads[0]]["cycles"] if per_cycle else 0.0
        mb = (8 * nf * (fluid_passes + cycles * per_cycle) + 8 * n * box_passes + per_surface * surface + per_particle * info["particles"]) / 1e6
        total_mb += mb
        cells = []
        for t in threads:
            sec = res[t]["phases"].get(name, 0.0)
            gb = mb / 1e3 / sec if sec > 0 else float("nan")
            cells.append(f"{gb:.1f}: {100 * gb / dram_gb_s:.0f} % / {100 * gb / l3_gb_s:.0f} %")
        lines.append(f"| {name} | {mb:.1f} | " + " | ".join(cells) + " |")
    lines.append(f"| sum | {total_mb:.0f} | " + " | ".join("" for _ in threads) + " |")
    return "\n".join(lines)


def triad_gb_s(n: int = 20_000_000, reps: int = 5) -> float:
    """Memory bandwidth of this machine right now: numpy a = b + 3 c over 3 x 160 MB, best of reps [GB/s]."""
    import numpy as np

    b, c = np.ones(n), np.ones(n)
    a = np.empty(n)
    best = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        np.multiply(c, 3.0, out=a)
        np.add(a, b, out=a)
        best = min(best, time.perf_counter() - t0)
    return 5 * 8 * n / best / 1e9  # two passes: read c, write a; read a, read b, write a


def load() -> str:
    try:
        return " ".join(f"{x:.1f}" for x in os.getloadavg())
    except OSError:
        return "n/a"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=30, help="timed steps per thread count")
    ap.add_argument("--warmup", type=int, default=25, help="steps before timing (the particles start moving)")
    ap.add_argument("--angle", type=float, default=60.0)
    ap.add_argument("--particles", type=int, default=550)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--dt-s", type=float, default=2e-3, help="largest fluid step (the preset's Courant cap applies)")
    ap.add_argument("--pressure-tolerance", type=float, default=None, help="fluid.pressure_tolerance (default: the preset's)")
    ap.add_argument("--courant-max", type=float, default=None, help="fluid.courant_max, the adaptive step's Courant target (default: the preset's)")
    ap.add_argument("--tank-above-m", type=float, default=0.12, help="tank height above the mouth (default 0.12 m: the thesis scene of the benchmark tables, the preset's default until the tank check on the thesis grid)")
    ap.add_argument("--heading", default=HEADING, help="docs/benchmarks.md section to write")
    ap.add_argument("--no-docs", action="store_true")
    a = ap.parse_args(argv)
    before = load()
    bw = triad_gb_s()
    bw_cache = triad_gb_s(n=400_000, reps=50)  # 3 x 3.2 MB: the size of one of the scene's cell fields
    kw = {"tank_above_m": a.tank_above_m} if a.tank_above_m is not None else {}
    scene = scenes.inclined_fall_pipe(angle_deg=a.angle, n_particles=a.particles, dt_s=a.dt_s, **kw).to_dict()
    if a.pressure_tolerance is not None:
        scene["fluid"]["pressure_tolerance"] = a.pressure_tolerance
    if a.courant_max is not None:
        scene["fluid"]["courant_max"] = a.courant_max
    res = {t: measure(t, a.steps, a.warmup, scene) for t in a.threads}
    changes = ", ".join(f"{k} = {v}" for k, v in (("dt_s", a.dt_s), ("pressure_tolerance", a.pressure_tolerance), ("courant_max", a.courant_max), ("tank_above_m", a.tank_above_m)) if v is not None and not (k == "dt_s" and v == 2e-3))
    after = load()
    info = res[a.threads[0]]["info"]
    commit = git_commit(ROOT)
    lines = [
        f"One coupled step of the inclined-fall-pipe preset (`ifprs.scenes.inclined_fall_pipe(angle_deg={a.angle:g}, n_particles={a.particles})`{', with ' + changes if changes else ''}): "
        f"grid {info['grid_shape'][0]}x{info['grid_shape'][1]}x{info['grid_shape'][2]} = {info['cells']} cells, {info['fluid_cells']} fluid, "
        f"dt = {res[a.threads[0]]['dt']:.0e} s, {res[a.threads[0]]['substeps']:.0f} DEM sub-steps per step; median of {a.steps} steps after {a.warmup} start-up steps, "
        f"commit {commit}, load average before/after {before} / {after}, memory bandwidth at the start {bw:.1f} GB/s (numpy triad over 3 x 160 MB; {bw_cache:.1f} GB/s over 3 x 3.2 MB, in cache; it varies several-fold on this shared host, so compare rows of one run only). `{' '.join(['.venv/bin/python', 'benches/coupled_step.py'] + (argv or sys.argv[1:]))}` (`benches/coupled_step.py`).",
        "",
        "| threads | momentum [ms] | pressure [ms] | MG-PCG cycles | coupling transfers [ms] | DEM + rest [ms] | step [ms] | wall s per simulated s |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for t, m in res.items():
        lines.append(
            f"| {t} | {1e3 * m['time_momentum_s']:.1f} | {1e3 * m['time_pressure_s']:.1f} | {m['cycles']:.0f} | {1e3 * m['time_coupling_s']:.1f} | {1e3 * m['rest']:.1f} | {1e3 * m['wall']:.1f} | {m['wall'] / m['dt']:.0f} |"
        )
    if len(res) >= 2:
        t1, t2 = a.threads[0], a.threads[1]
        lines += ["", f"Speed-up {t1} -> {t2} threads: {res[t1]['wall'] / res[t2]['wall']:.2f}x (same run)."]
    lines += [
        "",
        "Breakdown of the same steps by the engine's phase timers (mean per step; `Simulation.phase_times()`): the fluid's "
        "phases (the predictor and explicit operator are the momentum equation, setup + hierarchy + solve + correction the pressure), the "
        "two coupling transfers and the DEM's sub-cycles.",
        "",
        phase_table(res),
        "",
        "Memory traffic of each phase against the machine's bandwidth: the model's minimum bytes per step as the code is "
        "written (`TRAFFIC` in `benches/coupled_step.py`, counted from the code: this VM exposes no hardware counters; arrays "
        "streamed per pass, not cache lines, so line traffic is about 1.4x) over the phase's measured time, as a fraction of "
        "the triad's bandwidth from DRAM and from cache (the host's L3 of 480 MB holds the step's working set). A phase near "
        "100 % is bandwidth-bound: only less traffic speeds it up; one far below is bound by instructions (divisions, "
        "branches, gathers) or runs serially.",
        "",
        traffic_table(res, info, bw, bw_cache),
    ]
    body = "\n".join(lines)
    print(body)
    if not a.no_docs:
        write_section(ROOT / "docs" / "benchmarks.md", a.heading, body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
