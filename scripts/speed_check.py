"""Issue 17's accuracy check: the study's 60-degree case before and after the speed work.

    target/against/<b7f574a>/venv/bin/ifprs sweep studies/speed_check.toml --out runs/speed-check-old --workers 2
    .venv/bin/ifprs sweep studies/speed_check.toml --out runs/speed-check-new --workers 2
    .venv/bin/python scripts/speed_check.py runs/speed-check-old runs/speed-check-new --record --docs

Reads the two sweeps' ``summary.parquet`` (seeds 1-3 of ``studies/speed_check.toml``:
60 degrees, 550 rocks of 14 mm, Cd factor 3, the thesis's numerics, 3 s), and for each
steady-window quantity reports the old engine's seed mean and its seed-to-seed range
(min-max over the seeds), the new engine's seed mean and per-seed values, and whether
the new mean lies inside the old range (the issue's acceptance test: "within the
seed-to-seed spread of today's record"). The new engine's runs are not bit for bit the
old ones (the pressure solver's hierarchy and its single-precision cycle change the
solution at the solver tolerance, and the particle system is chaotic), so the check is
statistical: the per-seed differences are of the size of the seed-to-seed ones.

``--record`` copies both summaries into ``studies/results/speed-check/``; ``--docs``
writes the table into docs/verification.md. Exit status 1 when a quantity's new mean
falls outside the old range.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import sys
from pathlib import Path

import pyarrow.parquet as pq
from ifprs.studies.docs import cpu_model, git_commit, write_section

ROOT = Path(__file__).resolve().parents[1]

HEADING = "Speed work against the engine before it (issue 17: the 60-degree case, seeds 1-3)"

# (summary column, label, format): the steady-window quantities of the study's tables
QUANTITIES = [
    ("mean_speed_m_s", "mean rock speed [m/s]", ".3f"),
    ("production_kg_s", "production [kg/s]", ".3f"),
    ("outflow_kg_s", "outflow at the mouth [kg/s]", ".3f"),
    ("dispersion_index", "dispersion index [-]", ".2f"),
    ("cluster_size", "cluster size [rocks]", ".1f"),
    ("off_wall_fraction", "off-wall fraction [-]", ".4f"),
]


def rows_by_seed(run: Path) -> dict[int, dict]:
    path = run / "summary.parquet"
    if not path.exists():
        raise SystemExit(f"{path}: no summary (run the sweep first: see the module doc)")
    out = {}
    for r in pq.read_table(path).to_pylist():
        if r.get("status") != "ok":
            raise SystemExit(f"{path}: case {r['case']} has status {r.get('status')!r}: {r.get('error')}")
        out[int(json.loads(r["params"])["seed"])] = r
    return out


def compare(old: dict[int, dict], new: dict[int, dict]) -> tuple[list[dict], bool]:
    seeds = sorted(set(old) & set(new))
    if len(seeds) < 2:
        raise SystemExit(f"need at least two seeds in both runs, have {seeds}")
    table, ok = [], True
    for key, label, spec in QUANTITIES:
        o = [old[s][key] for s in seeds]
        n = [new[s][key] for s in seeds]
        mo, mn = statistics.fmean(o), statistics.fmean(n)
        inside = min(o) <= mn <= max(o)
        ok &= inside
        table.append(dict(key=key, label=label, spec=spec, old=o, new=n, old_mean=mo, new_mean=mn,
                          old_range=(min(o), max(o)), inside=inside,
                          largest_seed_diff=max(abs(a - b) for a, b in zip(o, n)),
                          old_spread=max(o) - min(o)))
    return table, ok


def markdown(table: list[dict], seeds: list[int], old: dict[int, dict], new: dict[int, dict], cpu: str, rev: str) -> str:
    f = lambda x, s: format(x, s)  # noqa: E731
    lines = [
        f"Seeds {', '.join(map(str, seeds))}; the old engine is commit b7f574a (built by benches/against.py), the new one "
        f"{rev}; both on one host ({cpu}), 1 thread per case. Acceptance: the new seed mean inside the old "
        "engine's seed-to-seed range.",
        "",
        "| quantity | old: per seed | old mean [range] | new: per seed | new mean | largest per-seed change | inside |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in table:
        s = r["spec"]
        lines.append(
            f"| {r['label']} | {' / '.join(f(x, s) for x in r['old'])} | {f(r['old_mean'], s)} "
            f"[{f(r['old_range'][0], s)}, {f(r['old_range'][1], s)}] | {' / '.join(f(x, s) for x in r['new'])} "
            f"| {f(r['new_mean'], s)} | {f(r['largest_seed_diff'], s)} (spread {f(r['old_spread'], s)}) "
            f"| {'yes' if r['inside'] else '**no**'} |"
        )
    steps_o = [old[s]["steps"] for s in seeds]
    steps_n = [new[s]["steps"] for s in seeds]
    lines += [
        "",
        f"Steps per run (adaptive dt): old {' / '.join(map(str, steps_o))}, new {' / '.join(map(str, steps_n))}. "
        "The sweeps' wall times are not a speed measurement (the runs shared the host with other work); the step's "
        "cost is in docs/benchmarks.md.",
        "",
        "Regenerate: the commands in `scripts/speed_check.py`'s module doc (record in `studies/results/speed-check/`).",
    ]
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", type=Path, help="the sweep run by the engine before the speed work")
    ap.add_argument("new", type=Path, help="the sweep run by this checkout")
    ap.add_argument("--record", action="store_true", help="copy both summaries into studies/results/speed-check/")
    ap.add_argument("--docs", action="store_true", help="write the table into docs/verification.md")
    ap.add_argument("--new-rev", default=None, help="the commit that ran the new sweep (default: the checkout's)")
    ap.add_argument("--cpu", default=None, help="the CPU the sweeps ran on (default: this host's)")
    a = ap.parse_args()
    old, new = rows_by_seed(a.old), rows_by_seed(a.new)
    table, ok = compare(old, new)
    seeds = sorted(set(old) & set(new))
    rev = a.new_rev or git_commit(ROOT)
    md = markdown(table, seeds, old, new, a.cpu or cpu_model(), rev)
    print(md)
    if a.record:
        rec = ROOT / "studies" / "results" / "speed-check"
        rec.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(a.old / "summary.parquet", rec / "summary-b7f574a.parquet")
        shutil.copyfile(a.new / "summary.parquet", rec / "summary-new.parquet")
        (rec / "README.md").write_text(
            "# Speed check record (issue 17)\n\n"
            "`summary-b7f574a.parquet`: seeds 1-3 of `studies/speed_check.toml` run by commit b7f574a; "
            f"`summary-new.parquet`: the same by commit {rev}. Table: `python scripts/speed_check.py "
            "<old run> <new run>` (or copy each file to `<run>/summary.parquet`).\n\n" + md + "\n"
        )
    if a.docs:
        write_section(ROOT / "docs" / "verification.md", HEADING, md)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
