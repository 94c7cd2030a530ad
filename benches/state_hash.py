"""Hashes of the engine state after a fixed list of runs: the proof that a refactor
is bitwise-neutral (equal hashes before and after) or the record that it is not.

    .venv/bin/python benches/state_hash.py                 # prints one line per case
    .venv/bin/python benches/state_hash.py --threads 1 2   # and checks thread-count independence

Cases: the settling sphere (30 steps), the reduced pipe (the thesis pipe on the
15 mm grid with 275 rocks, 30 steps) and the thesis pipe (``inclined_fall_pipe(60 deg, 550 rocks)``,
20 steps). Each line: the SHA-256 (first 16 hex digits) of every particle column
and of every fluid field after the run, and the sum of the MG-PCG cycles.
"""

from __future__ import annotations

import argparse
import hashlib

import numpy as np

import ifprs
from ifprs import scenes


def cases():
    yield "settling sphere", scenes.settling_sphere(), 30
    yield "reduced pipe", scenes.inclined_fall_pipe(angle_deg=60, n_particles=275, dx_pipe=0.015, tank_above_m=0.12), 30
    yield "thesis pipe", scenes.inclined_fall_pipe(angle_deg=60, n_particles=550, tank_above_m=0.12), 20


def table_hash(t) -> str:
    h = hashlib.sha256()
    for name in t.column_names:
        h.update(name.encode())
        h.update(np.ascontiguousarray(t.column(name).to_numpy()).tobytes())
    return h.hexdigest()[:16]


def run(scene, steps: int, threads: int) -> tuple[str, str, int]:
    sim = ifprs.Simulation(scene, threads=threads)
    cycles = 0
    for _ in range(steps):
        sim.step(1)
        cycles += int(sim.last_report.get("pressure_cycles", 0))
    p = table_hash(sim.particles(forces=True))
    try:
        f = table_hash(sim.fields())
    except ifprs.SceneError:
        f = "-"
    return p, f, cycles


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, nargs="+", default=[2])
    a = ap.parse_args()
    for name, scene, steps in cases():
        rows = {t: run(scene, steps, t) for t in a.threads}
        for t, (p, f, c) in rows.items():
            print(f"{name:16s} {steps:3d} steps, {t} thread(s): particles {p}  fields {f}  pressure cycles {c}")
        if len(set(rows.values())) > 1:
            print(f"{name}: THREAD COUNTS DIFFER")


if __name__ == "__main__":
    main()
