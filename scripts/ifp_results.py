"""Tables and figures of the inclined-fall-pipe study for docs/results.md.

Reads the summary of a sweep run by ``ifprs sweep studies/ifp_study.toml``
(``runs/ifp-study/summary.parquet`` and the per-case Parquet snapshots) and
writes, into ``docs/results.md``:

- section "The study: every case run" (one row per case, with its cost in
  wall seconds per simulated second),
- section "Distance factor gamma = 3 at 75 degrees" (thesis 6.3.3) when both
  75-degree 550-rock Cd-3 cases have run,
- figures under ``docs/figures/``: mean speed over angle, speed bands and
  snapshots of selected cases.

Usage::

    .venv/bin/python scripts/ifp_results.py runs/ifp-study [--no-figures]

Only measured numbers are written; a case that has not run is listed as such.

The record: run directories are not kept (``runs/`` is ignored by git, and a
fresh machine has none), so the script also keeps the study's record under
``studies/results/ifp-study/``: the sweep's summary rows and, per case, the
time series of every snapshot that the tables need (rocks and speed bands of
the test section, dispersion index, fastest rock). Rows and series already in
the record stay; those of ``run_dir`` are added or replace them. A later
session continues the study from the record::

    mkdir -p runs/ifp-study && cp studies/results/ifp-study/summary.parquet runs/ifp-study/
    ifprs sweep studies/ifp_study.toml --resume     # runs only the cases not in the record

Pictures of particles need the snapshots, so they are redrawn only for cases
whose run directory is present; the committed PNGs stay otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute  # noqa: F401 - pa.compute
from ifprs.studies.docs import write_section
from ifprs.studies import record as study_record

ROOT = Path(__file__).resolve().parents[1]


from ifprs.sweep import case_name, cases, load_sweep  # noqa: E402

VARIATIONS = ("gamma", "dt_s", "dx_pipe")
# Cases drawn as pictures (speed bands, snapshots at 1.5 s): the distance-factor
# pair and the thesis's reference angle, (angle, rocks, Cd factor, gamma) -> folder.
FIGURE_CASES = {
    (75.0, 550, 3.0, 1.0): "ifp_75deg_gamma1",
    (75.0, 550, 3.0, 3.0): "ifp_75deg_gamma3",
    (60.0, 550, 3.0, 1.0): "ifp_60deg_550",
}


def rel(path) -> str:
    """A path as the docs show it: relative to the checkout where it lies inside it."""
    p = Path(path).resolve()
    return str(p.relative_to(ROOT)) if p.is_relative_to(ROOT) else str(path)


def fmt(x, spec: str = ".2f") -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return format(x, spec)


def is_variation(p: dict) -> bool:
    """A case of the thesis's variations or of the lattice placement (not the main grid)."""
    return any(k in p for k in VARIATIONS) or p.get("placement", "random") != "random"


def case_label(p: dict) -> str:
    extra = [f"{k} {p[k]:g}" for k in VARIATIONS if k in p]
    if p.get("placement", "random") != "random":
        extra.append(f"{p['placement']} placement")
    return f"{p['angle_deg']:g} | {p['n_particles']} | {p['cd_factor']:g} | {', '.join(extra) or 'thesis'}"


# A rock faster than this [m/s] marks a snapshot taken just after a pressure pulse
# (docs/verification.md, "Known defect"): sliding and falling rocks here move at
# 0.3-1.5 m/s, and a pulse drives the whole pipe's rocks at up to ~19 m/s.
PULSE_SPEED = 3.0


def pulses(series: pa.Table | None, window: tuple) -> tuple[str, str]:
    """('snapshots with a rock above PULSE_SPEED inside / outside the steady window', 'fastest rock [m/s]'),
    or '-' without a series."""
    if series is None:
        return "-", "-"
    t = series.column("t_s").to_numpy()
    v = series.column("fastest_m_s").to_numpy()
    hot = v > PULSE_SPEED
    inside = int((hot & (t >= window[0]) & (t <= window[1])).sum())
    return f"{inside} / {int(hot.sum()) - inside}", fmt(float(np.nanmax(v)), ".1f")


