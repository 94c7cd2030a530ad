"""Random against lattice placement in the inclined fall pipe (thesis figures 5.13-5.14, 7.1.1).

Runs the preset with the particles placed at random (non-overlapping, seeded) and on an even
lattice, and prints the occupied-extent index of dispersion of the axial particle density
(:func:`ifprs.analysis.occupied_dispersion_index`; 1 = Poisson, < 1 even, > 1 clustered)
and the cluster statistics over time, as a Markdown table.

    .venv/bin/python scripts/placement_clusters.py                       # 1.44 m pipe, 7.5 mm cells
    .venv/bin/python scripts/placement_clusters.py --dx-pipe 0.015 --dx-tank 0.045 --tank 0.27
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

import ifprs
from ifprs import analysis, scenes


def run(placement: str, a) -> list[tuple]:
    n = int(round(a.concentration * math.pi * 0.06**2 * a.length / (math.pi / 6 * a.d_p**3)))
    kw = dict(angle_deg=a.angle, n_particles=n, placement=placement, pipe_length_m=a.length, dx_pipe=a.dx_pipe, dx_tank=a.dx_tank, d_p=a.d_p, seed=a.seed, tank_above_m=0.12)
    if a.tank:
        kw.update(tank_width_m=a.tank, tank_below_m=a.tank, tank_above_m=a.tank / 3)
    scene = scenes.inclined_fall_pipe(**kw)
    sim = ifprs.Simulation(scene, threads=a.threads)
    geom = analysis.PipeGeometry.of(scene, test_length_m=a.length)
    rows = []
    t0 = time.perf_counter()
    steps = int(round(a.every / 2e-3))
    while sim.time < a.until - 1e-9:
        sim.step(steps)
        s = sim.particles()
        st = analysis.cluster_stats(s, geom, sim.time)
        rows.append((sim.time, analysis.occupied_dispersion_index(s, geom), st.n_clusters, st.max_size, n))
    return rows, time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--angle", type=float, default=60.0)
    ap.add_argument("--length", type=float, default=1.44, help="pipe length [m]")
    ap.add_argument("--concentration", type=float, default=0.025)
    ap.add_argument("--d-p", type=float, default=0.014)
    ap.add_argument("--dx-pipe", type=float, default=0.0075)
    ap.add_argument("--dx-tank", type=float, default=0.03)
    ap.add_argument("--tank", type=float, default=None, help="tank width and depth [m] (preset default if absent)")
    ap.add_argument("--until", type=float, default=1.6)
    ap.add_argument("--every", type=float, default=0.1)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--threads", type=int, default=None)
    a = ap.parse_args(argv)
    res = {p: run(p, a) for p in ("random", "lattice")}
    print(f"Pipe {a.length} m at {a.angle:g} deg, {a.concentration * 100:g} % of 14 mm rocks ({res['random'][0][0][4]} particles), dx_pipe {a.dx_pipe} m; wall time random {res['random'][1]:.0f} s, lattice {res['lattice'][1]:.0f} s.\n")
    print("| t [s] | dispersion index, random | dispersion index, lattice | clusters >= 3, random | clusters >= 3, lattice |")
    print("|---:|---:|---:|---:|---:|")
    for r, l in zip(res["random"][0], res["lattice"][0]):
        print(f"| {r[0]:.2f} | {r[1]:.2f} | {l[1]:.2f} | {r[2]} | {l[2]} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
