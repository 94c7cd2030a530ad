"""Error bars of the study (issue 20, deliverable 1) for docs/results.md.

Reads a sweep run by ``ifprs sweep studies/ifp_error_bars.toml`` (its
``summary.parquet`` and, for the record's series, the per-case snapshots):
the study's 550-rock, Cd-factor-3 cases at 30-90 degrees and the
production-fed pipe at 0.32 and 0.64 kg/s, each with seeds 1-5. For every
case and measure (steady mean speed, the thesis's production
``N avg|u| m_p / L``, the outflow at the mouth, the dispersion index of the
axial density, the fraction of rocks more than a diameter off the wall) it
writes the mean over the seeds, the 95 % confidence interval of that mean
(Student's t, ``ifprs.stats.mean_interval``) and the seed-to-seed standard
deviation, and it compares the single-seed records of the study
(``studies/results/ifp-study``) and of the production-fed pipe
(``studies/results/ifp-production``) with that spread.

Writes the section "Error bars: five seeds per case" of ``docs/results.md``
and the figure ``docs/figures/ifp_error_bars.png``; keeps the record under
``studies/results/ifp-error-bars/``, so that a later session continues the
sweep with ``--resume`` (see the sweep file).

Usage::

    .venv/bin/python scripts/ifp_error_bars.py runs/ifp-error-bars [--no-figures]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from pathlib import Path

import ifp_production  # the sibling script's steady state of a production-fed case (scripts/ is on the path)
from ifprs import analysis as an
from ifprs import stats
from ifprs.studies import record as study_record
from ifprs.studies.docs import cpu_model, git_commit, write_section
from ifprs.sweep import build_scene, case_name, cases, load_sweep

ROOT = Path(__file__).resolve().parents[1]
HEADING = "Error bars: five seeds per case"

# (summary column, table heading, format)
MEASURES = (
    ("mean_speed_m_s", "mean speed [m/s]", ".3f"),
    ("production_kg_s", "production N avg|u| m_p / L [kg/s]", ".3f"),
    ("outflow_kg_s", "outflow at the mouth [kg/s]", ".3f"),
    ("dispersion_index", "dispersion index", ".2f"),
    ("off_wall_fraction", "off-wall fraction", ".3f"),
)
# keys that name neither the case nor its scene's physics: the seed, the run's length, and
# for a production-fed case the preset's arguments that its feeder overrides
NOT_CASE = ("seed", "end_s")
FED_IGNORES = ("n_particles", "placement")


def group_key(p: dict) -> tuple:
    """The case without its seed (and run length), as a sorted tuple of items."""
    drop = NOT_CASE + (FED_IGNORES if p.get("production_kg_s") is not None else ())
    return tuple(sorted((k, v) for k, v in p.items() if k not in drop))


def label(key: tuple) -> str:
    p = dict(key)
    if p.get("production_kg_s") is not None:
        return f"{p['angle_deg']:g} deg, fed {p['production_kg_s']:g} kg/s, {p.get('dx_pipe', 0.0075) * 1e3:g} mm cells"
    return f"{p['angle_deg']:g} deg, all at t = 0, {p.get('dx_pipe', 0.0075) * 1e3:g} mm cells"


def fmt(x, spec: str) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)


def cell(iv: stats.MeanInterval, spec: str) -> str:
    return iv.text(spec, std=True)


def seed_cell(row: dict | None, m: str, spec: str) -> str:
    """One seed's value of measure ``m`` (blank: not run; "no window": no steady window)."""
    if row is None:
        return ""
    v = row.get(m)
    return "no window" if v is None or math.isnan(v) else format(v, spec)


