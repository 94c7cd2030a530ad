"""Where and when clusters start (issue 20, deliverable 3: "does the thicker layer still
cluster, and where do clusters start?").

Reads the snapshots of the runs of the sizes study (``runs/ifp-sizes``) and of the
error-bar study's 60-degree cases (``runs/ifp-error-bars``, the 14 mm rocks), and for
each run finds the **onset of clustering**: the first snapshot at which the index of
dispersion of the axial density of the rocks in the pipe, over the occupied extent
(``analysis.occupied_dispersion_index`` over ``analysis.occupied_axial_counts``: bins of 5 diameters between the 5 % and 95 %
quantiles of the rocks' axial positions; 1 for rocks placed at random), reaches a
threshold (3 by default, and 2 and 5 to show how the answer depends on it). At that
snapshot it reports where the densest bin is: its height above the mouth [m] and its
place in the layer as a fraction of the occupied extent (0 = the layer's front, its
lowest rocks, nearest the mouth; 1 = its tail).

Writes the section "Where clusters start" of ``docs/results.md``.

Usage::

    .venv/bin/python scripts/cluster_onset.py [--sizes runs/ifp-sizes] [--error-bars runs/ifp-error-bars]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tomllib
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from ifprs import stats
from ifprs.analysis import PipeGeometry, _snapshots, occupied_axial_counts
from ifprs.studies.docs import git_commit, write_section
from ifprs.writers import read_series

ROOT = Path(__file__).resolve().parents[1]
HEADING = "Where clusters start"
BIN_D = 5.0
QUANTILES = (0.05, 0.95)


def onset(run_dir: Path, threshold: float) -> tuple[float, float, float] | None:
    """(time [s], height of the densest bin above the mouth [m], its place in the layer
    [0 front .. 1 tail]) at the first snapshot whose occupied dispersion index reaches
    ``threshold``; None if none does."""
    scene = tomllib.loads((run_dir / "scene.toml").read_text())
    geom = PipeGeometry.of(scene)
    run = read_series(run_dir / "parquet")
    for t, snap in sorted(_snapshots(run), key=lambda ts: ts[0]):
        occ = occupied_axial_counts(snap, geom, BIN_D, QUANTILES)
        if occ is None:
            continue
        counts, edges = occ
        if not (counts.mean() > 0 and counts.var() / counts.mean() >= threshold):
            continue
        lo, hi = edges[0], edges[-1]
        b = int(np.argmax(counts))
        zc = 0.5 * (edges[b] + edges[b + 1])
        return t, zc - geom.mouth_z_m, (zc - lo) / (hi - lo)
    return None


def finished(run_dir: Path) -> bool:
    """Whether the run reached its scene's end (a run still going, or stopped, is left out)."""
    snaps = sorted((run_dir / "parquet").rglob("part-*.parquet")) if (run_dir / "parquet").is_dir() else []
    if not snaps or not (run_dir / "scene.toml").exists():
        return False
    end = tomllib.loads((run_dir / "scene.toml").read_text())["time"]["end_s"]
    meta = pq.read_schema(snaps[-1]).metadata or {}
    return float(meta.get(b"time_s", b"0")) >= end - 1e-6


def case_runs(args) -> dict[str, list[Path]]:
    out: dict[str, list[Path]] = {}
    eb = Path(args.error_bars)
    for d in sorted(eb.glob("angle_deg=60,cd_factor=3,end_s=3,n_particles=550,placement=random,seed=*")):
        if finished(d):
            out.setdefault("d14mm (error-bar runs)", []).append(d)
    for d in sorted(Path(args.sizes).glob("*-seed*")):
        if finished(d):
            out.setdefault(d.name.rsplit("-seed", 1)[0], []).append(d)
    return out


def fmt(iv: stats.MeanInterval, f: str) -> str:
    if iv.n == 0:
        return "-"
    if iv.n == 1 or math.isnan(iv.half_width):
        return format(iv.mean, f)
    return f"{iv.mean:{f}} ± {iv.half_width:{f}}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="runs/ifp-sizes")
    ap.add_argument("--error-bars", default="runs/ifp-error-bars")
    ap.add_argument("--docs", default=str(ROOT / "docs" / "results.md"))
    ap.add_argument("--thresholds", type=float, nargs="+", default=[2.0, 3.0, 5.0])
    args = ap.parse_args()
    runs = case_runs(args)
    lines = [
        "| case | runs | threshold | reached in | onset time [s] | densest bin above the mouth [m] | place in the layer (0 front, 1 tail) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, dirs in runs.items():
        for th in args.thresholds:
            got = [o for o in (onset(d, th) for d in dirs) if o is not None]
            ivs = [stats.mean_interval([o[q] for o in got]) if got else stats.MeanInterval(math.nan, math.nan, math.nan, 0) for q in range(3)]
            lines.append(
                f"| {name} | {len(dirs)} | {th:g} | {len(got)} | {fmt(ivs[0], '.2f')} | {fmt(ivs[1], '.2f')} | {fmt(ivs[2], '.2f')} |"
            )
        print(name, len(dirs), file=sys.stderr)
    body = (
        f"Command: `.venv/bin/python scripts/cluster_onset.py` (from the snapshots of `runs/ifp-sizes` and of the error-bar "
        "study's 60-degree runs in `runs/ifp-error-bars`; the runs are the sweeps' output, not kept in the repository). "
        "The onset of clustering of a run is its first snapshot (every 0.05 s) at which the index of dispersion of the axial "
        f"density of the rocks in the pipe, over the occupied extent (bins of {BIN_D:g} diameters between the 5 % and 95 % "
        "quantiles of the axial positions; 1 for rocks at random, as at t = 0), reaches the threshold; at that snapshot, the "
        "densest bin's height above the mouth and its place in the layer (0 its front, the lowest rocks, 1 its tail). Mean "
        f"over the runs that reach it ± the 95 % interval of the mean (`ifprs.stats`). Engine {git_commit(ROOT)} (the script; "
        "the runs are those of the two studies' records).\n\n" + "\n".join(lines) + "\n"
    )
    write_section(Path(args.docs), HEADING, body)
    print(f"wrote {args.docs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
