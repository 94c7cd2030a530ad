#!/usr/bin/env python3
"""Lateral study of the thesis's missing forces (issue 8, thesis 6.1.2 and 7.1.2).

The sweep ``studies/lateral_study.toml`` runs the inclined fall pipe at 75 and
90 degrees with 550 rocks, each lateral / shape model of ``forces`` on alone,
all of them together, and none (the baseline). This script keeps the record
(``studies/results/lateral-study``: the sweep's rows, and per snapshot the
lateral spread across the pipe section from
:func:`ifprs.analysis.lateral_spread_series`) and writes the table, figure
and reading inputs of ``docs/results.md`` from it:

    ifprs sweep studies/lateral_study.toml --workers 2
    .venv/bin/python scripts/lateral_study.py runs/lateral-study   # record + docs
    .venv/bin/python scripts/lateral_study.py                      # docs from the record

Per case: the steady window and, averaged over it, the fraction of rocks in
the test section more than one diameter off the wall, the standard deviation
of their radial position and of their position across the lower side (the
"chaos" the lab saw at 75 degrees), the flow class after thesis table 6.1
(``analysis.classify``), mean speed and production, each against the
baseline at the same angle, and the cost per step against the baseline's.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benches"))
sys.path.insert(0, str(ROOT / "scripts"))
import study_record as sr  # noqa: E402
from docs_section import write_section  # noqa: E402

from ifprs import analysis as an  # noqa: E402
from ifprs.scene import Scene  # noqa: E402
from ifprs.sweep import case_name, cases, check_sweep, load_sweep  # noqa: E402
from ifprs.writers import read_series  # noqa: E402

SWEEP = ROOT / "studies" / "lateral_study.toml"
RECORD = ROOT / "studies" / "results" / "lateral-study"
FIGURE = ROOT / "docs" / "figures" / "lateral_study.png"
HEADING = "Lateral study: each missing force at 75 and 90 degrees (issue 8)"
MODELS = ["baseline", "magnus", "saffman", "dispersion", "shedding", "shape", "wall_drag", "all"]
# the lab's classes of thesis table 6.1 (12-16 mm rocks, 0.16-0.64 kg/s)
LAB_CLASSES = {75.0: "C,D", 90.0: "E"}


def spread_series(run_dir: Path, case: str) -> pa.Table | None:
    """The record's series of one case: the study's pipe series plus, per
    snapshot, the lateral spread of the rocks in the test section."""
    base = sr.case_series(run_dir, case)
    if base is None:
        return None
    scene = Scene.load(run_dir / case / "scene.toml")
    ls = an.lateral_spread_series(read_series(run_dir / case), an.pipe_geometry_of(scene) or an.PipeGeometry())
    by_t = {round(float(t), 9): k for k, t in enumerate(ls.time_s)}
    idx = [by_t.get(round(float(t), 9)) for t in base.column("t_s").to_pylist()]

    def col(a: np.ndarray) -> list[float]:
        return [float(a[k]) if k is not None else math.nan for k in idx]

    return base.append_column("off_wall_fraction", pa.array(col(ls.off_wall_fraction))).append_column(
        "radial_std_m", pa.array(col(ls.radial_std_m))).append_column(
        "along_std_m", pa.array(col(ls.along_std_m))).append_column(
        "across_std_m", pa.array(col(ls.across_std_m)))


def window_mean(series: pa.Table, col: str, window: tuple[float, float] | None) -> float:
    t = series.column("t_s").to_numpy()
    v = series.column(col).to_numpy()
    sel = np.isfinite(v) & ((t >= window[0]) & (t <= window[1]) if window else True)
    return float(np.mean(v[sel])) if sel.any() else math.nan


def measures(rows: dict, series: dict) -> list[dict]:
    """One dict per recorded case, in the sweep's order, with the window means."""
    spec = check_sweep(load_sweep(SWEEP))
    out = []
    for p in cases(spec):
        name = case_name(p)
        r = rows.get(name)
        if r is None:
            continue
        angle, model = float(p["angle_deg"]), name.split("-", 1)[1]
        m = {"case": name, "angle_deg": angle, "model": model, "status": r["status"], "error": r.get("error") or ""}
        if r["status"] == "ok":
            w = (r["t_steady_start_s"], r["t_steady_end_s"])
            w = w if all(math.isfinite(x) for x in w) and w[1] > w[0] else None
            s = series.get(name)
            m.update(
                window=w,
                mean_speed_m_s=r["mean_speed_m_s"],
                production_kg_s=r["production_kg_s"],
                flow_class=r["flow_class"],
                steps=r["steps"],
                ms_per_step=1e3 * r["wall_s"] / r["steps"],
                off_wall_fraction=window_mean(s, "off_wall_fraction", w) if s is not None else math.nan,
                radial_std_mm=1e3 * window_mean(s, "radial_std_m", w) if s is not None else math.nan,
                across_std_mm=1e3 * window_mean(s, "across_std_m", w) if s is not None else math.nan,
            )
        out.append(m)
    return out