def single_seed_records() -> dict:
    """The earlier single-seed rows (the study's and the production-fed pipe's records), by group
    key. A production-fed row's measures are taken again from its recorded series with the
    production script's steady state (``scripts/ifp_production.py``, the numbers results.md
    quotes; the summary rows of that record were written with an older window detection)."""
    out = {}
    for study in ("ifp-study", "ifp-production"):
        spec = load_sweep(ROOT / "studies" / f"{study.replace('-', '_')}.toml")
        rows, series = study_record.load(ROOT / "studies" / "results" / study)
        for r in rows.values():
            if r.get("status") != "ok":
                continue
            p = json.loads(r["params"])
            if p.get("seed", 1) != 1 or p.get("placement", "random") != "random" or p.get("gamma", 1.0) != 1.0 or "dt_s" in p:
                continue
            if study == "ifp-production":
                if r["case"] not in series:
                    continue
                m = ifp_production.measure(r, series[r["case"]], an.PipeGeometry.of(build_scene(spec, p)))
                r = {**r, "mean_speed_m_s": m["mean_speed"], "production_kg_s": m["production"], "outflow_kg_s": m["outflow_mean"], "dispersion_index": m["dispersion"]}
            out[(study, group_key({"n_particles": 550, "placement": "random", **p}))] = r
    return out


# The study's single-seed comparisons (studies/results/ifp-study, 550 rocks): (what, the
# varied parameters, the baseline's), each at the angles where both ran
STUDY_PAIRS = (
    ("lattice against random placement", {"placement": "lattice"}, {}),
    ("Cd factor 1 against 3", {"cd_factor": 1.0}, {}),
    ("Cd factor 2 against 3", {"cd_factor": 2.0}, {}),
    ("gamma 3 against 1", {"gamma": 3.0}, {}),
    ("dt 1e-3 s against 2e-3 s", {"dt_s": 0.001}, {}),
)