def study_table(spec: dict, rows: dict, series: dict) -> str:
    head = (
        "| angle [deg] | rocks | Cd factor | variation | status | simulated [s] | steady window [s] | mean speed [m/s] "
        "| production [kg/s] | rocks in test section | classes | clusters >= 3 | dispersion index | off-wall fraction "
        f"| pulse snapshots in / out of the window (fastest rock > {PULSE_SPEED:g} m/s) | fastest rock [m/s] | wall s per simulated s |\n"
        "|---:|---:|---:|---|---|---:|---|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|\n"
    )
    out = []
    for p in cases(spec):
        r = rows.get(case_name(p))
        if r is None:
            out.append(f"| {case_label(p)} | not run | | | | | | | | | | | | | |")
            continue
        if r["status"] != "ok":
            out.append(f"| {case_label(p)} | failed: {r['error'][:80]} | | | | | | | | | | | | | |")
            continue
        t0, t1 = r.get("t_steady_start_s", math.nan), r.get("t_steady_end_s", math.nan)
        pulse, top = pulses(series.get(r["case"]), (t0, t1) if not math.isnan(t0) else (math.inf, -math.inf))
        win = f"{fmt(r.get('t_steady_start_s'))}-{fmt(r.get('t_steady_end_s'))}" if not math.isnan(r.get("t_steady_start_s", math.nan)) else "none found"
        out.append(
            f"| {case_label(p)} | ok | {fmt(r['simulated_s'])} | {win} | {fmt(r.get('mean_speed_m_s'), '.3f')} "
            f"| {fmt(r.get('production_kg_s'), '.3f')} | {fmt(r.get('n_test_section'), '.0f')} | {r.get('flow_class', '-')} "
            f"| {fmt(r.get('clusters'), '.1f')} | {fmt(r.get('dispersion_index'))} | {fmt(r.get('off_wall_fraction'))} "
            f"| {pulse} | {top} | {fmt(r['wall_s_per_simulated_s'], '.0f')} |"
        )
    return head + "\n".join(out) + "\n"


def gamma_section(spec: dict, rows: dict, series: dict) -> str | None:
    base = rows.get(case_name({**spec["fixed"], "angle_deg": 75.0, "n_particles": 550, "cd_factor": 3.0}))
    g3 = rows.get(case_name({**spec["fixed"], "angle_deg": 75.0, "n_particles": 550, "cd_factor": 3.0, "gamma": 3.0}))
    if not base or not g3 or base["status"] != "ok" or g3["status"] != "ok":
        return None
    lines = ["| quantity | gamma 1 | gamma 3 | gamma 3 / gamma 1 |", "|---|---:|---:|---:|"]

    def ratio(a, b):
        return fmt(b / a) if a and not math.isnan(a) and not math.isnan(b) else "-"

    for key, label, f in (
        ("mean_speed_m_s", "mean speed in the steady window [m/s]", ".3f"),
        ("production_kg_s", "production [kg/s]", ".3f"),
        ("dispersion_index", "dispersion index of the axial density", ".2f"),
        ("clusters", "clusters of 3 or more (mean over the window)", ".1f"),
        ("cluster_size", "rocks per cluster", ".1f"),
        ("cluster_length_m", "cluster length [m]", ".3f"),
        ("off_wall_fraction", "fraction of rocks > 1 d off the wall", ".2f"),
        ("wall_s_per_simulated_s", "cost [wall s per simulated s]", ".0f"),
    ):
        a, b = base.get(key, math.nan), g3.get(key, math.nan)
        lines.append(f"| {label} | {fmt(a, f)} | {fmt(b, f)} | {ratio(a, b)} |")
    # the dispersion index over time for both, from the record's series
    if base["case"] not in series or g3["case"] not in series:
        return "\n".join(lines) + "\n"
    pairs = {}
    for name, r in (("gamma 1", base), ("gamma 3", g3)):
        t = series[r["case"]]
        pairs[name] = list(zip(t.column("t_s").to_pylist(), t.column("dispersion_index").to_pylist()))
    t_rows = ["| t [s] | dispersion index, gamma 1 | dispersion index, gamma 3 |", "|---:|---:|---:|"]
    g1, g3s = pairs["gamma 1"], {round(t, 9): d for t, d in pairs["gamma 3"]}
    for t, d in g1[::4]:
        t_rows.append(f"| {t:.2f} | {fmt(d)} | {fmt(g3s.get(round(t, 9), math.nan))} |")
    return "\n".join(lines) + "\n\nDispersion index over time (every fourth snapshot):\n\n" + "\n".join(t_rows) + "\n"


