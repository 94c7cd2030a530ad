"""The committed record of a study: summary rows and per-case series.

Run directories (``runs/``) are ignored by git and a fresh machine has none,
so each study script keeps what its tables need under
``studies/results/<study>/``: ``summary.parquet`` (the sweep's rows, one per
case) and ``series.parquet`` (per case, one row per snapshot of whatever
the script measures from the snapshots). Copying the record's summary into
the run directory before ``ifprs sweep ... --resume`` makes the sweep skip
the cases already recorded, so a study can be run over several sessions.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Callable, Optional

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from ifprs import analysis as an
from ifprs.scene import Scene
from ifprs.sweep import case_name, cases
from ifprs.writers import read_series


def case_series(run_dir: Path, case: str, test_length_m: Optional[float] = None) -> Optional[pa.Table]:
    """One row per snapshot of a pipe run: time, rocks in the test section and
    their speed bands (``analysis.time_series``), the dispersion index of the
    axial density, the fastest rock anywhere, the rocks in the domain and in
    the pipe, and the
    mass that left through the mouth since the previous snapshot per second
    (``analysis.mouth_outflow``; NaN at the first). None without snapshots."""
    try:
        run = read_series(run_dir / case)
        scene = Scene.load(run_dir / case / "scene.toml")
    except Exception:  # noqa: BLE001 - no snapshots: nothing to add to the record
        return None
    geom = an.PipeGeometry.of(scene, test_length_m)
    s = an.time_series(run, geom)
    key = lambda t: round(float(t), 9)  # noqa: E731
    disp = {key(c.time_s): c.dispersion_index for c in an.cluster_series(run, geom=geom)}
    snaps = {key(t): snap for t, snap in an._snapshots(run)}
    out = an.mouth_outflow(run, geom)
    t_all = sorted(snaps)
    # the outflow of the interval that ends at each snapshot
    rate = dict(zip(t_all[1:], out.rate_kg_s.tolist())) if len(out.rate_kg_s) == len(t_all) - 1 else {}
    return pa.table(
        {
            "case": [case] * len(s.t),
            "t_s": s.t,
            "n_test": s.n,
            "mean_speed_m_s": s.mean_speed,
            **{f"q{k}": s.bands[:, k] for k in range(5)},
            "dispersion_index": [disp.get(key(t), math.nan) for t in s.t],
            "fastest_m_s": [float(an.speed(snaps[key(t)]).max()) if snaps[key(t)].num_rows else 0.0 for t in s.t],
            "n_domain": [snaps[key(t)].num_rows for t in s.t],
            "n_pipe": [int(an.in_pipe(snaps[key(t)], geom).sum()) for t in s.t],
            "outflow_kg_s": [rate.get(key(t), math.nan) for t in s.t],
        }
    )


def refresh_summaries(record: Path, run_dir: Path, test_length_m: Optional[float] = None, window_s: float = 0.1) -> int:
    """Measures the ``ok`` rows of the record again (``analysis.pipe_summary``) from the
    snapshots of their cases still in ``run_dir``, so that measures added to the summary
    after a case ran reach its row (``test_length_m``, ``window_s``: as in the sweep's
    ``[analysis]``); saves the record and returns how many rows were refreshed. Rows whose case directory is gone keep their measures."""
    rows, series = load(record)
    n = 0
    for case, r in rows.items():
        case_dir = run_dir / case
        if r.get("status") != "ok" or not (case_dir / "scene.toml").exists():
            continue
        try:
            scene = Scene.load(case_dir / "scene.toml")
            fresh = an.pipe_summary(scene, case_dir, test_length_m, window_s)
        except Exception:  # noqa: BLE001 - no snapshots left: the row stays as it was
            continue
        rows[case] = {**r, **fresh}
        n += 1
    if n:
        save(record, rows, series)
    return n


def update(record: Path, run_dir: Path, spec: dict, root: Optional[Path] = None) -> tuple[dict, dict]:
    """The record of ``spec``'s study brought up to date from ``run_dir`` and returned as
    (rows, series): :func:`merge` with :func:`case_series`, then :func:`refresh_summaries`,
    both measuring as the sweep's ``[analysis]`` table says (test section, smoothing)."""
    a = spec.get("analysis", {})
    tl, ws = a.get("test_length_m"), a.get("window_s", 0.1)
    merge(record, run_dir, spec, lambda d, c: case_series(d, c, tl), root=root)
    refresh_summaries(record, run_dir, tl, ws)
    return load(record)