def pct(x: float, ref: float) -> str:
    return f"{100 * (x / ref - 1):+.1f} %" if ref and math.isfinite(x) and math.isfinite(ref) else "-"


def figure(ms: list[dict]) -> None:
    from ifprs import plots

    plt = plots._mpl()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    for ax, angle in zip(axes, (75.0, 90.0)):
        sel = [m for m in ms if m["angle_deg"] == angle and m["status"] == "ok"]
        ax.bar([m["model"] for m in sel], [m["off_wall_fraction"] for m in sel], color=["grey" if m["model"] == "baseline" else "tab:blue" for m in sel])
        ax.axhline(0.15, color="tab:red", ls="--", lw=1, label="'some chaos' (class D) above 0.15")
        ax.axhline(0.5, color="tab:purple", ls=":", lw=1, label="'total chaos' (class E) above 0.5")
        ax.set_title(f"{angle:g} degrees (lab: {LAB_CLASSES[angle]})")
        ax.tick_params(axis="x", rotation=45)
        ax.grid(alpha=0.3, axis="y")
    axes[0].set_ylabel("rocks > 1 d off the wall (steady window)")
    axes[1].legend(fontsize=8, loc="upper left")
    fig.suptitle("550 rocks of 14 mm, each lateral model on alone (scripts/lateral_study.py)", fontsize=10)
    fig.tight_layout()
    fig.savefig(FIGURE, dpi=120)
    plt.close(fig)


def section(ms: list[dict]) -> str:
    spec = check_sweep(load_sweep(SWEEP))
    n_cases = len(cases(spec))
    done = sum(m["status"] == "ok" for m in ms)
    fixed = ", ".join(f"{k} = {v}" for k, v in spec["fixed"].items())
    lines = [
        "Command: `ifprs sweep studies/lateral_study.toml --workers 2`, then "
        "`.venv/bin/python scripts/lateral_study.py runs/lateral-study` (record `studies/results/lateral-study`; "
        f"the script alone regenerates this section from it). {done} of {n_cases} cases run. "
        f"Every case: the thesis scene, 3 s, rocks placed at random at t = 0, {fixed}; the numerics are the "
        "speed-accuracy front's (docs/benchmarks.md \"Cost target: whole runs\"). `magnus` includes the rotational "
        "drag torque; `dispersion` runs the Smagorinsky LES for its sub-grid k (no background k); `shape`, `wall_drag` "
        "and `all` replace the Cd factor 3 by their models (Cd factor 1). Spread measures are averages over the steady "
        "window of the rocks in the test section; 'off wall' = more than one diameter between rock and wall. The cost "
        "per step is the case's wall time over its steps, two cases sharing the host's two cores (one thread each), so "
        "ratios within 10 % are noise.",
        "",
        "| angle | model | steady window [s] | off wall | radial std [mm] | across std [mm] | classes (lab) | mean speed [m/s] | vs baseline | production [kg/s] | vs baseline | steps | ms per step | vs baseline |",
        "|---:|---|---|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for m in ms:
        if m["status"] != "ok":
            lines.append(f"| {m['angle_deg']:g} | {m['model']} | {m['status']}: {m['error'][:120]} |" + " |" * 11)
            continue
        b = next((x for x in ms if x["angle_deg"] == m["angle_deg"] and x["model"] == "baseline" and x["status"] == "ok"), None)
        w = f"{m['window'][0]:.2f}-{m['window'][1]:.2f}" if m["window"] else "none"
        rel = (lambda k: pct(m[k], b[k]) if b is not None and b is not m else "")  # noqa: E731
        lines.append(
            f"| {m['angle_deg']:g} | {m['model']} | {w} | {m['off_wall_fraction']:.3f} | {m['radial_std_mm']:.1f} | {m['across_std_mm']:.1f} | "
            f"{m['flow_class']} ({LAB_CLASSES[m['angle_deg']]}) | {m['mean_speed_m_s']:.3f} | {rel('mean_speed_m_s')} | "
            f"{m['production_kg_s']:.3f} | {rel('production_kg_s')} | {m['steps']} | {m['ms_per_step']:.0f} | {rel('ms_per_step')} |"
        )
    if FIGURE.exists():
        lines += ["", f"![off-wall fraction per model](figures/{FIGURE.name})"]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", nargs="?", type=Path, help="the sweep's output (runs/lateral-study); default: the record")
    ap.add_argument("--docs", type=Path, default=ROOT / "docs" / "results.md")
    a = ap.parse_args()
    spec = check_sweep(load_sweep(SWEEP))
    if a.run_dir:
        rows, series = sr.merge(RECORD, a.run_dir, spec, spread_series)
    else:
        rows, series = sr.load(RECORD)
    ms = measures(rows, series)
    if any(m["status"] == "ok" for m in ms):
        figure(ms)
    body = section(ms)
    write_section(a.docs, HEADING, body)
    (RECORD / "measures.json").write_text(json.dumps(ms, indent=1, default=str) + "\n")
    print(body)


if __name__ == "__main__":
    main()