def placement_section(spec: dict, rows: dict) -> str | None:
    """Random against lattice placement (thesis 5.13-5.14, 7.1.1): the cluster statistics
    of the 550-rock Cd-3 cases placed both ways, per angle."""
    lines = [
        "| angle [deg] | placement | mean speed [m/s] | production [kg/s] | clusters >= 3 | rocks per cluster | cluster length [m] | dispersion index | classes |",
        "|---:|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    pairs = 0
    for a in spec["grid"]["angle_deg"]:
        got = []
        for placement in ("random", "lattice"):
            r = rows.get(case_name({**spec["fixed"], "angle_deg": a, "n_particles": 550, "cd_factor": 3.0, "placement": placement}))
            if r is not None and r["status"] == "ok":
                got.append((placement, r))
        if len(got) < 2:
            continue
        pairs += 1
        for placement, r in got:
            lines.append(
                f"| {a:g} | {placement} | {fmt(r.get('mean_speed_m_s'), '.3f')} | {fmt(r.get('production_kg_s'), '.3f')} | {fmt(r.get('clusters'), '.1f')} "
                f"| {fmt(r.get('cluster_size'), '.1f')} | {fmt(r.get('cluster_length_m'), '.3f')} | {fmt(r.get('dispersion_index'))} | {r.get('flow_class', '-')} |"
            )
    return "\n".join(lines) + "\n" if pairs else None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dir", nargs="?", default="runs/ifp-study")
    ap.add_argument("--sweep", default=str(ROOT / "studies" / "ifp_study.toml"))
    ap.add_argument("--docs", default=str(ROOT / "docs" / "results.md"))
    ap.add_argument("--record", default=str(ROOT / "studies" / "results" / "ifp-study"), help="the study's committed record (summary rows and series)")
    ap.add_argument("--no-figures", action="store_true")
    args = ap.parse_args()
    spec = load_sweep(args.sweep)
    run_dir = Path(args.run_dir)
    rows, series = study_record.merge(Path(args.record), run_dir, spec, study_record.case_series, root=ROOT)
    docs = Path(args.docs)
    n_ok = sum(r["status"] == "ok" for r in rows.values())
    body = (
        f"Command: `ifprs sweep studies/ifp_study.toml --resume` (then `.venv/bin/python scripts/ifp_results.py {run_dir}`); "
        f"{n_ok} of {len(cases(spec))} cases run. Every case: the thesis scene (table 5.6: 120 mm x 2.88 m pipe, 14 mm rocks of "
        f"2650 kg/m^3, 7.5 mm pipe cells, tank 0.36 m), rocks placed at random over the whole pipe at t = 0 (seed 1; the lattice cases on an even lattice), "
        f"{spec['until_s']:g} s simulated, snapshots every {spec['snapshot_every_s']:g} s, one engine thread per case. "
        "Steady window, mean speed and production as in thesis 5.5.2 (`ifprs.analysis.steady_state`); classes after thesis "
        "table 6.1 (`analysis.classify`); clusters of 3 or more rocks linked by axial gaps below 1.5 d (`analysis.cluster_stats`), "
        "averaged over the steady window; the cost is the wall time of the case on this 2-core host while the other core ran "
        "another case.\n\n" + study_table(spec, rows, series)
    )
    fig = ROOT / "docs" / "figures"
    pictures: dict[str, list[Path]] = {}
    if not args.no_figures:
        from ifprs import plots

        fig.mkdir(parents=True, exist_ok=True)
        base = pa.Table.from_pylist([r for r in rows.values() if not is_variation(json.loads(r["params"]))])
        if base.num_rows:
            print(plots.velocity_over_angle(base, fig / "ifp_velocity_over_angle.png"))
        for r in rows.values():
            prm = json.loads(r["params"])
            key = FIGURE_CASES.get((prm.get("angle_deg"), prm.get("n_particles"), prm.get("cd_factor"), prm.get("gamma", 1.0)))
            if r["status"] == "ok" and key and not any(k in prm for k in ("dt_s", "dx_pipe")) and prm.get("placement") == "random" and (run_dir / r["case"] / "particles").is_dir():
                pictures[key] = plots.plot_run(run_dir / r["case"], out=fig / key, times=(1.5,))
                for q in pictures[key]:
                    print(q)
    if (fig / "ifp_velocity_over_angle.png").exists():
        body += "\n\n![mean speed in the steady window over the pipe angle](figures/ifp_velocity_over_angle.png)"
    for key in FIGURE_CASES.values():
        if key not in pictures and (fig / key).is_dir():
            pictures[key] = sorted((fig / key).glob("*.png"))
    for q in pictures.get("ifp_60deg_550", []):
        body += f"\n\n![60 degrees, 550 rocks, Cd factor 3: {q.stem.replace('_', ' ')}](figures/ifp_60deg_550/{q.name})"
    write_section(docs, "The study: every case run", body)
    g = gamma_section(spec, rows, series)
    if g is not None:
        for key, what in (("ifp_75deg_gamma1", "gamma 1"), ("ifp_75deg_gamma3", "gamma 3")):
            for q in pictures.get(key, []):
                if q.name == "speed_bands.png" or q.name.endswith("_id.png"):
                    g += f"\n\n![{what}: {q.stem.replace('_', ' ')}](figures/{key}/{q.name})"
        write_section(docs, "Distance factor gamma = 3 at 75 degrees (thesis 6.3.3)", "75 degrees, 550 rocks, Cd factor 3; the same seed and placement.\n\n" + g)
    pl = placement_section(spec, rows)
    if pl is not None:
        write_section(
            docs,
            "Random against lattice placement in the full study (thesis scene)",
            "550 rocks, Cd factor 3, seed 1: placed at random over the whole pipe or on an even lattice at t = 0; "
            "cluster statistics averaged over the steady window as in the study table.\n\n" + pl,
        )
    print(f"wrote {docs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
