"""Issue 7's cost target on the thesis scene, over whole runs: the table of
``docs/benchmarks.md`` ("Cost target: whole runs") from the sweep
``studies/cost_target.toml``.

Each case is a whole 3 s run of the inclined-fall-pipe preset at 60 degrees
with 550 rocks (the study's scene) on two engine threads: the thesis's
numerics, the speed-accuracy front's settings, and the front's settings with
dt and dx halved (the accuracy reference). The script reads the sweep's
summary (wall time, steps, and the steady-window mean speed and production of
``ifprs.analysis``), builds each scene once for its cell counts, and writes the
table with each result's deviation from the halved run, the cost per
simulated second against the 60 s target, and the cost per fluid cell-step.
The summary is kept as the record (``studies/results/cost-target``), so the
table regenerates without the runs.

    ifprs sweep studies/cost_target.toml --workers 1
    .venv/bin/python scripts/cost_target.py runs/cost-target     # record + docs
    .venv/bin/python scripts/cost_target.py                      # docs from the record
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Optional

import pyarrow as pa
import pyarrow.parquet as pq
from ifprs.studies.docs import write_section

ROOT = Path(__file__).resolve().parents[1]

RECORD = ROOT / "studies" / "results" / "cost-target"
SWEEP = ROOT / "studies" / "cost_target.toml"
HEADING = "Cost target: whole runs"
TARGET_S = 60.0  # wall s per simulated s (issue 7)
TOLERANCE = 0.02  # against the run with dt and dx halved (issue 7)
# how the recorded runs shared the host (2026-12-20): part of the record, stated with the table
CONDITIONS = ("The thesis and front cases ran one after the other with nothing else on the host's two cores; the halved run "
              "shared them with two cases of the IFP study (one thread each), so its cost is indicative only, and it was stopped "
              "at 2.4 s, after its steady window (0.75-2.15 s) had ended.")
# which engine made the study record's runs (part of the record, stated above its table)
NOTE = ('*Runs of commit b7f574a, before the speed work of issue 17 (its step is 2.2x faster on two threads: "Coupled step\n'
        'against the previous engine"); the accuracy numbers stand, the costs are the old engine\'s.*\n\n')
KEEP = ("case", "params", "fluid_cells", "status", "error", "scene_hash", "simulated_s", "steps", "wall_s", "wall_s_per_simulated_s",
        "mean_speed_m_s", "production_kg_s", "t_steady_start_s", "t_steady_end_s", "n_test_section", "clusters")


def resolved(params: dict) -> dict:
    """A case's numerics as the preset and the scene resolve them (the preset's own
    defaults, not copies of them): dt, the pipe / tank cells, the tank above the mouth
    (preset arguments), the pressure tolerance and the Courant target (scene values)."""
    import inspect

    from ifprs import scenes
    from ifprs.sweep import build_scene, case_params, load_sweep

    spec = load_sweep(SWEEP)
    defaults = {k: p.default for k, p in inspect.signature(getattr(scenes, spec["preset"])).parameters.items()}
    args = {**defaults, **{k: v for k, v in case_params(spec, {**spec["fixed"], **params}).items() if "." not in k}}
    fluid = build_scene(spec, params)["fluid"]
    return {"dt_s": args["dt_s"], "dx_pipe": args["dx_pipe"], "dx_tank": args["dx_tank"], "tank_above_m": args["tank_above_m"],
            "tolerance": fluid["pressure_tolerance"], "courant_max": fluid["courant_max"]}


def label(params: dict) -> str:
    """Which of the settings a case is, against the thesis's numerics (the fixed parameters alone)."""
    s, base = resolved(params), resolved({})
    if s["dx_pipe"] < base["dx_pipe"]:
        return "front, dt and dx halved"
    if s["courant_max"] > base["courant_max"]:
        return f"front, Courant {s['courant_max']:g}"
    if s["dt_s"] > base["dt_s"]:
        return "front"
    return "thesis"


def settings(params: dict) -> str:
    s = resolved(params)
    return (f"dt {s['dt_s']:g} s, dx {1e3 * s['dx_pipe']:g} / {1e3 * s['dx_tank']:g} mm (pipe / tank), tolerance {s['tolerance']:g}, "
            f"tank above the mouth {s['tank_above_m']:g} m, Courant target {s['courant_max']:g}")


