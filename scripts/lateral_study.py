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
    .venv/bin/python scripts/lateral_study.py --auto-off 0.3       # also probe each case (auto-off)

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
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
from ifprs.studies import record as sr
from ifprs.studies.docs import write_section

ROOT = Path(__file__).resolve().parents[1]

from ifprs import analysis as an  # noqa: E402
from ifprs.scene import Scene  # noqa: E402
from ifprs.sweep import case_name, cases, check_sweep, load_sweep  # noqa: E402
from ifprs.writers import read_series  # noqa: E402

SWEEP = ROOT / "studies" / "lateral_study.toml"
RECORD = ROOT / "studies" / "results" / "lateral-study"
FIGURE = ROOT / "docs" / "figures" / "lateral_study.png"
HEADING = "Lateral study: each missing force at 75 and 90 degrees (issue 8)"
AUTO_OFF_HEADING = "Model no more than a scene needs: auto-off on the IFP scene"
AUTO_OFF_RECORD = RECORD / "auto_off.json"
MODEL_COST_RECORD = ROOT / "studies" / "results" / "model-cost.json"

# every case's mean speed is also averaged over this window (the same for all), since a
# steady window is not found in every case
FIXED_WINDOW = (1.0, 2.0)
# the lab's classes of thesis table 6.1 (12-16 mm rocks, 0.16-0.64 kg/s)
LAB_CLASSES = {75.0: "C,D", 90.0: "E"}


