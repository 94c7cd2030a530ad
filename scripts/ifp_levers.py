"""Ways to stop clusters (issue 20, deliverable 5) for docs/results.md.

Reads a sweep run by ``ifprs sweep studies/ifp_levers.toml`` (the production-fed
pipe at 0.32 kg/s with one lever each: water pumped into the top, a hole in the
wall, a wider or oval pipe, raised wall friction; seeds 1-3) and, for the
baseline without a lever, the same case's seeds 1-5 in the error-bar record
(``studies/results/ifp-error-bars``, ``scripts/ifp_error_bars.py``). For every
lever and measure in the steady window (dispersion index of the axial density,
bursts at the mouth: mean mass and the outflow's coefficient of variation,
mean speed, the rocks' axial slip against the water at them, the outflow at
the mouth) it writes the mean over the seeds with its 95 % interval and
whether its difference from the baseline exceeds what the seeds alone give
(``ifprs.stats.exceeds_spread`` with the baseline's spread, both means over
their seeds), and the cost.

Writes the section "Ways to stop clusters: one lever at a time" of
``docs/results.md``; keeps the record under ``studies/results/ifp-levers/``.

Usage::

    .venv/bin/python scripts/ifp_levers.py runs/ifp-levers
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
from ifprs.sweep import cases, load_sweep

ROOT = Path(__file__).resolve().parents[1]
HEADING = "Ways to stop clusters: one lever at a time"

# (summary column, heading, format); the first is the one a lever is meant to lower
MEASURES = (
    ("dispersion_index", "dispersion index", ".2f"),
    ("burst_mass_kg", "mean burst at the mouth [kg]", ".3f"),
    ("outflow_cv", "outflow CV", ".2f"),
    ("mean_speed_m_s", "mean speed [m/s]", ".3f"),
    ("slip_m_s", "axial slip [m/s]", ".3f"),
    ("outflow_kg_s", "outflow at the mouth [kg/s]", ".3f"),
)
# the preset's arguments that make a lever (the rest is the baseline's)
LEVER_KEYS = ("top_inflow_m_s", "opening_along_m", "opening_half_angle_deg", "pipe_diameter_m", "oval_aspect", "wall_friction", "open_tank")


def fmt(x, spec: str) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)


def steady(r: dict) -> dict:
    """A row's measures, all missing when the case found no steady window."""
    return study_record.steady_only(r, [m for m, _, _ in MEASURES])


def baseline_rows(fixed: dict) -> list[tuple[int, dict]]:
    """The error-bar record's seeds of the lever study's baseline (its fixed arguments, no lever)."""
    rows, _ = study_record.load(ROOT / "studies" / "results" / "ifp-error-bars")
    out = []
    for r in rows.values():
        p = json.loads(r["params"])
        if r.get("status") == "ok" and all(p.get(k) == v for k, v in fixed.items() if k != "end_s") and not any(k in p for k in LEVER_KEYS):
            out.append((int(p["seed"]), r))
    return sorted(out, key=lambda sr: sr[0])