def steady_only(row: dict, keys) -> dict:
    """The measures ``keys`` of a summary row, every one NaN when its case found no steady
    window (the flow-class measures then cover the whole run, start-up and burst included)."""
    v = row.get("mean_speed_m_s")
    if v is None or math.isnan(v):
        return {k: math.nan for k in keys}
    return {k: row.get(k, math.nan) for k in keys}


def as_series(t: pa.Table) -> an.Series:
    """A recorded series as ``analysis.Series`` (for ``detect_phases``, ``steady_state``, ``plots.speed_bands``)."""
    bands = np.column_stack([t.column(f"q{k}").to_numpy() for k in range(5)])
    return an.Series(t.column("t_s").to_numpy(), t.column("n_test").to_numpy(), t.column("mean_speed_m_s").to_numpy(), bands)


def load(record: Path) -> tuple[dict, dict]:
    """(summary rows by case, series tables by case) kept under ``record``."""
    rows, series = {}, {}
    if (record / "summary.parquet").exists():
        rows = {r["case"]: r for r in pq.read_table(record / "summary.parquet").to_pylist()}
    if (record / "series.parquet").exists():
        t = pq.read_table(record / "series.parquet")
        for c in sorted(set(t.column("case").to_pylist())):
            series[c] = t.filter(pc.equal(t.column("case"), c))
    return rows, series


def save(record: Path, rows: dict, series: dict) -> None:
    record.mkdir(parents=True, exist_ok=True)
    summary = [rows[c] for c in sorted(rows)]
    cols = sorted({k for r in summary for k in r})
    pq.write_table(pa.table({c: [r.get(c) for r in summary] for c in cols}), record / "summary.parquet")
    if series:
        pq.write_table(pa.concat_tables([series[c] for c in sorted(series)], promote_options="default"), record / "series.parquet")


def merge(
    record: Path,
    run_dir: Path,
    spec: dict,
    series_of: Optional[Callable[[Path, str], Optional[pa.Table]]] = None,
    root: Optional[Path] = None,
) -> tuple[dict, dict]:
    """The record updated with the run directory's rows (an ``ok`` row replaces
    the record's; a failed rerun does not erase a good row) and, for each of
    its ``ok`` cases whose snapshots are there, ``series_of(run_dir, case)``;
    cases no longer in the sweep are dropped. Saves and returns (rows, series).
    The record's README names its paths relative to ``root`` (default: the
    working directory)."""
    rows, series = load(record)
    if (run_dir / "summary.parquet").exists():
        for r in pq.read_table(run_dir / "summary.parquet").to_pylist():
            if r["status"] == "ok" or r["case"] not in rows:
                rows[r["case"]] = r
                s = series_of(run_dir, r["case"]) if series_of is not None and r["status"] == "ok" else None
                if s is not None:
                    series[r["case"]] = s
    known = {case_name(p) for p in cases(spec)}
    rows = {c: r for c, r in rows.items() if c in known}
    series = {c: s for c, s in series.items() if c in known}
    save(record, rows, series)
    (record / "README.md").write_text(
        f"# Record of the study `{spec['name']}`\n\nWritten by the study's script under `scripts/` from `{run_dir}`; "
        f"{sum(r['status'] == 'ok' for r in rows.values())} of {len(known)} cases recorded. "
        "To continue the study on a fresh machine:\n\n"
        f"```\nmkdir -p {spec['output']} && cp {os.path.relpath(record, root or Path.cwd())}/summary.parquet {spec['output']}/\n"
        "ifprs sweep <the sweep file> --resume\n```\n\nSweep: " + json.dumps({k: spec[k] for k in ('name', 'until_s') if k in spec}) + "\n"
    )
    return rows, series
