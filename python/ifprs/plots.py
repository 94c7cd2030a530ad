"""Pictures of inclined-fall-pipe runs and sweeps (matplotlib, PNG).

- :func:`snapshot` — the pipe's test section with the particles coloured by
  id or by speed over a mid-plane slice of the fluid speed (thesis figures
  6.11-6.25);
- :func:`speed_bands` — mean, q1-q3 and min-max speed over time with the
  detected steady window (figure 6.33);
- :func:`velocity_over_production`, :func:`velocity_over_angle` — sweep
  results (figures 6.26-6.31).

``ifprs plot RUN_DIR`` draws the run pictures, ``ifprs plot SWEEP_DIR`` the
sweep pictures.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional, Sequence

import numpy as np
import pyarrow as pa

from . import analysis as an
from .scene import Scene
from .writers import read_series


def _mpl():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def snapshot(
    particles: pa.Table,
    path: str | Path,
    fields: Optional[pa.Table] = None,
    color: str = "id",
    z_range: tuple = (0.0, an.TEST_SECTION_M),
    panels: int = 3,
    title: str = "",
    radius_m: float = 0.06,
) -> Path:
    """Side view (x-z plane) of the pipe between ``z_range``, split into ``panels`` rows."""
    plt = _mpl()
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle

    z0, z1 = z_range
    seg = (z1 - z0) / panels
    panel_h = 10.0 * (2.2 * radius_m) / seg + 0.45
    fig, axes = plt.subplots(panels, 1, figsize=(12, panel_h * panels + 0.7), squeeze=False, layout="constrained")
    x = particles.column("x").to_numpy()
    z = particles.column("z").to_numpy()
    d = particles.column("diameter").to_numpy()
    ids = particles.column("id").to_numpy()
    spd = an.speed(particles)
    if color == "id":
        cvals, cmap, clabel, norm = ids % 20, "tab20", "particle id (mod 20)", None
    else:
        cvals, cmap, clabel = spd, "viridis", "particle speed [m/s]"
        norm = plt.Normalize(0.0, max(0.05, float(np.quantile(spd, 0.99)) if len(spd) else 1.0))
    mesh = None
    if fields is not None and fields.num_rows:
        fx = fields.column("x").to_numpy()
        fz = fields.column("z").to_numpy()
        fu = np.sqrt(sum(fields.column(c).to_numpy() ** 2 for c in "uvw"))
        solid = fields.column("solid").to_numpy().astype(bool)
        fu = np.where(solid, np.nan, fu)
        xs, zs = np.unique(fx), np.unique(fz)
        grid = np.full((len(zs), len(xs)), np.nan)
        grid[np.searchsorted(zs, fz), np.searchsorted(xs, fx)] = fu
    sc = None
    for k in range(panels):
        ax = axes[k, 0]
        lo, hi = z0 + k * seg, z0 + (k + 1) * seg
        if fields is not None and fields.num_rows:
            mesh = ax.pcolormesh(zs, xs, grid.T, cmap="Blues", shading="nearest", alpha=0.5, vmin=0.0, vmax=np.nanquantile(grid, 0.99) if np.isfinite(grid).any() else 1.0)
        sel = (z >= lo - 0.02) & (z <= hi + 0.02)
        patches = [Circle((zz, xx), 0.5 * dd) for zz, xx, dd in zip(z[sel], x[sel], d[sel])]
        pc = PatchCollection(patches, cmap=cmap, norm=norm, edgecolor="k", linewidth=0.2)
        pc.set_array(cvals[sel].astype(float))
        if color == "id":
            pc.set_clim(0, 19)
        ax.add_collection(pc)
        sc = pc
        ax.axhline(radius_m, color="k", lw=0.8)
        ax.axhline(-radius_m, color="k", lw=0.8)
        ax.set_xlim(lo, hi)
        ax.set_ylim(-radius_m * 1.1, radius_m * 1.1)
        ax.set_aspect("equal")
        ax.set_ylabel("x [m]")
    axes[-1, 0].set_xlabel("z along the pipe [m] (mouth at 0; gravity's cross component points to -x)")
    if sc is not None:
        fig.colorbar(sc, ax=axes[:, 0].tolist(), label=clabel, fraction=0.025, pad=0.01, aspect=30)
    if mesh is not None:
        fig.colorbar(mesh, ax=axes[:, 0].tolist(), label="fluid speed, mid-plane [m/s]", fraction=0.025, pad=0.01, aspect=30)
    fig.suptitle(title)
    p = Path(path)
    fig.savefig(p, dpi=130)
    plt.close(fig)
    return p


def speed_bands(series: an.Series, path: str | Path, window: Optional[tuple] = None, title: str = "") -> Path:
    """Speed of the test-section particles over time: mean, q1-q3 and min-max bands."""
    plt = _mpl()
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    b = series.bands
    ax.fill_between(series.t, b[:, 0], b[:, 4], color="C0", alpha=0.2, label="min-max")
    ax.fill_between(series.t, b[:, 1], b[:, 3], color="C0", alpha=0.4, label="q1-q3")
    ax.plot(series.t, series.mean_speed, color="C0", label="mean")
    ax2.plot(series.t, series.n, color="C1")
    for a in (ax, ax2):
        if window and window[0] is not None and window[1] is not None:
            a.axvline(window[0], color="g", lw=1)
            a.axvline(window[1], color="r", lw=1)
    ax.set_ylabel("particle speed [m/s]")
    ax2.set_ylabel("particles in test section")
    ax2.set_xlabel("t [s]")
    ax.legend(loc="lower right")
    fig.suptitle(title)
    p = Path(path)
    fig.savefig(p, dpi=130)
    plt.close(fig)
    return p


def velocity_over_production(summary: pa.Table, path: str | Path, lab: Optional[dict] = None) -> Path:
    """Mean speed against production, one series per angle (and Cd factor)."""
    import json

    plt = _mpl()
    rows = [r for r in summary.to_pylist() if r.get("status") == "ok" and r.get("mean_speed_m_s") is not None and not math.isnan(r["mean_speed_m_s"])]
    fig, ax = plt.subplots(figsize=(7, 5))
    groups: dict = {}
    for r in rows:
        p = json.loads(r["params"])
        groups.setdefault((p.get("angle_deg"), p.get("cd_factor")), []).append((r["production_kg_s"], r["mean_speed_m_s"]))
    for (ang, cd), pts in sorted(groups.items(), key=lambda kv: (kv[0][0] or 0, kv[0][1] or 0)):
        pts.sort()
        ax.plot([q for q, _ in pts], [v for _, v in pts], "o-", label=f"{ang} deg, Cd factor {cd}")
    ax.set_xlabel("production [kg/s]")
    ax.set_ylabel("mean particle speed [m/s]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    p = Path(path)
    fig.savefig(p, dpi=130)
    plt.close(fig)
    return p


def velocity_over_angle(summary: pa.Table, path: str | Path) -> Path:
    """Mean speed against pipe angle, one series per particle count (and Cd factor)."""
    import json

    plt = _mpl()
    rows = [r for r in summary.to_pylist() if r.get("status") == "ok" and r.get("mean_speed_m_s") is not None and not math.isnan(r["mean_speed_m_s"])]
    groups: dict = {}
    for r in rows:
        p = json.loads(r["params"])
        groups.setdefault((p.get("n_particles"), p.get("cd_factor")), []).append((p.get("angle_deg"), r["mean_speed_m_s"]))
    fig, ax = plt.subplots(figsize=(7, 5))
    for (n, cd), pts in sorted(groups.items(), key=lambda kv: (kv[0][0] or 0, kv[0][1] or 0)):
        pts.sort()
        ax.plot([a for a, _ in pts], [v for _, v in pts], "o-", label=f"{n} particles, Cd factor {cd}")
    ax.set_xlabel("pipe angle above horizontal [deg]")
    ax.set_ylabel("mean particle speed [m/s]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    p = Path(path)
    fig.savefig(p, dpi=130)
    plt.close(fig)
    return p


def plot_run(run_dir: str | Path, out: Optional[str | Path] = None, times: Sequence[float] = ()) -> list[Path]:
    """Snapshot pictures (by id and by speed) of one run directory, and the speed bands of its
    test section when its scene (``scene.toml``) has a pipe."""

    run_dir = Path(run_dir)
    parquet = run_dir / "parquet" if (run_dir / "parquet").is_dir() else run_dir
    out = Path(out) if out else run_dir / "pictures"
    out.mkdir(parents=True, exist_ok=True)
    run = read_series(parquet)
    written = []
    scene_file = run_dir / "scene.toml"
    if scene_file.exists() and an.has_pipe(scene := Scene.load(scene_file)):
        # the speed bands of the test section need the run's pipe
        series = an.time_series(run, an.PipeGeometry.of(scene))
        t0, t1 = an.detect_phases(series)
        written.append(speed_bands(series, out / "speed_bands.png", (t0, t1), title=str(run_dir.name)))
    all_t = np.unique(run.column("time_s").to_numpy())
    pick = list(times) or [float(all_t[len(all_t) // 2]), float(all_t[-1])]
    fields = None
    if (parquet / "fields").is_dir():
        fields = read_series(parquet, "fields")
    import pyarrow.compute as pc

    for t in pick:
        tt = float(all_t[np.argmin(np.abs(all_t - t))])
        snap = run.filter(pc.equal(run.column("time_s"), tt))
        fslice = None
        if fields is not None:
            ft = np.unique(fields.column("time_s").to_numpy())
            f = fields.filter(pc.equal(fields.column("time_s"), float(ft[np.argmin(np.abs(ft - tt))])))
            y = f.column("y").to_numpy()
            y0 = float(np.unique(y)[np.argmin(np.abs(np.unique(y)))])
            fslice = f.filter(pc.equal(f.column("y"), y0))
        for color in ("id", "speed"):
            written.append(snapshot(snap, out / f"snapshot_t{tt:.2f}_{color}.png", fields=fslice, color=color, title=f"{run_dir.name}, t = {tt:.2f} s"))
    return written


__all__ = ["snapshot", "speed_bands", "velocity_over_production", "velocity_over_angle", "plot_run"]