def figure(levers: dict, base_iv: dict) -> None:
    """docs/figures/ifp_levers.png: per measure (the first four of MEASURES), each lever's mean
    over its seeds with the 95 % interval, and the baseline's mean and interval as a band."""
    from ifprs import plots

    plt = plots._mpl()
    shown = MEASURES[:4]
    names = [n for n, got in levers.items() if got]
    fig, axes = plt.subplots(1, len(shown), figsize=(13, 0.45 * len(names) + 1.6), sharey=True)
    for ax, (m, head, _) in zip(axes, shown):
        b = base_iv[m]
        if b.n >= 1:
            ax.axvline(b.mean, color="0.3", lw=1)
            if b.n >= 2 and math.isfinite(b.half_width):
                ax.axvspan(b.mean - b.half_width, b.mean + b.half_width, color="0.85")
        for y, name in enumerate(names):
            iv = stats.mean_interval(steady(r)[m] for _, r in levers[name])
            if iv.n == 0:
                continue
            hw = iv.half_width if iv.n >= 2 and math.isfinite(iv.half_width) else 0.0
            ax.errorbar(iv.mean, y, xerr=hw, fmt="o", color="tab:blue" if iv.n >= 2 else "tab:orange", capsize=3)
        ax.set_title(head, fontsize=9)
        ax.grid(alpha=0.3, axis="x")
    axes[0].set_yticks(range(len(names)))
    axes[0].set_yticklabels(names, fontsize=8)
    axes[0].invert_yaxis()
    save_figure(fig, ROOT / "docs" / "figures" / "ifp_levers.png")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dir", nargs="?", default="runs/ifp-levers")
    ap.add_argument("--sweep", default=str(ROOT / "studies" / "ifp_levers.toml"))
    ap.add_argument("--docs", default=str(ROOT / "docs" / "results.md"))
    ap.add_argument("--record", default=str(ROOT / "studies" / "results" / "ifp-levers"))
    ap.add_argument("--no-figures", action="store_true")
    args = ap.parse_args()
    spec = load_sweep(args.sweep)
    run_dir = Path(args.run_dir)
    record = Path(args.record)
    rows, _ = study_record.update(record, run_dir, spec, root=ROOT)

    levers: dict[str, list[tuple[int, dict]]] = {}
    for p in cases(spec):
        name = p["label"].rsplit("-seed", 1)[0]
        levers.setdefault(name, [])
        r = rows.get(p["label"])
        if r is not None and r["status"] == "ok":
            levers[name].append((int(p["seed"]), r))
    base = baseline_rows(spec["fixed"])
    base_iv = {m: stats.mean_interval(steady(r)[m] for _, r in base) for m, _, _ in MEASURES}

    def cell(iv: stats.MeanInterval, f: str) -> str:
        # a value is missing without a steady window (every measure), or without a burst in
        # it (the burst mass) or without the water's velocity at the rocks (the slip)
        return iv.text(f, empty="not run", missing="missing")

    head = "| lever | seeds | " + " | ".join(h for _, h, _ in MEASURES) + " | wall s per simulated s |"
    lines = [head, "|---|---:|" + "---:|" * len(MEASURES) + "---:|"]
    cost = statistics.median(r["wall_s_per_simulated_s"] for _, r in base) if base else math.nan
    lines.append(
        f"| none (baseline, error-bar record) | {', '.join(str(s) for s, _ in base) or 'none yet'} | "
        + " | ".join(cell(base_iv[m], f) for m, _, f in MEASURES)
        + f" | {fmt(cost, '.0f')} |"
    )
    for name, got in levers.items():
        cells = []
        for m, _, f in MEASURES:
            iv = stats.mean_interval(steady(r)[m] for _, r in got)
            c = cell(iv, f)
            if iv.n >= 1 and base_iv[m].n >= 2:
                beyond = stats.exceeds_spread(iv.mean - base_iv[m].mean, base_iv[m], iv.n, base_iv[m].n)
                c += f" ({'+' if iv.mean >= base_iv[m].mean else '-'}{', beyond the seeds' if beyond else ', within the seeds'})"
            cells.append(c)
        cost = statistics.median(r["wall_s_per_simulated_s"] for _, r in got) if got else math.nan
        lines.append(f"| {name} | {', '.join(str(s) for s, _ in got) or 'none yet'} | " + " | ".join(cells) + f" | {fmt(cost, '.0f')} |")
    n_ok = sum(len(v) for v in levers.values())
    f = spec["fixed"]
    body = (
        f"Command: `ifprs sweep studies/ifp_levers.toml --resume` (then `.venv/bin/python scripts/ifp_levers.py {run_dir}`); "
        f"{n_ok} of {len(cases(spec))} cases run. The production-fed pipe at {f['production_kg_s']:g} kg/s ({f['angle_deg']:g} degrees, "
        f"Cd factor {f['cd_factor']:g}, {f['dx_pipe'] * 1e3:g} mm pipe cells, {spec['until_s']:g} s; equal production: every case is fed at the "
        "same rate) with one lever each (the sweep file names them), seeds 1-3, against the same pipe without a lever (its seeds in the "
        "error-bar record). Measures in the steady window (`analysis.pipe_summary`): the dispersion index of the axial density, the bursts "
        "at the mouth (`analysis.mouth_bursts`: runs of snapshot intervals whose outflow is above the window's mean; the mean mass of one, "
        "and the coefficient of variation of the outflow), the mean speed, the rocks' axial slip against the water sampled at them "
        "(`analysis.slip_velocity`), the outflow. Each cell: the mean over the seeds ± the half-width of its 95 % interval, and whether it "
        "lies above (+) or below (-) the baseline by more than the seeds alone give (t s sqrt(1/n + 1/n_base) with the baseline's s, "
        f"`stats.exceeds_spread`). Engine {git_commit(ROOT)}, {cpu_model()}, one engine thread per case, two cases at a time.\n\n"
        + "\n".join(lines)
        + "\n"
    )
    if not args.no_figures and any(levers.values()):
        figure(levers, base_iv)
        body += "\n![each lever's dispersion index, mean burst, outflow CV and mean speed against the baseline's band](figures/ifp_levers.png)\n"
    write_section(Path(args.docs), HEADING, body)
    print(f"wrote {args.docs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