def stopped_row(case_dir: Path, margin_s: float = 0.15) -> Optional[dict]:
    """The row of a case stopped before its end (no summary row): the measurements of
    ``ifprs.analysis.pipe_summary`` over the snapshots it wrote, kept only when the
    steady window ended at least ``margin_s`` before the last snapshot - the end phase
    is then detected, and the window is the one the whole run would give (checked on
    the other cases: cut at 2.25 s of 3, the same window, speed and production). Wall
    time from the scene file to the last snapshot, steps those of the last snapshot."""
    from ifprs import analysis as an
    from ifprs.scene import Scene
    from ifprs.sweep import case_name, cases
    from ifprs.writers import read_series

    scene = Scene.load(case_dir / "scene.toml")
    parts = sorted((case_dir / "particles").glob("*.parquet"))
    if not parts:
        return None
    run = read_series(case_dir)
    t_last = float(run.column("time_s").to_numpy().max())
    steps = int(run.column("step").to_numpy().max())
    summary = an.pipe_summary(scene, case_dir)
    if not (summary["t_steady_end_s"] + margin_s <= t_last):
        return None
    wall = parts[-1].stat().st_mtime - (case_dir / "scene.toml").stat().st_mtime
    # the case's parameters from the sweep the directory belongs to (named by case_name)
    sweep_file = case_dir.parent / "sweep.json"
    spec = json.loads(sweep_file.read_text()) if sweep_file.exists() else {"fixed": {}, "grid": {}, "extra": []}
    params = next((q for q in cases(spec) if case_name(q) == case_dir.name), None)
    return {
        "case": case_dir.name,
        "params": json.dumps(params, sort_keys=True),
        "status": f"stopped at {t_last:g} s",
        "error": "",
        "scene_hash": scene.hash(),
        "simulated_s": t_last,
        "steps": steps,
        "wall_s": wall,
        "wall_s_per_simulated_s": wall / t_last,
        **{k: summary[k] for k in ("mean_speed_m_s", "production_kg_s", "t_steady_start_s", "t_steady_end_s", "n_test_section", "clusters")},
    }


def record(run_dir: Path, rec: Path = RECORD) -> pa.Table:
    """The run's summary rows (the columns the table needs), plus the rows of cases
    stopped after their steady window (:func:`stopped_row`), written as the record
    ``rec``. A record other than the study's own also gets the study record's reference
    run (dt and dx halved) where the run has none, so its rows are compared with it."""
    t = pq.read_table(run_dir / "summary.parquet")
    rows = t.to_pylist()
    done = {r["case"] for r in rows}
    for d in sorted(p for p in run_dir.iterdir() if p.is_dir() and p.name not in done):
        r = stopped_row(d)
        if r is not None:
            rows.append(r)
    main_rows = pq.read_table(RECORD / "summary.parquet").to_pylist() if (RECORD / "summary.parquet").exists() else []
    old = {r["case"]: r for r in main_rows}
    if rec != RECORD and (rec / "summary.parquet").exists():
        old.update({r["case"]: r for r in pq.read_table(rec / "summary.parquet").to_pylist()})
    if rec != RECORD and not any(label(json.loads(r["params"])) == REFERENCE for r in rows):
        rows += [r for r in main_rows if label(json.loads(r["params"])) == REFERENCE]
    for r in rows:  # the grid's fluid cells, built once per case (the halved grid takes a while)
        r["fluid_cells"] = old.get(r["case"], {}).get("fluid_cells") or fluid_cells(json.loads(r["params"]))
    t = pa.table({c: [r.get(c) for r in rows] for c in KEEP})
    rec.mkdir(parents=True, exist_ok=True)
    pq.write_table(t, rec / "summary.parquet")
    return t


def fluid_cells(params: dict) -> int:
    """Fluid cells of a case's grid."""
    from ifprs.simulation import Simulation
    from ifprs.sweep import build_scene, load_sweep

    return int(Simulation(build_scene(load_sweep(SWEEP), params), threads=1).info()["fluid_cells"])


def pct(x: float, ref: float) -> str:
    return f"{100 * (x / ref - 1):+.2f} %" if ref and math.isfinite(x) and math.isfinite(ref) else ""


