"""Smaller rocks and several sizes (issue 20, deliverables 3 and 4) for docs/results.md.

Reads a sweep run by ``ifprs sweep studies/ifp_sizes.toml`` (the thesis scene at 60
degrees and 2.5 % of the pipe's volume with 10, 7 and 5 mm rocks, three sizes at
once and a uniform 10-18 mm gradation; seeds 1-2) and, for the 14 mm rocks of the
study, the same scene's seeds in the error-bar record. Per case, the mean over its
seeds with the 95 % interval (``ifprs.stats``) of the steady mean speed, the
dispersion index, the clusters of three or more rocks and their mean size, the
off-wall fraction, and for the mixes the mean speed of each size class
(``analysis.speed_by_size``); the figure draws the dispersion index over time
(seed 1 of each case), to see whether clusters form and fall apart faster.

Writes the section "Smaller rocks and several sizes" of ``docs/results.md`` and the
figure ``docs/figures/ifp_sizes_dispersion.png``; keeps the record under
``studies/results/ifp-sizes/``.

Usage::

    .venv/bin/python scripts/ifp_sizes.py runs/ifp-sizes [--no-figures]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from pathlib import Path

from ifprs import stats
from ifprs.studies import record as study_record
from ifprs.studies.docs import save_figure, cpu_model, git_commit, write_section
from ifprs.sweep import build_scene, cases, load_sweep

ROOT = Path(__file__).resolve().parents[1]
HEADING = "Smaller rocks and several sizes"
MEASURES = (
    ("mean_speed_m_s", "mean speed [m/s]", ".3f"),
    ("dispersion_index", "dispersion index", ".2f"),
    ("clusters", "clusters >= 3", ".1f"),
    ("cluster_size", "rocks per cluster", ".1f"),
    ("off_wall_fraction", "off-wall fraction", ".3f"),
)


def cell(iv: stats.MeanInterval, f: str) -> str:
    return iv.text(f, empty="not run")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dir", nargs="?", default="runs/ifp-sizes")
    ap.add_argument("--sweep", default=str(ROOT / "studies" / "ifp_sizes.toml"))
    ap.add_argument("--docs", default=str(ROOT / "docs" / "results.md"))
    ap.add_argument("--record", default=str(ROOT / "studies" / "results" / "ifp-sizes"))
    ap.add_argument("--no-figures", action="store_true")
    args = ap.parse_args()
    spec = load_sweep(args.sweep)
    run_dir, record = Path(args.run_dir), Path(args.record)
    rows, series = study_record.update(record, run_dir, spec, root=ROOT)
    eb_rows, eb_series = study_record.load(ROOT / "studies" / "results" / "ifp-error-bars")

    groups: dict[str, list[dict]] = {}
    first: dict[str, str] = {}
    for r in eb_rows.values():  # the 14 mm rocks of the study at the same angle
        p = json.loads(r["params"])
        if r.get("status") == "ok" and p.get("angle_deg") == spec["fixed"]["angle_deg"] and p.get("production_kg_s") is None:
            groups.setdefault("d14mm (error-bar record)", []).append(r)
            if p.get("seed") == 1:
                first["d14mm (error-bar record)"] = r["case"]
    counts = {"d14mm (error-bar record)": 550}
    for p in cases(spec):
        name = p["label"].rsplit("-seed", 1)[0]
        groups.setdefault(name, [])
        counts[name] = sum(g["count"] for g in build_scene(spec, p)["particles"])
        r = rows.get(p["label"])
        if r is not None and r["status"] == "ok":
            groups[name].append(r)
            if p["seed"] == 1:
                first[name] = p["label"]

    lines = [
        "| case | seeds | rocks | " + " | ".join(h for _, h, _ in MEASURES) + " | speed per size class [m/s] | wall s per simulated s |",
        "|---|---:|---:|" + "---:|" * len(MEASURES) + "---|---:|",
    ]
    for name, got in groups.items():
        n_rocks = counts.get(name)
        classes: dict[tuple, list[float]] = {}
        for r in got:
            for lo, hi, v, _n in json.loads(r.get("speed_by_size") or "[]"):
                classes.setdefault((round(lo * 1e3, 1), round(hi * 1e3, 1)), []).append(v)
        per_size = "; ".join(
            (f"{lo:g} mm" if lo == hi else f"{lo:g}-{hi:g} mm") + f": {statistics.mean(vs):.3f}" for (lo, hi), vs in sorted(classes.items())
        ) if len(classes) > 1 else "-"
        cost = statistics.median(r["wall_s_per_simulated_s"] for r in got) if got else math.nan
        ivs = [stats.mean_interval(r.get(m) for r in got) for m, _, _ in MEASURES]
        lines.append(
            f"| {name} | {len(got)} | {n_rocks if n_rocks is not None else '-'} | "
            + " | ".join(cell(iv, f) for iv, (_, _, f) in zip(ivs, MEASURES))
            + f" | {per_size} | {'-' if math.isnan(cost) else format(cost, '.0f')} |"
        )
    n_ok = sum(len(v) for k, v in groups.items() if not k.startswith("d14mm"))
    body = (
        f"Command: `ifprs sweep studies/ifp_sizes.toml --resume` (then `.venv/bin/python scripts/ifp_sizes.py {run_dir}`); "
        f"{n_ok} of {len(cases(spec))} cases run. The thesis scene at {spec['fixed']['angle_deg']:g} degrees (Cd factor 3, thesis grid, rocks "
        "placed at random over the whole pipe at t = 0, 3 s) at the same 2.5 % of the pipe's volume with smaller rocks, three sizes by "
        "volume thirds and a uniform gradation (the sweep file names them), against the study's 14 mm rocks; mean over the seeds ± its "
        "95 % interval; steady window and cluster statistics as in the study table; speed per size class in the steady window "
        f"(`analysis.speed_by_size`). Engine {git_commit(ROOT)}, {cpu_model()}, one engine thread per case, two cases at a time.\n\n"
        + "\n".join(lines)
        + "\n"
    )
    if not args.no_figures and first:
        from ifprs import plots

        plt = plots._mpl()
        fig, ax = plt.subplots(figsize=(8, 4.5))
        for name, case in first.items():
            t = (series.get(case) if case in series else eb_series.get(case))
            if t is None:
                continue
            ax.plot(t.column("t_s").to_numpy(), t.column("dispersion_index").to_numpy(), label=name)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("dispersion index of the axial density")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        save_figure(fig, ROOT / "docs" / "figures" / "ifp_sizes_dispersion.png")
        body += "\n![dispersion index over time, seed 1 of each case](figures/ifp_sizes_dispersion.png)\n"
    write_section(Path(args.docs), HEADING, body)
    print(f"wrote {args.docs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