def study_differences(intervals: dict) -> str:
    """Section text: each single-seed comparison of the study's record against the seed spread
    of the 550-rock, Cd-factor-3 case at its angle."""
    rows, _ = study_record.load(ROOT / "studies" / "results" / "ifp-study")
    by = {}
    for r in rows.values():
        if r.get("status") == "ok":
            by[tuple(sorted(json.loads(r["params"]).items()))] = r
    base_of = {dict(k)["angle_deg"]: ivs for k, ivs in intervals.items() if dict(k).get("production_kg_s") is None}
    lines = [
        "| comparison | angle [deg] | measure | varied | baseline | difference | t s sqrt(2) | beyond the seed spread? |",
        "|---|---:|---|---:|---:|---:|---:|---|",
    ]
    for what, varied, _ in STUDY_PAIRS:
        for angle in (30.0, 45.0, 60.0, 75.0, 90.0):
            base_p = {"angle_deg": angle, "cd_factor": 3.0, "n_particles": 550, "placement": "random", "seed": 1}
            a, b = by.get(tuple(sorted({**base_p, **varied}.items()))), by.get(tuple(sorted(base_p.items())))
            ivs = base_of.get(angle)
            if a is None or b is None or ivs is None:
                continue
            for m, h, f in (MEASURES[0], MEASURES[3], MEASURES[4]):
                iv = ivs[m]
                va, vb = a.get(m), b.get(m)
                if va is None or vb is None or math.isnan(va) or math.isnan(vb):
                    continue
                beyond = stats.exceeds_spread(va - vb, iv)
                bound = stats.t_quantile(0.975, iv.n - 1) * iv.std * math.sqrt(2.0) if iv.n >= 2 else math.nan
                verdict = "not known (fewer than 2 seeds)" if beyond is None else ("yes" if beyond else "no")
                lines.append(f"| {what} | {angle:g} | {h} | {format(va, f)} | {format(vb, f)} | {format(va - vb, '+' + f)} | {fmt(bound, f)} | {verdict} |")
    return (
        "The study's single-seed comparisons (`studies/results/ifp-study`, 550 rocks, seed 1, one engine) against the seed "
        "spread above: a difference between two single runs exceeds what the seeds alone give when it is larger than "
        "t s sqrt(2), with s and t of the 550-rock, Cd-factor-3 case at that angle (the varied case taken to have the same "
        "spread; a lattice placement has no random draw, so its own runs do not scatter with the seed, but the flow that "
        "follows is as chaotic).\n\n" + "\n".join(lines) + "\n"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dir", nargs="?", default="runs/ifp-error-bars")
    ap.add_argument("--sweep", default=str(ROOT / "studies" / "ifp_error_bars.toml"))
    ap.add_argument("--docs", default=str(ROOT / "docs" / "results.md"))
    ap.add_argument("--record", default=str(ROOT / "studies" / "results" / "ifp-error-bars"), help="the study's committed record")
    ap.add_argument("--no-figures", action="store_true")
    args = ap.parse_args()
    spec = load_sweep(args.sweep)
    run_dir = Path(args.run_dir)
    # measures added to the summary since a case ran (slip, bursts) come from the snapshots still here
    rows, _series = study_record.update(Path(args.record), run_dir, spec, root=ROOT)

    groups: dict[tuple, list[tuple[int, dict]]] = {}
    for p in cases(spec):
        groups.setdefault(group_key(p), [])
        r = rows.get(case_name(p))
        if r is not None and r["status"] == "ok":
            r = {**r, **study_record.steady_only(r, [m for m, _, _ in MEASURES])}
            groups[group_key(p)].append((int(p["seed"]), r))
    n_cases = len(cases(spec))
    n_ok = sum(len(v) for v in groups.values())
    failed = [r["case"] for r in rows.values() if r["status"] != "ok"]

    head = "| case | seeds | " + " | ".join(h for _, h, _ in MEASURES) + " | wall s per simulated s (median) |"
    lines = [head, "|---|---:|" + "---:|" * len(MEASURES) + "---:|"]
    intervals: dict[tuple, dict[str, stats.MeanInterval]] = {}
    for key, got in groups.items():
        ivs = {m: stats.mean_interval(r.get(m) for _, r in got) for m, _, _ in MEASURES}
        intervals[key] = ivs
        seeds = ", ".join(str(s) for s, _ in sorted(got, key=lambda sr: sr[0])) or "none yet"
        cost = statistics.median(r["wall_s_per_simulated_s"] for _, r in got) if got else math.nan
        lines.append(f"| {label(key)} | {seeds} | " + " | ".join(cell(ivs[m], f) for m, _, f in MEASURES) + f" | {fmt(cost, '.0f')} |")

    per_seed = ["| case | measure | " + " | ".join(f"seed {s}" for s in range(1, 6)) + " |", "|---|---|" + "---:|" * 5]
    for key, got in groups.items():
        by_seed = dict(got)
        for m, h, f in (MEASURES[0], MEASURES[3]):
            per_seed.append(f"| {label(key)} | {h} | " + " | ".join(seed_cell(by_seed.get(s), m, f) for s in range(1, 6)) + " |")

    # the single-seed records of the study and the production-fed pipe against today's spread
    older = single_seed_records()
    cmp = [
        "| case | measure | earlier record (seed 1) | today's mean over seeds | difference | beyond the seed spread? |",
        "|---|---|---:|---:|---:|---|",
    ]
    for key, ivs in intervals.items():
        for (study, k), r in older.items():
            if k != key:
                continue
            for m, h, f in (MEASURES[0], MEASURES[1], MEASURES[3]):
                iv, old = ivs[m], r.get(m)
                if old is None or math.isnan(old) or iv.n == 0:
                    continue
                beyond = stats.exceeds_spread(old - iv.mean, iv, 1, iv.n)
                verdict = "not known (fewer than 2 seeds)" if beyond is None else ("yes" if beyond else "no")
                cmp.append(f"| {label(key)} ({study}) | {h} | {format(old, f)} | {cell(iv, f)} | {format(old - iv.mean, '+' + f)} | {verdict} |")

    body = (
        f"Command: `ifprs sweep studies/ifp_error_bars.toml --resume` (then `.venv/bin/python scripts/ifp_error_bars.py {run_dir}`); "
        f"{n_ok} of {n_cases} cases run" + (f", {len(failed)} failed ({', '.join(failed)})" if failed else "") + ". "
        "The study's 550-rock, Cd-factor-3 scene at the five angles (thesis grid, 7.5 mm pipe cells, all rocks placed at random at t = 0, "
        "3 s) and the production-fed pipe at 0.32 and 0.64 kg/s (60 degrees, 15 mm pipe cells, 8 s), each with seeds 1-5; the seed "
        "draws the random placement (or the feeder's positions), nothing else changes. Measures as in the study table "
        "(`analysis.pipe_summary`: steady window, thesis 5.5.2; off-wall fraction and dispersion index of `analysis.classify`). "
        "Each cell: mean over the seeds ± the half-width of the 95 % confidence interval of that mean (Student's t with "
        "n - 1 degrees of freedom, `ifprs.stats.mean_interval`), and in brackets the seed-to-seed standard deviation s. "
        "A single run of another model or setting differs from one of these cases beyond the seeds' spread when the "
        "difference exceeds t s sqrt(2) (both single runs), or t s sqrt(1 + 1/n) against the mean of n seeds "
        f"(`stats.exceeds_spread`). One engine thread per case, two cases at a time (the cost column is a load-dependent wall time, not a benchmark: part of the study ran beside a CI build); engine {git_commit(ROOT)}, {cpu_model()}.\n\n"
        + "\n".join(lines)
        + "\n\nPer seed (mean speed [m/s] and dispersion index):\n\n"
        + "\n".join(per_seed)
        + "\n\nThe earlier single-seed records (`studies/results/ifp-study`, `studies/results/ifp-production`, run on the engine of "
        "2026-12-18 to 2026-12-20, whose round-off differs from today's) against today's seeds: the difference of one run from the mean of n "
        "is beyond the seed spread when it exceeds t s sqrt(1 + 1/n).\n\n"
        + "\n".join(cmp)
        + "\n"
    )

    body += "\n" + study_differences(intervals)

    if not args.no_figures and n_ok:
        from ifprs import plots

        plt = plots._mpl()
        fig_dir = ROOT / "docs" / "figures"
        fig_dir.mkdir(parents=True, exist_ok=True)
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
        angle_keys = sorted((k for k in groups if dict(k).get("production_kg_s") is None), key=lambda k: dict(k)["angle_deg"])
        for ax, (m, h, _) in zip(axes, (MEASURES[0], MEASURES[3])):
            a = [dict(k)["angle_deg"] for k in angle_keys]
            for k in angle_keys:
                for _s, r in groups[k]:
                    ax.plot(dict(k)["angle_deg"], r.get(m), ".", color="0.6")
            means = [intervals[k][m].mean for k in angle_keys]
            half = [0.0 if math.isnan(intervals[k][m].half_width) else intervals[k][m].half_width for k in angle_keys]
            ax.errorbar(a, means, yerr=half, fmt="o-", capsize=4, label="mean over seeds, 95 % interval")
            old = [(dict(k)["angle_deg"], older[("ifp-study", k)].get(m)) for k in angle_keys if ("ifp-study", k) in older]
            if old:
                ax.plot([x for x, _ in old], [y for _, y in old], "s", mfc="none", color="C3", label="study record (seed 1, earlier engine)")
            ax.plot([], [], ".", color="0.6", label="each seed")
            ax.set_xlabel("pipe angle above horizontal [deg]")
            ax.set_ylabel(h)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        fig.suptitle("550 rocks, Cd factor 3, thesis grid: seed-to-seed spread")
        fig.tight_layout()
        path = fig_dir / "ifp_error_bars.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        print(path)
        body += "\n![mean speed and dispersion index over the angle: each seed, the mean and its 95 % interval](figures/ifp_error_bars.png)\n"
    write_section(Path(args.docs), HEADING, body)
    print(f"wrote {args.docs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