REFERENCE = "front, dt and dx halved"


def section(rows: list[dict], conditions: str = CONDITIONS, command: str = "", rec: Path = RECORD) -> str:
    by = {label(json.loads(r["params"])): r for r in rows if r.get("status") == "ok" or r.get("status", "").startswith("stopped")}
    ref = by.get(REFERENCE)
    out = [
        (NOTE if rec == RECORD else "") + "Whole 3 s runs of the study's scene (`inclined_fall_pipe(angle_deg=60, n_particles=550)`, rocks released at",
        "t = 0, the steady window found by `ifprs.analysis`), each on two engine threads, one case at a time, written by",
        command or "`ifprs sweep studies/cost_target.toml --workers 1` then `.venv/bin/python scripts/cost_target.py runs/cost-target`",
        f"(record `{rec.relative_to(ROOT)}`; `scripts/cost_target.py` alone regenerates this table from it).",
        "Wall time includes building the scene and writing a snapshot every 0.05 s. " + conditions,
        "",
        "| setting | fluid cells | steps | wall s per simulated s | us per fluid cell-step | mean speed [m/s] | production [kg/s] | speed vs halved | production vs halved |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name in sorted(by, key=lambda n: (n != "thesis", "halved" in n, n)):
        r = by[name]
        p = json.loads(r["params"])
        fluid = r["fluid_cells"]
        per_cell = 1e6 * r["wall_s"] / (r["steps"] * fluid)
        steps = r["steps"] if r["status"] == "ok" else f"{r['steps']} ({r['status']})"
        out.append(
            f"| {name}: {settings(p)} | {fluid} | {steps} | {r['wall_s_per_simulated_s']:.1f} | {per_cell:.2f} | "
            f"{r['mean_speed_m_s']:.4f} | {r['production_kg_s']:.4f} | "
            f"{pct(r['mean_speed_m_s'], ref['mean_speed_m_s']) if ref and r is not ref else ''} | "
            f"{pct(r['production_kg_s'], ref['production_kg_s']) if ref and r is not ref else ''} |"
        )
    failed = [r for r in rows if r.get("status") != "ok" and not r.get("status", "").startswith("stopped")]
    for r in failed:
        out.append(f"\nFailed: `{r['case']}`: {r['error']}")
    out.append("")
    thesis = by.get("thesis")
    for name, r in by.items():
        if r is ref:
            continue
        cost = r["wall_s_per_simulated_s"]
        line = f"- {name}: {cost:.1f} s per simulated second ({'within' if cost <= TARGET_S else 'above'} the target of {TARGET_S:g} s"
        if thesis is not None and r is not thesis:
            line += f", {thesis['wall_s_per_simulated_s'] / cost:.2f}x faster than the thesis's numerics"
        line += ")"
        if ref is not None:
            dv = abs(r["mean_speed_m_s"] / ref["mean_speed_m_s"] - 1)
            dq = abs(r["production_kg_s"] / ref["production_kg_s"] - 1)
            ok = dv <= TOLERANCE and dq <= TOLERANCE
            line += (f"; mean speed {100 * dv:.2f} % and production {100 * dq:.2f} % from the run with dt and dx halved, "
                     f"{'within' if ok else 'outside'} the {100 * TOLERANCE:g} % of the target")
        out.append(line + ".")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", nargs="?", type=Path, help="the sweep's output (runs/cost-target); default: the record")
    ap.add_argument("--docs", type=Path, default=ROOT / "docs" / "benchmarks.md")
    ap.add_argument("--record", type=Path, default=RECORD, help="the record to write or read (default: the study's)")
    ap.add_argument("--heading", default=HEADING, help="the docs section to write")
    ap.add_argument("--conditions", default=CONDITIONS, help="how the runs shared the host (stated with the table)")
    ap.add_argument("--command", default="", help="the commands that made the runs (stated with the table)")
    a = ap.parse_args()
    rec = a.record.resolve()
    t = record(a.run_dir, rec) if a.run_dir else pq.read_table(rec / "summary.parquet")
    body = section(t.to_pylist(), a.conditions, a.command, rec)
    write_section(a.docs, a.heading, body)
    print(body)


if __name__ == "__main__":
    main()
