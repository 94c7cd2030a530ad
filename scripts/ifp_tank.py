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

import numpy as np
from ifprs.studies.docs import write_section
from ifprs import stats
from ifprs.studies import record as study_record


ROOT = Path(__file__).resolve().parents[1]
from ifp_results import fmt, rel  # noqa: E402

from ifprs import analysis as an  # noqa: E402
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
    ap.add_argument("--heading", default="Tank size", help="the docs section to write")
    args = ap.parse_args()
    spec = load_sweep(args.sweep)
    rows, series = study_record.merge(Path(args.record), Path(args.run_dir), spec, study_record.case_series, root=ROOT)
    ok = lambda r: r is not None and r["status"] == "ok" and r["case"] in series  # noqa: E731
    # the preset tank of each seed: every tank is measured over the steady window of the preset
    # tank with the same seed (the same placement), and compared with it, so a change is paired
    # by seed (the detected windows of single runs differ by more than the effect sought)
    # (a sweep with one fixed seed, the 15 mm study, has one base: its other seed's preset
    # tank is the change by chance alone)
    bases = {p["seed"]: rows.get(case_name(p)) for p in cases(spec) if tank_of(p) == BASE and p["seed"] == spec["fixed"].get("seed", p["seed"])}
    m_p = 2650.0 * math.pi / 6 * 0.014**3

    def measure(r: dict, window: tuple) -> dict:
        t = series[r["case"]]
        ts, n, v = (t.column(c).to_numpy() for c in ("t_s", "n_test", "mean_speed_m_s"))
        out = t.column("outflow_kg_s").to_numpy()
        sel = (ts >= window[0]) & (ts <= window[1])
        late = (ts >= 0.5) & (ts <= spec["until_s"])
        return {
            "speed": float(np.nanmean(v[sel])),
            "production": float(np.nanmean(n[sel] * v[sel]) * m_p / an.TEST_SECTION_M),
            "outflow": float(np.nanmean(out[sel & ~np.isnan(out)])),
            "v_t": dict(zip(np.round(ts[late], 6), v[late])),
        }

    refs = {seed: (b, (b["t_steady_start_s"], b["t_steady_end_s"])) for seed, b in bases.items() if ok(b)}
    refs = {seed: (b, w, measure(b, w)) for seed, (b, w) in refs.items()}
    first_seed = min(refs) if refs else None
    paired: dict[tuple, list[tuple[float, float]]] = {}  # tank -> (speed change, production change) per seed
    lines = [
        "| width [m] | below the mouth [m] | above the mouth [m] | seed | fluid cells | status | mean speed [m/s] | change "
        "| production [kg/s] | change | outflow at the mouth [kg/s] | largest change of the mean speed, 0.5 s to the end | wall s per simulated s |",
        "|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for p in cases(spec):
        t = tank_of(p)
        sim = Simulation(build_scene(spec, p))
        cells = sim.info()["fluid_cells"]
        sim.close()
        r = rows.get(case_name(p))
        head = f"| {t['tank_width_m']:g} | {t['tank_below_m']:g} | {t['tank_above_m']:g} | {p['seed']} | {cells} "
        # a seed without its own preset tank (the other seed of the 15 mm study) is compared with the first seed's
        base, window, ref = refs.get(p["seed"], refs.get(first_seed, (None, None, None)))
        if not ok(r) or ref is None:
            lines.append(head + f"| {'not run' if r is None else r['status'] + ' ' + r.get('error', '')[:60]} | | | | | | | |")
            continue
        m = measure(r, window)
        common = sorted(set(m["v_t"]) & set(ref["v_t"]))
        dv = max(abs(m["v_t"][k] / ref["v_t"][k] - 1.0) for k in common) if common else math.nan
        preset = r is base
        ch = (lambda a, b: "(preset)" if preset else f"{100 * (a / b - 1):+.1f} %")  # noqa: E731
        if not preset and p["seed"] in refs:
            paired.setdefault(tuple(t.values()), []).append((m["speed"] / ref["speed"] - 1.0, m["production"] / ref["production"] - 1.0))
        lines.append(
            head + f"| ok | {m['speed']:.3f} | {ch(m['speed'], ref['speed'])} | {m['production']:.3f} | {ch(m['production'], ref['production'])} "
            f"| {m['outflow']:.3f} | {'-' if preset else f'{100 * dv:.1f} %'} | {fmt(r['wall_s_per_simulated_s'], '.0f')} |"
        )
    wins = ", ".join(f"seed {seed}: {w[0]:.2f}-{w[1]:.2f} s" for seed, (_, w, _) in sorted(refs.items())) or "(the preset tank has not run)"
    f = spec["fixed"]
    seeds = sorted({p["seed"] for p in cases(spec)})
    sweep_file = rel(args.sweep)
    body = (
        f"Command: `ifprs sweep {sweep_file} --resume` (then `.venv/bin/python scripts/ifp_tank.py {args.run_dir}"
        + ("" if sweep_file == "studies/ifp_tank.toml" else f" --sweep {sweep_file} --record {rel(args.record)} --heading '{args.heading}'")
        + "`). "
        f"{f['angle_deg']:g} degrees, {f['n_particles']} rocks placed at random (seed {', '.join(str(x) for x in seeds)}), Cd factor {f['cd_factor']:g}, "
        f"pipe cells {1e3 * f['dx_pipe']:g} mm, tank cells 30 mm, {spec['until_s']:g} s simulated; one tank dimension changed at a time "
        f"from the preset's; a seed without its own preset tank is compared with the first seed's: the change by chance alone. Every tank measured over the steady window of the preset tank with its seed ({wins}): mean speed and production N avg|u| m_p / L "
        "of the test section, and the outflow at the mouth; and the largest relative change of the test section's mean speed "
        "from 0.5 s to the end, snapshot by snapshot. A dimension is large enough when enlarging it changes the mean speed and "
        f"production by less than {100 * TOLERANCE:g} %.\n\n" + "\n".join(lines) + "\n"
    )
    if any(len(v) > 1 for v in paired.values()):
        body += (
            "\nEach tank's change against the preset tank of the same seed, over the seeds: mean ± the half-width of its 95 % "
            "interval (`ifprs.stats`); the tank matters when the interval lies outside +-2 %.\n\n"
            "| width [m] | below the mouth [m] | above the mouth [m] | seeds | change of the mean speed | change of the production |\n|---:|---:|---:|---:|---:|---:|\n"
        )
        for tank, ch in sorted(paired.items()):
            sp = stats.mean_interval(100 * a for a, _ in ch)
            pr = stats.mean_interval(100 * b for _, b in ch)
            body += f"| {tank[0]:g} | {tank[1]:g} | {tank[2]:g} | {len(ch)} | {sp.text('+.1f')} % | {pr.text('+.1f')} % |\n"
    write_section(Path(args.docs), args.heading, body)
    print("\n".join(lines))
    print(f"wrote {args.docs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
