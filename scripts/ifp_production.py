"""Table and figures of the production-fed inclined fall pipe for docs/results.md.

Reads a sweep run by ``ifprs sweep studies/ifp_production.toml`` (its
``summary.parquet`` and the per-case Parquet snapshots) and writes the section
"Production-fed pipe: the steady state" of ``docs/results.md`` and the figures
``docs/figures/ifp_production_series.png`` (rocks in the test section and
outflow at the mouth over time, per rate) and
``docs/figures/ifp_velocity_over_production.png``.

For every case: the set production (the feeder's mass rate), the steady window
found by ``analysis.detect_phases``, the mean speed and the thesis's production
``N avg|u| m_p / L`` in it, and the production measured at the mouth
(``analysis.mouth_outflow``): in a steady state the mouth passes what the feeder
puts in, so their ratio checks both the steady state and the thesis's measure.

Usage::

    .venv/bin/python scripts/ifp_production.py runs/ifp-production [--no-figures]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
from ifprs.studies.docs import write_section
from ifprs.studies import record as study_record

ROOT = Path(__file__).resolve().parents[1]
from ifp_results import rel  # noqa: E402


from ifprs import analysis as an  # noqa: E402
from ifprs.sweep import build_scene, case_name, cases, load_sweep

HEADING = "Production-fed pipe: the steady state"
#: The whole pipe is steady when the mouth passes the set rate within OUTFLOW_TOL and the
#: number of rocks in the pipe changes by less than N_PIPE_TOL over the steady window.
OUTFLOW_TOL = 0.10
N_PIPE_TOL = 0.05


def whole_pipe_steady(m: dict, q: float) -> str:
    """'yes' / 'no' by OUTFLOW_TOL and N_PIPE_TOL (see the section's text), '-' without a window."""
    if not m["window"] or not m["n_pipe"] or not np.isfinite(m["outflow_mean"]):
        return "-"
    n0, n1 = m["n_pipe"]
    ok = abs(m["outflow_mean"] / q - 1.0) <= OUTFLOW_TOL and n0 > 0 and abs(n1 / n0 - 1.0) < N_PIPE_TOL
    return "yes" if ok else "no"


def fmt(x, spec: str = ".3f") -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return format(x, spec)


def measure(row: dict, series, geom) -> dict:
    """The steady state of one case from its recorded series and summary row, for the
    pipe and rocks ``geom`` of its scene."""
    s = study_record.as_series(series)
    t0, t1 = an.detect_phases(s, fed=True)
    window = (t0, t1) if t0 is not None and t1 is not None and t1 > t0 else None
    ss = an.steady_state(None, geom, series=s, fed=True)
    t = series.column("t_s").to_numpy()
    rate = series.column("outflow_kg_s").to_numpy()
    # the outflow of the intervals inside the window (a rate belongs to the interval that ends at its time)
    sel = (t > window[0]) & (t <= window[1]) & ~np.isnan(rate) if window else np.zeros(len(t), bool)
    return {
        "t": t,
        "n": s.n,
        "outflow": rate,
        "window": window,
        "mean_speed": ss.mean_speed_m_s,
        "production": ss.production_kg_s,
        "n_test": ss.n_mean,
        "outflow_mean": float(rate[sel].mean()) if sel.any() else math.nan,
        "n_pipe": (int(series.column("n_pipe").to_numpy()[t >= window[0]][0]), int(series.column("n_pipe").to_numpy()[-1])) if window else None,
        "dispersion": float(np.nanmean(series.column("dispersion_index").to_numpy()[(t >= window[0]) & (t <= window[1])])) if window else math.nan,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dir", nargs="?", default="runs/ifp-production")
    ap.add_argument("--sweep", default=str(ROOT / "studies" / "ifp_production.toml"))
    ap.add_argument("--docs", default=str(ROOT / "docs" / "results.md"))
    ap.add_argument("--record", default=str(ROOT / "studies" / "results" / "ifp-production"), help="the study's committed record (summary rows and series)")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--heading", default=HEADING, help="the docs section to write")
    ap.add_argument("--figure-prefix", default="ifp_production", help="file names of the figures under docs/figures/")
    args = ap.parse_args()
    spec = load_sweep(args.sweep)
    run_dir = Path(args.run_dir)
    rows, series = study_record.merge(Path(args.record), run_dir, spec, study_record.case_series, root=ROOT)
    lines = [
        "| set production [kg/s] | seed | pipe cells [mm] | status | steady window [s] | mean speed [m/s] | N avg|u| m_p / L [kg/s] "
        "| outflow at the mouth [kg/s] | outflow / set | rocks in test section | rocks in the pipe, window start / end | whole pipe steady | dispersion index | wall s per simulated s |",
        "|---:|---:|---:|---|---|---:|---:|---:|---:|---:|---:|---|---:|---:|",
    ]
    measured = []
    for p in cases(spec):
        r = rows.get(case_name(p))
        q, dx, seed = p["production_kg_s"], p.get("dx_pipe", 0.0075) * 1e3, p.get("seed", "-")
        if r is None or r["status"] != "ok" or r["case"] not in series:
            what = "not run" if r is None else (f"failed: {r['error'][:80]}" if r["status"] != "ok" else "ok, no series recorded")
            lines.append(f"| {q:g} | {seed} | {dx:g} | {what} | | | | | | | | | | |")
            continue
        m = measure(r, series[r["case"]], an.PipeGeometry.of(build_scene(spec, p)))
        measured.append((p, r, m))
        win = f"{m['window'][0]:.2f}-{m['window'][1]:.2f}" if m["window"] else "none found"
        lines.append(
            f"| {q:g} | {seed} | {dx:g} | ok, {r['simulated_s']:.1f} s | {win} | {fmt(m['mean_speed'])} | {fmt(m['production'])} "
            f"| {fmt(m['outflow_mean'])} | {fmt(m['outflow_mean'] / q, '.2f')} | {fmt(m['n_test'], '.0f')} "
            f"| {'%d / %d' % m['n_pipe'] if m['n_pipe'] else '-'} | {whole_pipe_steady(m, q)} "
            f"| {fmt(m['dispersion'], '.2f')} | {fmt(r['wall_s_per_simulated_s'], '.0f')} |"
        )
    f = spec["fixed"]
    body = (
        f"Command: `ifprs sweep {rel(args.sweep)} --resume` (then `.venv/bin/python scripts/ifp_production.py {run_dir}"
        + ("" if rel(args.sweep) == "studies/ifp_production.toml" else f" --sweep {rel(args.sweep)} --record {rel(args.record)} --heading '{args.heading}' --figure-prefix {args.figure_prefix}")
        + "`). "
        f"{f.get('angle_deg', 60):g} degrees, Cd factor {f.get('cd_factor', 3):g}, 14 mm rocks of 2650 kg/m^3 inserted at the set mass rate "
        "in the top 0.28 m of the closed pipe and removed 0.18 m below the mouth; the pipe starts empty; "
        f"{spec['until_s']:g} s simulated, snapshots every {spec['snapshot_every_s']:g} s, one engine thread per case; "
        "the cost column is wall time per simulated second on this 2-core host while other cases ran beside it. "
        "The steady window is found from N(t) and the mean speed of the test section as for the study; "
        "`outflow at the mouth` is the mass of rocks leaving the pipe per second, counted from the snapshots "
        "(`analysis.mouth_outflow`), averaged over the same window. The whole pipe (not only the test section) is taken "
        f"as steady when the outflow at the mouth is within {100 * OUTFLOW_TOL:g} % of the set rate and the rocks in the pipe "
        f"change by less than {100 * N_PIPE_TOL:g} % over the window.\n\n" + "\n".join(lines) + "\n"
    )
    if not args.no_figures and measured:
        from ifprs import plots

        plt = plots._mpl()
        fig_dir = ROOT / "docs" / "figures"
        fig_dir.mkdir(parents=True, exist_ok=True)
        fig, (a0, a1) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
        for p, r, m in measured:
            lab = f"{p['production_kg_s']:g} kg/s, {p.get('dx_pipe', 0.0075) * 1e3:g} mm"
            (ln,) = a0.plot(m["t"], m["n"], label=lab)
            k = 5  # 0.25 s running mean of the outflow
            ok = ~np.isnan(m["outflow"])
            rate = np.convolve(m["outflow"][ok], np.ones(k) / k, mode="same") if ok.sum() >= k else m["outflow"][ok]
            a1.plot(m["t"][ok], rate, color=ln.get_color(), label=lab)
            a1.axhline(p["production_kg_s"], color=ln.get_color(), ls=":", lw=1)
            if m["window"]:
                a0.axvspan(*m["window"], color=ln.get_color(), alpha=0.06)
        a0.set_ylabel("rocks in the test section")
        a1.set_ylabel("outflow at the mouth [kg/s]\n(0.25 s mean; dotted: set)")
        a1.set_xlabel("time [s]")
        a0.legend(fontsize=8)
        for a in (a0, a1):
            a.grid(alpha=0.3)
        fig.tight_layout()
        p1 = fig_dir / f"{args.figure_prefix}_series.png"
        fig.savefig(p1, dpi=120)
        plt.close(fig)
        fig, ax = plt.subplots(figsize=(6, 4.5))
        for dx in sorted({p.get("dx_pipe", 0.0075) for p, _, _ in measured}):
            pts = sorted((p["production_kg_s"], m["mean_speed"], m["outflow_mean"]) for p, _, m in measured if p.get("dx_pipe", 0.0075) == dx)
            ax.plot([o for _, _, o in pts], [v for _, v, _ in pts], "o-", label=f"pipe cells {dx * 1e3:g} mm")
        ax.axhspan(0.45, 0.9, color="grey", alpha=0.15, label="speeds of the lab tests, 0.16-0.64 kg/s, all angles (thesis 5.5)")
        ax.set_xlabel("production measured at the mouth [kg/s]")
        ax.set_ylabel("mean rock speed, test section [m/s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        p2 = fig_dir / ("ifp_velocity_over_production.png" if args.figure_prefix == "ifp_production" else f"{args.figure_prefix}_velocity.png")
        fig.savefig(p2, dpi=120)
        plt.close(fig)
        print(p1, p2)
        body += f"\n![rocks in the test section and outflow at the mouth over time](figures/{p1.name})\n"
        body += f"\n![mean speed over production](figures/{p2.name})\n"
    write_section(Path(args.docs), args.heading, body)
    print(f"wrote {args.docs}")
    print(json.dumps([{k: v for k, v in m.items() if k not in ("t", "n", "outflow")} | {"q": p["production_kg_s"]} for p, _, m in measured], default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
