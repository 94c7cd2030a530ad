"""ifprs's pressure solve against HYPRE's on the same operator and right-hand side.

    .venv/bin/python benches/peers/hypre/run.py target/pressure/*.bin        # prints the table
    .venv/bin/python benches/peers/hypre/run.py --docs target/pressure/thesis-60deg-7.5mm-step21.bin ...

Needs Debian's ``libhypre-dev`` (and its Open MPI ``mpicc``); without them it says so
and exits 0. Builds ``hypre_pressure.c`` into ``target/hypre/`` and, for every captured
system (``benches/pressure_solve.py`` writes them), runs in the same minutes:

- HYPRE 2.26 BoomerAMG (two strong thresholds) and PFMG, each as the preconditioner
  of the same conjugate-gradient loop with ifprs's stopping test, one MPI rank;
- ifprs's MG-PCG (``cargo bench --bench pressure_solve``) on one thread (the same
  core count) in single- and double-precision V-cycles, and on two threads.

HYPRE's Debian build has no OpenMP threading, so the one-core rows compare like with
like; the two-thread ifprs row is for reference.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

from ifprs.studies.docs import cpu_model, git_commit, write_section

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]

HEADING = "Pressure solve against HYPRE (same operator, same right-hand side, same stopping test)"


def build() -> Path | None:
    if not Path("/usr/include/hypre/HYPRE.h").exists() or shutil.which("mpicc") is None:
        print("HYPRE is not installed (apt-get install libhypre-dev): nothing to compare", file=sys.stderr)
        return None
    out = ROOT / "target" / "hypre"
    out.mkdir(parents=True, exist_ok=True)
    exe = out / "hypre_pressure"
    subprocess.run(["mpicc", "-O2", "-I/usr/include/hypre", "-o", str(exe), str(HERE / "hypre_pressure.c"), "-lHYPRE", "-lm"], check=True)
    return exe


def hypre_rows(exe: Path, system: Path, reps: int) -> list[dict]:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    r = subprocess.run([str(exe), str(system), str(reps)], capture_output=True, text=True, env=env, check=True)
    return [json.loads(line) for line in r.stdout.splitlines() if line.startswith("{")]


ROW = re.compile(r"^\| (?P<name>\S+) \| (?P<prec>single|double) \| (?P<cells>\d+) \| (?P<unk>\d+) \| (?P<lev>\d+) \| (?P<build>[\d.]+) \| (?P<setup>[\d.]+) \| (?P<solve>[\d.]+) \| (?P<cyc>\d+) \|")


def ifprs_rows(system: Path, reps: int, threads: int) -> list[dict]:
    env = dict(os.environ, RAYON_NUM_THREADS=str(threads), IFPRS_BENCH_REPS=str(reps))
    r = subprocess.run(["cargo", "bench", "-q", "-p", "ifprs-benches", "--bench", "pressure_solve", "--", str(system.resolve())], capture_output=True, text=True, env=env, cwd=ROOT, check=True)
    rows = []
    for line in r.stdout.splitlines():
        m = ROW.match(line)
        if m:
            rows.append({"solver": f"ifprs MG-PCG ({m['prec']}-precision V-cycle, {threads} thread{'s' if threads > 1 else ''})", "setup_s": float(m["setup"]) / 1e3, "build_s": float(m["build"]) / 1e3, "solve_s": float(m["solve"]) / 1e3, "cycles": int(m["cyc"])})
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("systems", type=Path, nargs="+")
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--docs", action="store_true")
    a = ap.parse_args(argv)
    exe = build()
    if exe is None:
        return 0
    lines = [
        f"{cpu_model()}, {os.cpu_count()} logical CPUs, commit {git_commit(ROOT)}. Median of {a.reps} solves per row. ifprs builds "
        "its hierarchy once per run (from the geometry) and updates the operators along it every step (setup per step); "
        "HYPRE's setup (`BoomerAMGSetup`, `PFMGSetup`) builds a hierarchy for the coefficients and is needed every step, "
        "since the coefficients change every step. Every row solves the same captured system to the step's own "
        "tolerance with conjugate gradients and ifprs's stopping test (`max_c |r_c| / S_c`), so only the preconditioner "
        "differs. `.venv/bin/python benches/peers/hypre/run.py " + " ".join(str(s) for s in a.systems) + "`",
        "",
        "| system | unknowns | solver | one-time hierarchy [ms] | setup per step [ms] | solve [ms] | CG cycles |",
        "|---|---:|---|---:|---:|---:|---:|",
    ]
    for system in a.systems:
        rows = hypre_rows(exe, system, a.reps) + ifprs_rows(system, a.reps, 1) + ifprs_rows(system, a.reps, 2)[:1]
        unknowns = next((r["unknowns"] for r in rows if "unknowns" in r), "")
        for r in rows:
            hier = f"{1e3 * r['build_s']:.0f}" if "build_s" in r else "(in setup)"
            lines.append(f"| {system.stem} | {unknowns} | {r['solver']} | {hier} | {1e3 * r['setup_s']:.1f} | {1e3 * r['solve_s']:.1f} | {r['cycles']} |")
    body = "\n".join(lines)
    print(body)
    if a.docs:
        write_section(ROOT / "docs" / "benchmarks.md", HEADING, body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
