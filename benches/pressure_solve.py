"""Write captured pressure systems of the thesis scene for `benches/pressure_solve.rs`
and the HYPRE driver (`benches/peers/hypre/`).

    .venv/bin/python benches/pressure_solve.py                 # target/pressure/*.bin
    .venv/bin/python benches/pressure_solve.py --steps 20 --dx-pipe 0.0075 0.015

Each file holds the operator, right-hand side and tolerance of one coupled step of
``ifprs.scenes.inclined_fall_pipe(angle_deg, n_particles=550)`` taken after
``--steps`` steps (the rocks moving, the flow developing), in the binary format of
``ifprs_fvm::PressureSystem``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import ifprs
from ifprs import scenes

ROOT = Path(__file__).resolve().parents[1]


def capture(angle: float, dx_pipe: float, steps: int, threads: int) -> bytes:
    """The pressure system of step ``steps + 1`` of the thesis scene at ``dx_pipe``."""
    scene = scenes.inclined_fall_pipe(angle_deg=angle, n_particles=550, dx_pipe=dx_pipe, tank_above_m=0.12)
    sim = ifprs.Simulation(scene, threads=threads)
    if steps:
        sim.step(steps)
    return sim.pressure_system()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--angle", type=float, default=60.0)
    ap.add_argument("--dx-pipe", type=float, nargs="+", default=[0.0075])
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "target" / "pressure")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for dx in args.dx_pipe:
        data = capture(args.angle, dx, args.steps, args.threads)
        path = args.out / f"thesis-{args.angle:g}deg-{1e3 * dx:g}mm-step{args.steps + 1}.bin"
        path.write_bytes(data)
        print(path, f"{len(data) / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
