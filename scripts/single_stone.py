#!/usr/bin/env python3
"""Single stones in the inclined fall pipe against the lab (issue 8, thesis appendix D, 7.2.1).

Fontijn's lab tests (quoted in thesis appendix D) let single 14 mm stones slide
down the 75-degree pipe: a rock at about 0.48 m/s and a marble of 2500 kg/m^3
at about 0.64 m/s; the thesis fitted one drag multiplier (Cd factor 3) to them.
Here each stone runs with drag models taken from the literature instead, one
at a time and together, and the remaining error is reported:

- ``sphere``: the single-sphere drag law alone (Cd factor 1);
- ``cd3``: the thesis's fitted factor 3 (for reference, not a prediction);
- ``wall``: the wall-proximity factor of Chhabra, Kumar & Prasad (2000)
  (``forces.wall_drag`` with its documented defaults);
- ``shape``: the Wu & Wang (2006) shape factor from a Corey shape factor
  (``forces.shape``, mean 0.7, std 0.1 as documented) - rocks only;
- ``shape+wall``: both.

and in the vertical pipe (90 degrees), where the lab mean of the multi-rock
tests is 0.56 m/s (range 0.45-0.65, thesis 7.2.1), the rock with the same
models and the thesis's factors 2 and 3.

The pipe is shortened to the lab's test-section length (1.44 m, with the
preset's tank at its mouth), the stone starts at rest on the lower wall 0.1 m
below the closed top, and its speed along the pipe is averaged from 0.5 s
(the stone has reached its sliding speed by then) until it is 0.1 m above the
mouth or the run ends.

    .venv/bin/python scripts/single_stone.py                   # all cases, table into docs/results.md
    .venv/bin/python scripts/single_stone.py --end-s 0.02 --cases rock75:sphere --docs /tmp/x.md   # smoke run

Each case costs a few minutes on one core (7.5 mm pipe cells).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from ifprs.studies.docs import write_section

ROOT = Path(__file__).resolve().parents[1]

from ifprs import Simulation  # noqa: E402
from ifprs.scenes import inclined_fall_pipe  # noqa: E402

PIPE_M = 1.44
D_P = 0.014
# (angle, density, lab speed [m/s] or None, what the lab number is)
STONES = {
    "rock75": (75.0, 2650.0, 0.48, "single 14 mm rock, 75 deg (appendix D)"),
    "marble75": (75.0, 2500.0, 0.64, "single 14 mm marble of 2500 kg/m^3, 75 deg (appendix D)"),
    "rock90": (90.0, 2650.0, 0.56, "vertical pipe, lab mean of the rock tests, range 0.45-0.65 (7.2.1)"),
}
MODELS = {
    "sphere": ({}, 1.0),
    "cd2": ({}, 2.0),
    "cd3": ({}, 3.0),
    "wall": ({"wall_drag": True}, 1.0),
    "shape": ({"shape": True}, 1.0),
    "shape+wall": ({"shape": True, "wall_drag": True}, 1.0),
}
DEFAULT_CASES = [
    "rock75:sphere", "rock75:cd3", "rock75:wall", "rock75:shape", "rock75:shape+wall",
    "marble75:sphere", "marble75:cd3", "marble75:wall",
    "rock90:sphere", "rock90:cd2", "rock90:cd3", "rock90:shape",
]


RECORD = ROOT / "studies" / "results" / "single-stone" / "record.json"


def load_record() -> dict:
    """Rows of the cases run so far, by case (``STONE:MODEL``)."""
    return json.loads(RECORD.read_text()) if RECORD.exists() else {}


def save_record(record: dict) -> None:
    RECORD.parent.mkdir(parents=True, exist_ok=True)
    RECORD.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")


def scene_for(stone: str, model: str, end_s: float, seed: int) -> dict:
    angle, rho, _, _ = STONES[stone]
    forces, cd = MODELS[model]
    s = inclined_fall_pipe(angle_deg=angle, n_particles=1, rho_p=rho, cd_factor=cd, pipe_length_m=PIPE_M, end_s=end_s, seed=seed, tank_above_m=0.12).to_dict()
    s["name"] = f"single_{stone}_{model}"
    r = 0.06 - 0.5 * D_P - 1e-4
    # on the lower wall (gravity's cross component is along -x); the vertical pipe: on its axis
    x = 0.0 if angle == 90.0 else -r
    s["particles"] = [{"material": "rock", "placement": "explicit", "positions_m": [x, 0.0, PIPE_M - 0.1], "diameters_m": [D_P]}]
    s["forces"] = {**s.get("forces", {}), **forces}
    return s


def run_case(case: str, end_s: float, seed: int) -> dict:
    stone, model = case.split(":")
    sim = Simulation(scene_for(stone, model, end_s, seed))
    t, w, z = [], [], []
    t0 = time.perf_counter()
    while sim.time < end_s - 1e-12:
        sim.step()
        p = sim.particles()
        if p.num_rows == 0:
            break
        t.append(sim.time)
        w.append(float(p.column("w").to_numpy()[0]))
        z.append(float(p.column("z").to_numpy()[0]))
        if z[-1] < 0.1:
            break
    wall = time.perf_counter() - t0
    t, w = np.array(t), np.array(w)
    sel = t >= 0.5
    speed = float(-w[sel].mean()) if sel.any() else math.nan
    sim.close()
    _, _, lab, what = STONES[stone]
    return {"case": case, "stone": what, "model": model, "speed": speed, "lab": lab, "t_end": float(t[-1]) if len(t) else 0.0, "wall_s": wall}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", nargs="+", default=DEFAULT_CASES, help="STONE:MODEL, e.g. rock75:wall")
    ap.add_argument("--end-s", type=float, default=4.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--docs", default=str(ROOT / "docs" / "results.md"))
    ap.add_argument("--docs-only", action="store_true", help="rewrite the table from the record without running")
    args = ap.parse_args()
    if args.docs_only:
        args.cases = []
    for c in args.cases:
        stone, _, model = c.partition(":")
        if stone not in STONES or model not in MODELS:
            ap.error(f"case {c!r}: STONE one of {', '.join(STONES)}, MODEL one of {', '.join(MODELS)}")
    record = load_record()
    for c in args.cases:
        r = run_case(c, args.end_s, args.seed)
        r.update(end_s=args.end_s, seed=args.seed, date=time.strftime("%Y-%m-%d"))
        record[c] = r
        save_record(record)  # after every case: a stopped run keeps what it finished
        print(r, flush=True)
    order = [c for c in DEFAULT_CASES if c in record] + sorted(c for c in record if c not in DEFAULT_CASES)
    rows = [record[c] for c in order]
    lines = [
        "| stone | drag model | speed from 0.5 s [m/s] | lab [m/s] | error | measured until [s] | wall time [s] | run |",
        "|---|---|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        err = f"{100 * (r['speed'] / r['lab'] - 1):+.0f} %" if not math.isnan(r["speed"]) else "-"
        speed = "-" if math.isnan(r["speed"]) else f"{r['speed']:.3f}"
        lines.append(f"| {r['stone']} | {r['model']} | {speed} | {r['lab']:.2f} | {err} | {r['t_end']:.2f} | {r['wall_s']:.0f} | {r.get('date', '')} |")
    missing = [c for c in DEFAULT_CASES if c not in record]
    body = (
        "Command: `.venv/bin/python scripts/single_stone.py [--cases STONE:MODEL ...]` (end 4 s, seed 1); each case's row "
        f"is kept in `{RECORD.relative_to(ROOT)}` and this table is written from it (`--docs-only` rewrites it without running). "
        f"A {PIPE_M:g} m pipe at the thesis's 7.5 mm cells with the preset's tank; one 14 mm stone starting at rest on the lower wall "
        "0.1 m below the top (on the axis in the vertical pipe); the speed along the pipe averaged from 0.5 s until the stone is "
        "0.1 m above the mouth. Models: `sphere` = single-sphere drag (Cd factor 1), `cd2`/`cd3` = the thesis's fitted factors, "
        "`wall` = Chhabra et al. (2000) wall factor, `shape` = Wu & Wang (2006) with Corey factor 0.7 +- 0.1 (documented defaults). "
        "Wall times are of a shared host (other runs beside them) and only indicative.\n\n"
        + "\n".join(lines) + "\n"
        + (f"\nNot run yet: {', '.join(missing)}.\n" if missing else "")
    )
    write_section(Path(args.docs), "Single stones against the lab (issue 8)", body)
    print(f"wrote {args.docs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
