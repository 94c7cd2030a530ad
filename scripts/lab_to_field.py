"""Lab to field (issue 20, deliverable 6) for docs/results.md.

Reads a sweep run by ``ifprs sweep studies/ifp_field.toml`` (the thesis scene at 60
degrees scaled 8x by Froude similarity, ``scenes.field_fall_pipe``; seeds 1-3) and the
lab scene's seeds in the error-bar record (``studies/results/ifp-error-bars``), and
writes, per scale, the dimensionless steady speed ``u / sqrt(g d_p)``, the
dimensionless production ``Q / (rho_p sqrt(g) d_p^2.5)`` (Q at the lab scale times
``scale**2.5`` under Froude similarity), the dispersion index, each as the mean over
the seeds with its 95 % interval (``ifprs.stats``), and the cost per simulated
second. The Reynolds-number effect on the drag alone is estimated for one rock
settling in still water: its terminal speed from the Brown & Lawler (2003) drag
curve, ``Cd = 24/Re (1 + 0.150 Re^0.681) + 0.407 / (1 + 8710/Re)``, times the Cd
factor, at both scales (the drag law the engine uses, `forces.drag_law` =
`brown_lawler`, evaluated here independently).

Writes the section "Lab to field: Froude scaling" of ``docs/results.md`` and keeps the
record under ``studies/results/ifp-field/``.

Usage::

    .venv/bin/python scripts/lab_to_field.py runs/ifp-field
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
from ifprs.sweep import case_name, cases, load_sweep

ROOT = Path(__file__).resolve().parents[1]
HEADING = "Lab to field: Froude scaling"
G = 9.81
RHO_F, NU = 998.2, 1.0e-6  # the preset's water (scenes.WATER)


def brown_lawler_cd(re: float) -> float:
    """Brown & Lawler (2003), eq. 19: the drag coefficient of a sphere for Re < 2e5."""
    return 24.0 / re * (1.0 + 0.150 * re**0.681) + 0.407 / (1.0 + 8710.0 / re)


def terminal_speed(d: float, rho_p: float, cd_factor: float) -> tuple[float, float]:
    """(terminal speed [m/s], its Reynolds number) of a sphere of diameter ``d`` settling in
    still water: ``(rho_p - rho_f) g pi d^3 / 6 = cd_factor Cd(Re) rho_f pi d^2 w^2 / 8``,
    solved by bisection on ``w``."""
    lo, hi = 1e-6, 100.0
    for _ in range(200):
        w = 0.5 * (lo + hi)
        re = w * d / NU
        drag = cd_factor * brown_lawler_cd(re) * RHO_F * math.pi * d * d * w * w / 8.0
        weight = (rho_p - RHO_F) * G * math.pi * d**3 / 6.0
        lo, hi = (w, hi) if drag < weight else (lo, w)
    return w, w * d / NU


def figure(lab: list, lab_series: dict, field: list, field_series: dict, d_lab: float, scale: float) -> None:
    """docs/figures/lab_to_field.png: per seed, the test section's mean speed as u / sqrt(g d_p)
    and its dispersion index against time in lab seconds (field times / sqrt(scale))."""
    from ifprs import plots

    plt = plots._mpl()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    for rows, series, k, colour, name in ((lab, lab_series, 1.0, "tab:blue", "lab"), (field, field_series, scale, "tab:red", f"field x{scale:g}")):
        for i, r in enumerate(rows):
            t = series.get(r["case"])
            if t is None:
                continue
            ts = t.column("t_s").to_numpy() / math.sqrt(k)
            u = t.column("mean_speed_m_s").to_numpy() / math.sqrt(G * d_lab * k)
            a1.plot(ts, u, color=colour, alpha=0.6, lw=1, label=name if i == 0 else None)
            a2.plot(ts, t.column("dispersion_index").to_numpy(), color=colour, alpha=0.6, lw=1, label=name if i == 0 else None)
    a1.set_xlabel("time [lab s]")
    a1.set_ylabel("test section mean speed u / sqrt(g d_p)")
    a2.set_xlabel("time [lab s]")
    a2.set_ylabel("dispersion index of the axial density")
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    save_figure(fig, ROOT / "docs" / "figures" / "lab_to_field.png")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dir", nargs="?", default="runs/ifp-field")
    ap.add_argument("--sweep", default=str(ROOT / "studies" / "ifp_field.toml"))
    ap.add_argument("--docs", default=str(ROOT / "docs" / "results.md"))
    ap.add_argument("--record", default=str(ROOT / "studies" / "results" / "ifp-field"))
    ap.add_argument("--no-figures", action="store_true")
    args = ap.parse_args()
    spec = load_sweep(args.sweep)
    run_dir, record = Path(args.run_dir), Path(args.record)
    rows, field_series = study_record.update(record, run_dir, spec, root=ROOT)
    f = spec["fixed"]
    scale, d_lab, rho_p = float(f["scale"]), 0.014, 2650.0

    field = [rows[case_name(p)] for p in cases(spec) if case_name(p) in rows and rows[case_name(p)]["status"] == "ok"]
    lab_rows, lab_series = study_record.load(ROOT / "studies" / "results" / "ifp-error-bars")
    lab = []
    for r in lab_rows.values():
        p = json.loads(r["params"])
        if r.get("status") == "ok" and p.get("angle_deg") == f["angle_deg"] and p.get("production_kg_s") is None and p.get("cd_factor") == f["cd_factor"]:
            lab.append(r)

    def line(name: str, got: list, k: float) -> str:
        d = d_lab * k
        u = stats.mean_interval(r.get("mean_speed_m_s") / math.sqrt(G * d) for r in got)
        q = stats.mean_interval(r.get("production_kg_s") / (rho_p * math.sqrt(G) * d**2.5) for r in got)
        di = stats.mean_interval(r.get("dispersion_index") for r in got)
        cost = statistics.median(r["wall_s_per_simulated_s"] for r in got) if got else math.nan

        def c(iv, spec):
            return iv.text(spec, empty="not run")

        return f"| {name} | {len(got)} | {c(u, '.4f')} | {c(q, '.4f')} | {c(di, '.2f')} | {'-' if math.isnan(cost) else format(cost, '.0f')} | {'-' if math.isnan(cost) else format(cost * math.sqrt(k), '.0f')} |"

    table = [
        "| scale | seeds | u / sqrt(g d_p) | Q / (rho_p sqrt(g) d_p^2.5) | dispersion index | wall s per simulated s | wall s per lab-equivalent s |",
        "|---|---:|---:|---:|---:|---:|---:|",
        line("lab (120 mm pipe, 14 mm rocks)", lab, 1.0),
        line(f"field x{scale:g} ({120 * scale:g} mm pipe, {14 * scale:g} mm rocks)", field, scale),
    ]
    w1, re1 = terminal_speed(d_lab, rho_p, f["cd_factor"])
    w8, re8 = terminal_speed(d_lab * scale, rho_p, f["cd_factor"])
    drag = [
        "| scale | d_p [mm] | terminal speed [m/s] | Re | Cd (Brown & Lawler) | w_t / sqrt(g d_p) |",
        "|---|---:|---:|---:|---:|---:|",
        f"| lab | {d_lab * 1e3:g} | {w1:.3f} | {re1:.0f} | {brown_lawler_cd(re1):.3f} | {w1 / math.sqrt(G * d_lab):.4f} |",
        f"| field x{scale:g} | {d_lab * scale * 1e3:g} | {w8:.3f} | {re8:.0f} | {brown_lawler_cd(re8):.3f} | {w8 / math.sqrt(G * d_lab * scale):.4f} |",
    ]
    ratio = (w8 / math.sqrt(G * d_lab * scale)) / (w1 / math.sqrt(G * d_lab))
    body = (
        f"Command: `ifprs sweep studies/ifp_field.toml --resume` (then `.venv/bin/python scripts/lab_to_field.py {run_dir}`); "
        f"{len(field)} of {len(cases(spec))} field cases run. The thesis scene at {f['angle_deg']:g} degrees (550 rocks at random at t = 0, "
        f"Cd factor {f['cd_factor']:g}, thesis grid) and the same scene scaled {scale:g}x by Froude similarity (`scenes.field_fall_pipe`: "
        "lengths x scale, times and speeds x sqrt(scale), Young's modulus x scale; the same water), each over the seeds it has "
        "(the lab's from the error-bar record), 3 lab seconds, the test section the lower half of each pipe. Under exact similarity both "
        "rows would agree in every dimensionless column; without water the scaled DEM is the lab's to round-off "
        "(`tests/python/test_field_scale.py`), so what differs here is the flow at a Reynolds number "
        f"{scale**1.5:.1f} times the lab's. Mean ± 95 % interval over the seeds (`ifprs.stats`); engine {git_commit(ROOT)}, {cpu_model()}.\n\n"
        + "\n".join(table)
        + "\n\nThe drag alone: one rock settling in still water with the drag law and Cd factor of the scene (Brown & Lawler 2003, "
        f"computed independently of the engine): the dimensionless terminal speed of the field rock is {ratio:.3f} times the lab's.\n\n"
        + "\n".join(drag)
        + "\n"
    )
    if not args.no_figures and field:
        figure(lab, lab_series, field, field_series, d_lab, scale)
        body += (
            "\n![the test section's mean speed and dispersion index over time, lab and field seeds, in the lab's units]"
            "(figures/lab_to_field.png)\n"
        )
    write_section(Path(args.docs), HEADING, body)
    print(f"wrote {args.docs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
