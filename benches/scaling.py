"""Cost of a coupled step against particle count and cell count (issue 7: cost linear in both).

The thesis scene (``ifprs.scenes.inclined_fall_pipe`` at 60 degrees, full 2.88 m pipe, tank
included) two ways:

- particles: 14, 10, 7 and 5 mm rocks at the same 2.5 % by volume (550 to about 12,000
  rocks, thesis recommendation 8.2) on the 7.5 mm pipe grid;
- cells: 550 rocks of 14 mm on pipe cells of 15, 10, 7.5, 5 and 3.75 mm (the thesis's
  "grid halved").

Per configuration the median per step of the engine's phase timers over ``--steps`` steps
after ``--warmup`` (``benches/coupled_step.py``'s ``measure``), one engine thread by default.
The fluid phases (momentum + pressure) are fitted against fluid cells, the particle phases
(coupling transfers + DEM and the rest) against particles and against particle sub-steps
(particles x DEM sub-steps per fluid step: smaller rocks collide faster, so the DEM takes
more sub-steps), as cost = c N^p on log axes. Writes the table and the exponents into
``docs/benchmarks.md`` and the figure ``docs/figures/scaling.png``.

    .venv/bin/python benches/scaling.py                  # both series, docs written
    .venv/bin/python benches/scaling.py --only particles --no-docs --steps 4
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ifprs import scenes

from coupled_step import load, measure  # benches/coupled_step.py (the script's folder is on sys.path)
from ifprs.studies.docs import git_commit, write_section

ROOT = Path(__file__).resolve().parents[1]
HEADING = "Scaling with particles and cells"
SIZES_MM = (14.0, 10.0, 7.0, 5.0)
DX_MM = (15.0, 10.0, 7.5, 5.0, 3.75)


def fit(x, y) -> tuple[float, float]:
    """Least-squares exponent p and prefactor c of y = c x^p."""
    p, lc = np.polyfit(np.log(np.asarray(x, float)), np.log(np.asarray(y, float)), 1)
    return float(p), float(np.exp(lc))


def run(series: str, steps: int, warmup: int, threads: int) -> list[dict]:
    rows = []
    if series == "particles":
        for d in SIZES_MM:
            sc = scenes.inclined_fall_pipe(angle_deg=60.0, concentration=0.025, d_p=d / 1e3, tank_above_m=0.12)
            rows.append({"series": series, "d_p_mm": d, "dx_mm": 7.5, **measure(threads, steps, warmup, sc)})
            print(rows[-1]["d_p_mm"], rows[-1]["wall"], flush=True)
    else:
        for dx in DX_MM:
            sc = scenes.inclined_fall_pipe(angle_deg=60.0, n_particles=550, dx_pipe=dx / 1e3, tank_above_m=0.12)
            rows.append({"series": series, "d_p_mm": 14.0, "dx_mm": dx, **measure(threads, steps, warmup, sc)})
            print(rows[-1]["dx_mm"], rows[-1]["wall"], flush=True)
    for r in rows:
        info = r.pop("info")
        r["particles"] = info["particles"]
        r["fluid_cells"] = info["fluid_cells"]
        r["fluid"] = r["time_momentum_s"] + r["time_pressure_s"]
        r["particle"] = r["time_coupling_s"] + r["rest"]
        r["particle_substeps"] = r["particles"] * r["substeps"]
    return rows


def figure(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    for ax, series, xkey, ykey, label in (
        (axes[0], "particles", "particle_substeps", "particle", "coupling + DEM [ms]"),
        (axes[1], "cells", "fluid_cells", "fluid", "momentum + pressure [ms]"),
    ):
        rs = [r for r in rows if r["series"] == series]
        if len(rs) < 2:
            continue
        x = [r[xkey] for r in rs]
        for key, lab, c in ((ykey, label, "C0"), ("wall", "whole step [ms]", "C3")):
            y = [1e3 * r[key] for r in rs]
            p, cst = fit(x, y)
            ax.loglog(x, y, "o", color=c, label=f"{lab}: exponent {p:.2f}")
            xs = np.geomspace(min(x), max(x), 20)
            ax.loglog(xs, cst * xs**p, "-", color=c, lw=0.8)
        ax.set_xlabel("particles x DEM sub-steps per step" if series == "particles" else "fluid cells")
        ax.set_ylabel("cost per fluid step [ms]")
        ax.set_title("14-5 mm rocks at 2.5 %, 7.5 mm cells" if series == "particles" else "550 rocks, pipe cells 15-3.75 mm", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def section(rows: list[dict], steps: int, warmup: int, threads: int, before: str, after: str) -> str:
    commit = git_commit(ROOT)
    lines = [
        f"The thesis scene at 60 degrees (full pipe and tank), {threads} engine thread(s), median of {steps} steps after {warmup}; commit {commit}, "
        f"load average before/after {before} / {after}. `.venv/bin/python benches/scaling.py` (`benches/scaling.py`).",
        "",
        "| series | d_p [mm] | pipe dx [mm] | particles | fluid cells | DEM sub-steps / step | momentum [ms] | pressure [ms] | MG-PCG cycles | coupling [ms] | DEM + rest [ms] | step [ms] | wall s per simulated s |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['series']} | {r['d_p_mm']:g} | {r['dx_mm']:g} | {r['particles']} | {r['fluid_cells']} | {r['substeps']:.0f} | {1e3 * r['time_momentum_s']:.1f} | "
            f"{1e3 * r['time_pressure_s']:.1f} | {r['cycles']:.0f} | {1e3 * r['time_coupling_s']:.1f} | {1e3 * r['rest']:.1f} | {1e3 * r['wall']:.1f} | {r['wall'] / r['dt']:.0f} |"
        )
    lines.append("")
    fits = []
    p_rows = [r for r in rows if r["series"] == "particles"]
    c_rows = [r for r in rows if r["series"] == "cells"]
    if len(p_rows) >= 2:
        fits.append(f"coupling + DEM against particles: exponent {fit([r['particles'] for r in p_rows], [r['particle'] for r in p_rows])[0]:.2f}")
        fits.append(f"against particle sub-steps: {fit([r['particle_substeps'] for r in p_rows], [r['particle'] for r in p_rows])[0]:.2f}")
        fits.append(f"coupling transfers alone against particles: {fit([r['particles'] for r in p_rows], [r['time_coupling_s'] for r in p_rows])[0]:.2f}")
    if len(c_rows) >= 2:
        fits.append(f"momentum + pressure against fluid cells: exponent {fit([r['fluid_cells'] for r in c_rows], [r['fluid'] for r in c_rows])[0]:.2f}")
        fits.append(f"pressure alone: {fit([r['fluid_cells'] for r in c_rows], [r['time_pressure_s'] for r in c_rows])[0]:.2f}")
        fits.append(f"whole step against fluid cells: {fit([r['fluid_cells'] for r in c_rows], [r['wall'] for r in c_rows])[0]:.2f}")
    lines.append("Fitted exponents (cost = c N^p, least squares on log axes): " + "; ".join(fits) + ".")
    lines += ["", "![cost against size](figures/scaling.png)"]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=("particles", "cells"), action="append", default=[])
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--warmup", type=int, default=4)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--no-docs", action="store_true")
    a = ap.parse_args(argv)
    before = load()
    rows = []
    for s in a.only or ("particles", "cells"):
        rows += run(s, a.steps, a.warmup, a.threads)
    body = section(rows, a.steps, a.warmup, a.threads, before, load())
    print(body)
    if not a.no_docs:
        figure(rows, ROOT / "docs" / "figures" / "scaling.png")
        write_section(ROOT / "docs" / "benchmarks.md", HEADING, body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