def spread_series(run_dir: Path, case: str) -> pa.Table | None:
    """The record's series of one case: the study's pipe series plus, per
    snapshot, the lateral spread of the rocks in the test section."""
    base = sr.case_series(run_dir, case)
    if base is None:
        return None
    scene = Scene.load(run_dir / case / "scene.toml")
    ls = an.lateral_spread_series(read_series(run_dir / case), an.PipeGeometry.of(scene))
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
        angle, seed = float(p["angle_deg"]), int(p.get("seed", 1))
        model = name.split("-", 1)[1].removesuffix(f"_seed{seed}")
        m = {"case": name, "angle_deg": angle, "model": model, "seed": seed, "status": r["status"], "error": r.get("error") or ""}
        if r["status"] == "ok":
            w = (r["t_steady_start_s"], r["t_steady_end_s"])
            steady = all(math.isfinite(x) for x in w) and w[1] > w[0]
            w = w if steady else FIXED_WINDOW  # no steady window: the spread over the fixed window
            s = series.get(name)
            m.update(
                window=w,
                steady=steady,
                speed_fixed_m_s=window_mean(s, "mean_speed_m_s", FIXED_WINDOW) if s is not None else math.nan,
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


def label(m: dict) -> str:
    return m["model"] if m["seed"] == 1 else f"{m['model']}, seed {m['seed']}"


def baseline_of(ms: list[dict], m: dict) -> dict | None:
    """The baseline of the same angle and seed (None for a baseline of another
    seed than 1: it is compared with seed 1's)."""
    seed = m["seed"] if m["model"] != "baseline" else 1
    return next((x for x in ms if x["angle_deg"] == m["angle_deg"] and x["model"] == "baseline" and x["seed"] == seed and x["status"] == "ok"), None)


def paired_section(ms: list[dict]) -> str:
    """Each model's effect as same-seed differences from the baseline, per seed and
    their mean, against the baselines' own seed-to-seed differences."""
    ok = [m for m in ms if m["status"] == "ok"]
    keys = [("off_wall_fraction", "off wall", "{:+.3f}", False), ("speed_fixed_m_s", "speed 1-2 s", "{:+.1f} %", True)]

    def diff(a: dict, b: dict, k: str, rel: bool) -> float:
        return 100 * (a[k] / b[k] - 1) if rel else a[k] - b[k]

    lines = [
        "Each model's effect as the difference from the baseline of the same seed (seed 1, and seed 2 where it was run), "
        "and the mean of the pair; the first rows of each angle are the baselines' own differences from seed 1 (the flow's "
        "chaos, the yardstick).",
        "",
        "| angle | model | " + " | ".join(f"{n}: per seed | {n}: mean" for _, n, _, _ in keys) + " |",
        "|---:|---|" + "---:|---:|" * len(keys),
    ]
    for angle in sorted({m["angle_deg"] for m in ok}):
        here = [m for m in ok if m["angle_deg"] == angle]
        b1 = next((m for m in here if m["model"] == "baseline" and m["seed"] == 1), None)
        if b1 is None:
            continue
        for b in (m for m in here if m["model"] == "baseline" and m["seed"] != 1):
            cells = [f"{fmt.format(diff(b, b1, k, rel))} | " for k, _, fmt, rel in keys]
            lines.append(f"| {angle:g} | baseline, seed {b['seed']} - seed 1 | " + " | ".join(c.rstrip(' | ') + " | -" for c in cells) + " |")
        for model in dict.fromkeys(m["model"] for m in here if m["model"] != "baseline"):
            pairs = [(m, baseline_of(ok, m)) for m in here if m["model"] == model]
            pairs = [(a, b) for a, b in pairs if b is not None and all(math.isfinite(a[k]) and math.isfinite(b[k]) for k, _, _, _ in keys)]
            if not pairs:
                continue
            cells = []
            for k, _, fmt, rel in keys:
                d = [diff(a, b, k, rel) for a, b in pairs]
                cells.append(", ".join(fmt.format(x) for x in d) + " | " + fmt.format(sum(d) / len(d)))
            lines.append(f"| {angle:g} | {model} ({len(pairs)} seed{'s' if len(pairs) > 1 else ''}) | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def pct(x: float, ref: float) -> str:
    return f"{100 * (x / ref - 1):+.1f} %" if ref and math.isfinite(x) and math.isfinite(ref) else "-"


def figure(ms: list[dict]) -> None:
    from ifprs import plots

    plt = plots._mpl()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    for ax, angle in zip(axes, (75.0, 90.0)):
        sel = [m for m in ms if m["angle_deg"] == angle and m["status"] == "ok"]
        models = list(dict.fromkeys(m["model"] for m in sel))
        first = {m["model"]: m for m in sel if m["seed"] == 1}
        ax.bar(models, [first[x]["off_wall_fraction"] if x in first else 0.0 for x in models], color=["grey" if x == "baseline" else "tab:blue" for x in models], label="seed 1")
        others = [(models.index(m["model"]), m["off_wall_fraction"]) for m in sel if m["seed"] != 1]
        if others:
            ax.plot(*zip(*others), "kD", ms=5, label="other seeds")
        ax.axhline(0.15, color="tab:red", ls="--", lw=1, label="'some chaos' (class D) above 0.15")
        ax.axhline(0.5, color="tab:purple", ls=":", lw=1, label="'total chaos' (class E) above 0.5, with no preferred side")
        ax.set_title(f"{angle:g} degrees (lab: {LAB_CLASSES[angle]})")
        ax.tick_params(axis="x", rotation=45)
        ax.grid(alpha=0.3, axis="y")
    axes[0].set_ylabel("rocks > 1 d off the wall\n(steady window; 1-2 s where none)")
    axes[0].legend(fontsize=8, loc="upper left")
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
        f"Every case: the thesis scene, 3 s, rocks placed at random at t = 0, {fixed} (the rows marked 'seed N' use that "
        "seed: other random positions, and other draws of the stochastic models); the numerics are the "
        "speed-accuracy front's (docs/benchmarks.md \"Cost target: whole runs\"). `magnus` includes the rotational "
        "drag torque; `dispersion` runs the Smagorinsky LES for its sub-grid k (no background k); `shape`, `wall_drag` "
        "and `all` replace the Cd factor 3 by their models (Cd factor 1). Spread measures are averages over the steady "
        "window of the rocks in the test section (over 1-2 s where no steady window was found); 'off wall' = more than one "
        "diameter between rock and wall; the classes are `analysis.classify` over the steady window (all snapshots where none "
        "was found); 'speed 1-2 s' is the test section's mean speed averaged over the same 1-2 s in every case. The cost "
        "per step is the case's wall time over its steps, two cases sharing the host's two cores (one thread each), so "
        "ratios within 10 % are noise.",
        "",
        "| angle | model | steady window [s] | off wall | radial std [mm] | across std [mm] | classes (lab) | mean speed [m/s] | vs baseline | production [kg/s] | vs baseline | speed 1-2 s [m/s] | vs baseline | steps | ms per step | vs baseline |",
        "|---:|---|---|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for m in ms:
        if m["status"] != "ok":
            lines.append(f"| {m['angle_deg']:g} | {label(m)} | {m['status']}: {m['error'][:120]} |" + " |" * 13)
            continue
        b = baseline_of(ms, m)
        w = f"{m['window'][0]:.2f}-{m['window'][1]:.2f}" if m["steady"] else f"none (spread over {FIXED_WINDOW[0]:g}-{FIXED_WINDOW[1]:g})"
        rel = (lambda k: pct(m[k], b[k]) if b is not None and b is not m else "")  # noqa: E731
        lines.append(
            f"| {m['angle_deg']:g} | {label(m)} | {w} | {m['off_wall_fraction']:.3f} | {m['radial_std_mm']:.1f} | {m['across_std_mm']:.1f} | "
            f"{m['flow_class']} ({LAB_CLASSES[m['angle_deg']]}) | {m['mean_speed_m_s']:.3f} | {rel('mean_speed_m_s')} | "
            f"{m['production_kg_s']:.3f} | {rel('production_kg_s')} | {m['speed_fixed_m_s']:.3f} | {rel('speed_fixed_m_s')} | "
            f"{m['steps']} | {m['ms_per_step']:.0f} | {rel('ms_per_step')} |"
        )
    lines += ["", paired_section(ms)]
    if FIGURE.exists():
        lines += ["", f"![off-wall fraction per model](figures/{FIGURE.name})"]
    return "\n".join(lines) + "\n"


def auto_off_probes(probe_s: float, angles: tuple[float, ...] = (75.0, 90.0)) -> dict:
    """``ifprs.prune`` on every seed-1 case of the sweep at ``angles``: the
    probe's lateral share, the notes (what it switched off or kept, and why), whether
    the pruned scene is another case's scene, and the probe's wall time. Kept in
    ``AUTO_OFF_RECORD``."""
    from ifprs.info import probe_budget, prune
    from ifprs.sweep import build_scene

    spec = check_sweep(load_sweep(SWEEP))
    mine = [p for p in cases(spec) if float(p["angle_deg"]) in angles and p.get("seed") == spec["fixed"].get("seed")]
    scenes = {case_name(p): build_scene(spec, p) for p in mine}
    hashes = {scene.hash(): name for name, scene in scenes.items()}
    out = {"probe_s": probe_s, "angles_deg": list(angles), "cases": {}}
    for name, scene in scenes.items():
        t0 = time.perf_counter()
        budget = probe_budget(scene, probe_s, threads=2)
        pruned, notes = prune(scene, probe_s, budget=budget)
        out["cases"][name] = {
            "lateral_p99_share": budget["lateral"]["p99_share"],
            "lateral_max_share": budget["lateral"]["max_share"],
            "budget": budget,
            "notes": notes,
            "pruned_is": hashes.get(pruned.hash()),
            "probe_wall_s": time.perf_counter() - t0,
        }
        print(name, json.dumps({k: v for k, v in out["cases"][name].items() if k != "budget"}), flush=True)
    AUTO_OFF_RECORD.write_text(json.dumps(out, indent=1) + "\n")
    return out


def auto_off_section(probes: dict, ms: list[dict]) -> str:
    cost = json.loads(MODEL_COST_RECORD.read_text()) if MODEL_COST_RECORD.exists() else {}
    ok = [m for m in ms if m["status"] == "ok"]
    lines = [
        f"Command: `.venv/bin/python scripts/lateral_study.py --auto-off {probes['probe_s']:g}` (record "
        "`studies/results/lateral-study/auto_off.json`). `ifprs.prune(scene, probe_s)` / `ifprs run --auto-off PROBE_S` "
        "(`ifprs.prune`) first runs the scene for the probe from its initial state, takes the force budget of the "
        "particle snapshots (every 5 steps), and switches off the buoyancy, the pressure-gradient and viscous force and the "
        "added mass where their share stays below 1 % of each particle's largest fluid force on 99 % of them. Drag is never "
        "switched off. Nor is the lateral force (the lifts and shedding): where it is negligible by that measure the run "
        "keeps it and says why, because of what this table shows. Each seed-1 case of the lateral study was probed for "
        f"{probes['probe_s']:g} s. Where the lateral force is negligible, the last columns give what switching the lifts "
        "off by hand would save and what it would change: the model's per-step work from `benches/model_cost.py` (75 "
        "degrees, record `studies/results/model-cost.json`) and the model's effect in the lateral study, as differences from "
        "the baseline of the same seed (seed 1, seed 2), against the baselines' own seed-to-seed difference.",
        "",
        "| case | lateral force: 99th percentile / largest share | auto-off | lifts off by hand saves (sample + forces per step) | their effect on the off-wall fraction | on the speed 1-2 s | baselines, seed 2 - seed 1: off wall / speed |",
        "|---|---:|---|---:|---:|---:|---:|",
    ]
    sf = cost.get("sample_forces_ms", {})
    for case, r in probes["cases"].items():
        angle, model = float(case.split("-", 1)[0]), case.split("-", 1)[1]
        did = "; ".join(n.split(":")[0] for n in r["notes"]) or "nothing"
        saved = effect_w = effect_v = yard = "-"
        if any(n.startswith("kept the lateral force") for n in r["notes"]):
            if angle == cost.get("angle_deg") and model in sf and "baseline" in sf:
                saved = f"{sf[model]:.1f} -> {sf['baseline']:.1f} ms"
            pairs = [(m, baseline_of(ok, m)) for m in ok if m["angle_deg"] == angle and m["model"] == model]
            pairs = [(a, b) for a, b in pairs if b is not None]
            effect_w = ", ".join(f"{a['off_wall_fraction'] - b['off_wall_fraction']:+.3f}" for a, b in pairs)
            effect_v = ", ".join(pct(a["speed_fixed_m_s"], b["speed_fixed_m_s"]) for a, b in pairs)
            b1 = next((m for m in ok if m["angle_deg"] == angle and m["model"] == "baseline" and m["seed"] == 1), None)
            b2 = next((m for m in ok if m["angle_deg"] == angle and m["model"] == "baseline" and m["seed"] == 2), None)
            if b1 and b2:
                yard = f"{b2['off_wall_fraction'] - b1['off_wall_fraction']:+.3f} / {pct(b2['speed_fixed_m_s'], b1['speed_fixed_m_s'])}"
        lines.append(f"| {case} | {r['lateral_p99_share']:.2%} / {r['lateral_max_share']:.2%} | {did} | {saved} | {effect_w} | {effect_v} | {yard} |")
    lines += [
        "",
        "The other savings the issue names stay advice, measured but not automatic: the fluid region no particle reaches and "
        "the tank sized to the flow (the tank block above the mouth and 0.12 m of tank width, reduced-pipe table above and "
        "docs/benchmarks.md \"Cost target: whole runs\"), and the 2D grid where a scene is planar (terminal-settling family: "
        "0.05x the cost at -0.25 %); the IFP scene is not planar. A probe sees only the start of a run, and the pipe's rocks "
        "reach the tank only after it, so a domain cut from a probe would be wrong there.",
    ]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", nargs="?", type=Path, help="the sweep's output (runs/lateral-study); default: the record")
    ap.add_argument("--docs", type=Path, default=ROOT / "docs" / "results.md")
    ap.add_argument("--auto-off", type=float, default=None, metavar="PROBE_S", help="probe each seed-1 case at 75 and 90 degrees that long and record what auto-off switches off or keeps")
    a = ap.parse_args()
    spec = check_sweep(load_sweep(SWEEP))
    if a.run_dir:
        rows, series = sr.merge(RECORD, a.run_dir, spec, spread_series, root=ROOT)
    else:
        rows, series = sr.load(RECORD)
    ms = measures(rows, series)
    if any(m["status"] == "ok" for m in ms):
        figure(ms)
    body = section(ms)
    write_section(a.docs, HEADING, body)
    (RECORD / "measures.json").write_text(json.dumps(ms, indent=1, default=str) + "\n")
    print(body)
    probes = auto_off_probes(a.auto_off) if a.auto_off else (json.loads(AUTO_OFF_RECORD.read_text()) if AUTO_OFF_RECORD.exists() else None)
    if probes is not None:
        text = auto_off_section(probes, ms)
        write_section(ROOT / "docs" / "speed-vs-accuracy.md", AUTO_OFF_HEADING, text)
        print(text)


if __name__ == "__main__":
    main()
