"""Table of the tank-size study for docs/results.md.

Reads a sweep run by ``ifprs sweep studies/ifp_tank.toml`` (its
``summary.parquet``) and writes the section "Tank size" of
``docs/results.md``: per tank, the steady window, mean speed and production of
the pipe's test section, their change against the preset's tank (0.36 m wide,
0.36 m below and 0.12 m above the mouth), the fluid cells and the cost.

A tank dimension is big enough when making it larger changes the mean speed and
the production by less than TOLERANCE (the accuracy target of the engine's
speed-against-accuracy work, issue 7).

Usage::

    .venv/bin/python scripts/ifp_tank.py runs/ifp-tank
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path


ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benches"))
sys.path.insert(0, str(ROOT / "scripts"))
from docs_section import write_section  # noqa: E402
from ifp_results import fmt  # noqa: E402
import study_record  # noqa: E402

from ifprs.simulation import Simulation  # noqa: E402
from ifprs.sweep import build_scene, case_name, cases, load_sweep  # noqa: E402

TOLERANCE = 0.02
BASE = {"tank_width_m": 0.36, "tank_below_m": 0.36, "tank_above_m": 0.12}


def tank_of(p: dict) -> dict:
    return {k: float(p.get(k, v)) for k, v in BASE.items()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dir", nargs="?", default="runs/ifp-tank")
    ap.add_argument("--sweep", default=str(ROOT / "studies" / "ifp_tank.toml"))
    ap.add_argument("--docs", default=str(ROOT / "docs" / "results.md"))
    ap.add_argument("--record", default=str(ROOT / "studies" / "results" / "ifp-tank"), help="the study's committed record (summary rows)")
    args = ap.parse_args()
    spec = load_sweep(args.sweep)
    rows, _ = study_record.merge(Path(args.record), Path(args.run_dir), spec)
    base = next((rows.get(case_name(p)) for p in cases(spec) if tank_of(p) == BASE), None)
    ok = lambda r: r is not None and r["status"] == "ok" and not math.isnan(r.get("mean_speed_m_s", math.nan))  # noqa: E731
    lines = [
        "| width [m] | below the mouth [m] | above the mouth [m] | fluid cells | status | steady window [s] | mean speed [m/s] "
        "| change | production [kg/s] | change | outflow at the mouth [kg/s] | classes | wall s per simulated s |",
        "|---:|---:|---:|---:|---|---|---:|---:|---:|---:|---:|---|---:|",
    ]
    for p in cases(spec):
        t = tank_of(p)
        sim = Simulation(build_scene(spec, p))
        cells = sim.info()["fluid_cells"]
        sim.close()
        r = rows.get(case_name(p))
        head = f"| {t['tank_width_m']:g} | {t['tank_below_m']:g} | {t['tank_above_m']:g} | {cells} "
        if not ok(r):
            lines.append(head + f"| {'not run' if r is None else r['status'] + ' ' + r.get('error', '')[:60]} | | | | | | | | |")
            continue

        def change(key: str) -> str:
            if not ok(base) or r is base:
                return "(preset)" if r is base else "-"
            return f"{100 * (r[key] / base[key] - 1):+.1f} %"

        lines.append(
            head + f"| ok | {r['t_steady_start_s']:.2f}-{r['t_steady_end_s']:.2f} | {fmt(r['mean_speed_m_s'], '.3f')} | {change('mean_speed_m_s')} "
            f"| {fmt(r['production_kg_s'], '.3f')} | {change('production_kg_s')} | {fmt(r.get('outflow_kg_s'), '.3f')} | {r.get('flow_class', '-')} "
            f"| {fmt(r['wall_s_per_simulated_s'], '.0f')} |"
        )
    f = spec["fixed"]
    body = (
        f"Command: `ifprs sweep studies/ifp_tank.toml --resume` (then `.venv/bin/python scripts/ifp_tank.py {args.run_dir}`). "
        f"{f['angle_deg']:g} degrees, {f['n_particles']} rocks placed at random (seed {f['seed']}), Cd factor {f['cd_factor']:g}, "
        f"pipe cells {1e3 * f['dx_pipe']:g} mm, tank cells 30 mm, {spec['until_s']:g} s simulated; one tank dimension changed at a time "
        f"from the preset's. A dimension is large enough when enlarging it changes the mean speed and production by less than "
        f"{100 * TOLERANCE:g} %.\n\n" + "\n".join(lines) + "\n"
    )
    write_section(Path(args.docs), "Tank size", body)
    print("\n".join(lines))
    print(f"wrote {args.docs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
