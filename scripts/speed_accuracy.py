"""Speed against accuracy (issue 7): families of settings, error against cost, the Pareto front.

Three scenes, each run with a base setting and with one setting changed at a time
(grid spacing, dt, kernel type, distance factor gamma, DEM sub-steps per
collision, Young's modulus, domain width, 2D against 3D where the scene allows):

- ``settling``: one 10 mm rock settling from rest in a closed box of water
  (thesis table 5.1). Error: the larger of the terminal-velocity error and the
  largest deviation of w(t) from the independently integrated ODE
  (``reference_data/velocity_history_d10mm.csv``), in % of u_t.
- ``hindered``: batch settling of 10 mm rocks at alpha_p = 0.1 in a
  0.1 x 0.1 x 0.8 m box (thesis table 5.5, the quick verification scene).
  Error: core settling speed against the Di Felice (1994) equilibrium.
- ``ifp``: a reduced inclined fall pipe (60 degrees, the preset's 120 mm pipe
  cut to 1.44 m, 2.5 % rocks of 14 mm by volume, 1 s). Error: the mean speed of
  the rocks in the pipe over 0.4-1 s against the finest run of the family
  (5 mm cells); a second seed gives the run-to-run noise floor.

Cost is the wall time of ``Simulation.run`` (one engine thread; the scene build
excluded) and, as a load-free measure, fluid cell-steps and DEM particle
sub-steps. A setting is on the Pareto front when no cheaper run of its family
has a smaller error. Results are kept in ``studies/results/speed-accuracy/
record.json`` (the run directory is not needed to regenerate the tables);
``python/ifprs/data/pareto.json`` takes the settings the study found dominated
(the same accuracy at more cost), which ``ifprs info`` warns about.

    .venv/bin/python scripts/speed_accuracy.py                     # run what the record lacks, write docs + data
    .venv/bin/python scripts/speed_accuracy.py --only settling     # one family
    .venv/bin/python scripts/speed_accuracy.py --rerun --only ifp  # run again even if recorded
    .venv/bin/python scripts/speed_accuracy.py --docs-only         # tables, figures and data from the record
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from ifprs.info import BUDGET_FRACTION
from ifprs.studies.docs import git_commit
from ifprs.studies.pareto import (
    DOMINATED_COST,
    DOMINATED_COST_EQUAL_WORK,
    SAME_ACCURACY_PP,
    Family,
    base_cpu,
    dominated,
    errors,
    noise_floor,
    pareto,
)

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / "studies" / "results" / "speed-accuracy" / "record.json"
DOC = ROOT / "docs" / "speed-vs-accuracy.md"
FIG = ROOT / "docs" / "figures"
DATA = ROOT / "python" / "ifprs" / "data" / "pareto.json"


# the other kernel types against the base's Gaussian polynomial (one variant each)
KERNELS = {k: {"kernel": k} for k in ("centroid", "trilinear", "gaussian_exact")}


def _timed_run(sim, until: float, callbacks=(), every=None) -> dict:
    info = sim.info()
    clock = _Clock()
    sim.run(until=until, progress=False, callbacks=list(callbacks), every=every)
    return _cost(sim, info, clock)


class _Clock:
    """Wall time and CPU time of this process since construction. The CPU time is the
    cost the study compares: another run sharing the machine stretches the wall time
    of a one-thread run far more than its CPU time."""

    def __init__(self):
        self.wall0, self.cpu0 = time.perf_counter(), time.process_time()

    def read(self) -> tuple[float, float]:
        return time.perf_counter() - self.wall0, time.process_time() - self.cpu0


def _cost(sim, info: dict, clock: "_Clock") -> dict:
    """CPU and wall time, and the load-free counts: fluid cell-steps and DEM particle sub-steps."""
    n = len(sim.particles())
    wall, cpu = clock.read()
    return {
        "cpu_s": cpu,
        "wall_s": wall,
        "steps": sim.step_count,
        "fluid_cells": info.get("fluid_cells", 0),
        "cell_steps": info.get("fluid_cells", 0) * sim.step_count,
        "particles": n,
        "particle_substeps": float(info.get("dem_substeps_per_step", 0)) * sim.step_count * n,
    }


# ---------------------------------------------------------------- settling


def run_settling(s: dict) -> dict:
    from ifprs import Simulation, scenes
    from ifprs.verify.cases import settling_metrics

    sc = scenes.settling_sphere(d_p=0.01, dx=s["dx"], gamma=s["gamma"], kernel=s["kernel"], end_s=0.6, width_m=s["width"], dt_s=s["dt"], two_d=s["two_d"])
    sim = Simulation(sc, threads=1)
    ts, ws = [0.0], [0.0]

    def rec(x):
        ts.append(x.time)
        ws.append(-float(x.particles().column("w").to_numpy()[0]))

    out = _timed_run(sim, 0.6, [rec], 0.01)
    u, err, hist = settling_metrics(np.array(ts), np.array(ws))
    out.update(value=u, error_pct=100 * max(abs(err), hist) * (1 if err >= 0 else -1), terminal_error_pct=100 * err, history_pct=100 * hist)
    return out


SETTLING = Family(
    "settling",
    "Terminal settling of a 10 mm rock (thesis table 5.1)",
    base=dict(dx=0.02, dt=1e-3, gamma=1.0, kernel="gaussian_polynomial", width=0.3, two_d=False),
    variants={
        "base (dx 2 d_p)": {},
        "dx 3 d_p": dict(dx=0.03),
        "dx 1.5 d_p": dict(dx=0.015),
        "dx d_p": dict(dx=0.01),
        "dt 4e-3": dict(dt=4e-3),
        "dt 2e-3": dict(dt=2e-3),
        "dt 5e-4": dict(dt=5e-4),
        **KERNELS,
        "centroid, dx d_p": dict(kernel="centroid", dx=0.01),
        "gamma 0.5": dict(gamma=0.5),
        "gamma 2": dict(gamma=2.0),
        "gamma 3": dict(gamma=3.0),
        "box 0.15 m": dict(width=0.15),
        "box 0.6 m": dict(width=0.6),
        "2D (periodic slab)": dict(two_d=True),
    },
    run=run_settling,
    dp_over_dx=0.5,
    quantity="terminal velocity u_t [m/s]",
    reference="the ODE with the same drag and added mass, integrated separately (u_t = 0.7358 m/s)",
    notes=[
        "The 2D run is a periodic slab one cell thick: the rock settles in a row of its own images 20 mm apart, "
        "which is not the scene; it is in the table to show what the cheapest grid gives, not as an option for it.",
    ],
)


# ---------------------------------------------------------------- hindered


def run_hindered(s: dict) -> dict:
    from ifprs import Simulation
    from ifprs.verify.cases import HINDERED_V1, hindered_core_speed, hindered_scene

    sc = hindered_scene(0.1, width=0.1, height=0.8)
    sc["fluid"]["grid"]["spacing_m"] = s["dx"]
    sc["time"]["dt_s"] = s["dt"]
    sc["coupling"] = {"gamma": s["gamma"], "kernel": s["kernel"]}
    sc["dem"]["collision_resolution_steps"] = s["collision_steps"]
    sc["materials"][0]["youngs_modulus_pa"] = s["youngs_modulus_pa"]
    sim = Simulation(sc, threads=1)
    info = sim.info()
    clock = _Clock()
    u = hindered_core_speed(sim, until=0.6)
    out = _cost(sim, info, clock)
    ref = HINDERED_V1[0.1]
    out.update(value=u, error_pct=100 * (u - ref) / ref)
    return out


HINDERED = Family(
    "hindered",
    "Hindered settling of 10 mm rocks at alpha_p = 0.1 (thesis table 5.5)",
    base=dict(dx=0.01, dt=2e-3, gamma=1.0, kernel="gaussian_polynomial", collision_steps=20, youngs_modulus_pa=6e7),
    variants={
        "base (dx d_p)": {},
        "dx 2 d_p": dict(dx=0.02),
        "dx 1.25 d_p": dict(dx=0.0125),
        "dx 0.67 d_p": dict(dx=0.1 / 15),
        "dt 4e-3": dict(dt=4e-3),
        "dt 1e-3": dict(dt=1e-3),
        **KERNELS,
        "gamma 1.5": dict(gamma=1.5),
        "gamma 2": dict(gamma=2.0),
        "8 steps per collision": dict(collision_steps=8),
        "40 steps per collision": dict(collision_steps=40),
        "E 30 GPa (real rock)": dict(youngs_modulus_pa=3e10),
    },
    run=run_hindered,
    dp_over_dx=1.0,
    quantity="core settling speed [m/s]",
    reference="the Di Felice (1994) equilibrium with the same drag law (reference_data/hindered_settling_d10mm.csv, V1 = 0.5804 m/s)",
)


# ---------------------------------------------------------------- reduced IFP

IFP_WINDOW_S = (0.4, 1.0)


def run_ifp(s: dict) -> dict:
    from ifprs import Simulation, scenes
    from ifprs.info import force_budget

    sc = scenes.inclined_fall_pipe(
        angle_deg=60.0,
        concentration=0.025,
        pipe_length_m=1.44,
        dx_pipe=s["dx"],
        dt_s=s["dt"],
        gamma=s["gamma"],
        kernel=s["kernel"],
        youngs_modulus_pa=s["youngs_modulus_pa"],
        seed=s["seed"],
        tank_above_m=s["tank_above_m"],
        tank_width_m=s["tank_width_m"],
    )
    d = sc.to_dict()
    d["dem"]["collision_resolution_steps"] = s["collision_steps"]
    d["fluid"]["pressure_tolerance"] = s["pressure_tolerance"]
    d["forces"]["added_mass"] = s["added_mass"]
    d["forces"]["fluid_stress"] = s["fluid_stress"]
    sim = Simulation(d, threads=1)
    speeds, snaps = [], []

    def rec(x):
        t = x.particles(forces=True)
        if x.time > 0:
            snaps.append(t)
        if x.time < IFP_WINDOW_S[0] - 1e-9:
            return
        z = t.column("z").to_numpy()
        inside = z > 0.0
        sp = np.sqrt(sum(t.column(c).to_numpy() ** 2 for c in ("u", "v", "w")))[inside]
        if sp.size:
            speeds.append(float(np.mean(sp)))

    out = _timed_run(sim, IFP_WINDOW_S[1], [rec], 0.05)
    out.update(value=float(np.mean(speeds)), error_pct=None, force_budget=force_budget(snaps))
    return out


IFP = Family(
    "ifp",
    "Reduced inclined fall pipe (60 degrees, 1.44 m pipe, 2.5 % rocks of 14 mm, 1 s)",
    base=dict(
        dx=0.0075,
        dt=2e-3,
        gamma=1.0,
        kernel="gaussian_polynomial",
        collision_steps=20,
        youngs_modulus_pa=6e7,
        seed=1,
        pressure_tolerance=1e-6,
        added_mass=True,
        fluid_stress="pressure_and_viscous",
        tank_above_m=0.12,
        tank_width_m=0.36,
    ),
    variants={
        "base (thesis: dx 7.5 mm, dt 2e-3)": {},
        "seed 2": dict(seed=2),
        "dx 5 mm (finest)": dict(dx=0.005),
        "dx 15 mm": dict(dx=0.015),
        "dx 10 mm": dict(dx=0.01),
        "dt 4e-3": dict(dt=4e-3),
        "pressure tolerance 1e-4": dict(pressure_tolerance=1e-4),
        "pressure tolerance 1e-5": dict(pressure_tolerance=1e-5),
        # model no more than the scene needs: fluid and forces the rocks may not need
        "no tank above the mouth": dict(tank_above_m=0.0),
        "tank 0.24 m wide": dict(tank_width_m=0.24),
        "added mass off": dict(added_mass=False),
        "pressure-gradient and viscous force off": dict(fluid_stress="off"),
        "dt 1e-3": dict(dt=1e-3),
        # the cheap settings together (the cost target of issue 7)
        "fast: dt 4e-3, tolerance 1e-4, no tank above": dict(dt=4e-3, pressure_tolerance=1e-4, tank_above_m=0.0),
        # the rest in the order of what they are likely to tell (the family runs in this order)
        "trilinear": dict(kernel="trilinear"),
        "centroid": dict(kernel="centroid"),
        "10 steps per collision": dict(collision_steps=10),
        "gaussian_exact": dict(kernel="gaussian_exact"),
        "40 steps per collision": dict(collision_steps=40),
        "E 30 GPa (real rock)": dict(youngs_modulus_pa=3e10),
    },
    run=run_ifp,
    dp_over_dx=0.014 / 0.0075,
    quantity="mean rock speed in the pipe, 0.4-1 s [m/s]",
    reference="the finest run of the family (5 mm pipe cells, d_p / dx = 2.8)",
    reference_variant="dx 5 mm (finest)",
    noise_variant="seed 2",
    notes=[
        "The time step is adaptive in the preset (the Courant target caps it), so 'dt 4e-3' is an upper limit; the table gives the steps taken.",
    ],
)

FAMILIES = {f.name: f for f in (SETTLING, HINDERED, IFP)}


# ---------------------------------------------------------------- record


def load_record() -> dict:
    return json.loads(RECORD.read_text()) if RECORD.exists() else {}


def save_record(rec: dict) -> None:
    RECORD.parent.mkdir(parents=True, exist_ok=True)
    RECORD.write_text(json.dumps(rec, indent=1, sort_keys=True) + "\n")


def run_family(fam: Family, rec: dict, rerun: bool, only_variants: list) -> None:
    done = rec.setdefault(fam.name, {})
    for name, over in fam.variants.items():
        if only_variants and name not in only_variants:
            continue
        if name in done and not rerun:
            continue
        settings = {**fam.base, **over}
        load = os.getloadavg()[0]
        print(f"[{fam.name}] {name} ...", flush=True)
        try:
            out = fam.run(settings)
            out["status"] = "ok"
        except Exception as e:  # a setting where the method fails is a result too
            out = {"status": "failed", "error": f"{type(e).__name__}: {e}"}
        out.update(settings=settings, commit=git_commit(ROOT), date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), load_before=load)
        done[name] = out
        print(f"    -> {out.get('value', out.get('error'))}  {out.get('cpu_s', 0):.1f} s CPU", flush=True)
        save_record(rec)


def family_section(fam: Family, rows: dict) -> tuple[str, list]:
    err = errors(fam, rows)
    cost = {n: rows[n]["cpu_s"] for n in err}
    excl = (fam.reference_variant,) if fam.reference_variant else ()
    front = pareto(err, cost, exclude=excl)
    base = next(iter(fam.variants))
    dom = dominated(fam, rows, err)
    noise = noise_floor(fam, rows, err)
    lines = [f"## {fam.title}", ""]
    lines.append(f"Quantity: {fam.quantity}. Reference: {fam.reference}. Base setting: " + ", ".join(f"{k} = {v}" for k, v in fam.base.items()) + ".")
    if noise:
        lines.append(f"Run-to-run noise floor (seed 2 against seed 1): {noise:.2f} percentage points.")
    lines += ["", "| setting | value | error [%] | CPU [s] | cost / base | wall [s] | fluid cell-steps | DEM particle sub-steps | steps | on the front |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|:---:|"]
    for name in fam.variants:
        r = rows.get(name)
        if r is None:
            lines.append(f"| {name} | not run | | | | | | | | |")
            continue
        if r.get("status") != "ok":
            lines.append(f"| {name} | failed: {r.get('error', '')[:120]} | | | | | | | | |")
            continue
        on = "reference" if name in excl else ("yes" if name in front else "")
        ratio = r["cpu_s"] / base_cpu(fam, rows) if base in rows and rows[base].get("status") == "ok" else float("nan")
        lines.append(
            f"| {name} | {r['value']:.4f} | {err.get(name, float('nan')):+.2f} | {r['cpu_s']:.1f} | {ratio:.2f} | {r['wall_s']:.1f} | {r['cell_steps']:.3g} | {r['particle_substeps']:.3g} | {r['steps']} | {on} |"
        )
    first = min((r["date"] for r in rows.values() if "date" in r), default="?")
    commits = sorted({r.get("commit", "?") for r in rows.values()})
    loads = [r.get("load_before", float("nan")) for r in rows.values()]
    lines += [
        "",
        f"![error against cost](figures/speed_accuracy_{fam.name}.png)",
        "",
        f"Front (cheapest first): {', '.join(front) if front else '-'}.",
        f"Runs from {first}, commit(s) {', '.join(commits)}, one engine thread, load average before each run {min(loads):.1f}-{max(loads):.1f}. "
        "Cost is the CPU time of the run (another long run shared the machine, which stretches wall times far more; "
        "cell-steps and particle sub-steps are load-free).",
    ]
    if dom:
        lines.append("")
        lines.append("Dominated (a cheaper setting does as well; `ifprs info` warns):")
        for d in dom:
            lines.append(f"- {d['setting']} = {d['value']} instead of {d['suggested']}: {d['cost_ratio']:.2f}x the cost, error {d['error_pct']:+.2f} % against {d['suggested_error_pct']:+.2f} % (tolerance {d['tolerance_pp']:.2f} pp)")
    for n in fam.notes:
        lines += ["", n]
    return "\n".join(lines), dom


def figure(fam: Family, rows: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    err = errors(fam, rows)
    if not err:
        return
    cost = {n: rows[n]["cpu_s"] for n in err}
    excl = (fam.reference_variant,) if fam.reference_variant else ()
    front = pareto(err, cost, exclude=excl)
    floor = 1e-3  # errors below this are drawn at it (log axis)
    fig, ax = plt.subplots(figsize=(7.5, 5))
    for n in err:
        if n in excl:
            ax.axvline(cost[n], color="k", ls="--", lw=0.8, label=f"reference: {n}")
            continue
        y = max(abs(err[n]), floor)
        ax.scatter(cost[n], y, color="C3" if n in front else "C0", s=30, zorder=3)
        ax.annotate(n, (cost[n], y), textcoords="offset points", xytext=(4, 3), fontsize=7)
    failed = [n for n, r in rows.items() if r.get("status") != "ok"]
    if failed:
        ax.text(0.01, 0.01, "failed: " + ", ".join(failed), transform=ax.transAxes, fontsize=7, color="C3", va="bottom")
    fx = [cost[n] for n in front]
    fy = [max(abs(err[n]), floor) for n in front]
    if fx:
        ax.step(fx + [max(cost.values()) * 1.5], fy + [fy[-1]], where="post", color="C3", lw=1, label="Pareto front")
    noise = noise_floor(fam, rows, err)
    if noise > 0:
        ax.axhline(noise, color="grey", ls=":", lw=1, label="seed-to-seed noise")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("CPU time of the run [s] (one engine thread)")
    ax.set_ylabel("|error| [%]")
    ax.set_title(fam.title, fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    FIG.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(FIG / f"speed_accuracy_{fam.name}.png", dpi=110)
    plt.close(fig)


SAVINGS = (
    "added mass off",
    "pressure-gradient and viscous force off",
    "no tank above the mouth",
    "tank 0.24 m wide",
    "pressure tolerance 1e-5",
    "pressure tolerance 1e-4",
    "dt 4e-3",
    "dx 10 mm",
    "fast: dt 4e-3, tolerance 1e-4, no tank above",
)


def model_section(rec: dict) -> str | None:
    """'Model no more than a scene needs' on the reduced IFP: the force budget of the base
    run, and what leaving out each force or fluid region (or loosening a setting) buys and costs."""
    fam, rows = IFP, rec.get("ifp", {})
    base = next(iter(fam.variants))
    if rows.get(base, {}).get("status") != "ok":
        return None
    err = errors(fam, rows)
    noise = noise_floor(fam, rows, err)
    lines = ["## Model no more than a scene needs (reduced IFP)", ""]
    b = rows[base].get("force_budget")
    if b:
        lines += [
            "Force budget of the base run (`ifprs.info.force_budget` over the particle snapshots every 0.05 s; share of each "
            f"particle's largest fluid-force term; `ifprs info --probe-s` prints the same for any scene, and names a term as negligible "
            f"when its 99th percentile is below {BUDGET_FRACTION:.0%}):",
            "",
            "| term | median share | 99th percentile | max |",
            "|---|---:|---:|---:|",
        ]
        for t, v in b.items():
            lines.append(f"| {t} | {100 * v['median_share']:.2f} % | {100 * v['p99_share']:.2f} % | {100 * v['max_share']:.2f} % |")
        lines.append("")
    lines += [
        f"Each saving alone against the base ({base_cpu(fam, rows):.0f} s CPU, the mean of its two seeds; error {err.get(base, 0):+.2f} % against the finest run; "
        f"seed-to-seed noise {noise:.2f} percentage points):",
        "",
        "| saving | CPU [s] | cost / base | fluid cells | error [%] | change against the base [pp] |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for name in SAVINGS:
        r = rows.get(name)
        if not r or r.get("status") != "ok":
            lines.append(f"| {name} | {'not run' if not r else 'failed'} | | | | |")
            continue
        lines.append(
            f"| {name} | {r['cpu_s']:.0f} | {r['cpu_s'] / base_cpu(fam, rows):.2f} | {r['fluid_cells']} | {err[name]:+.2f} | {err[name] - err[base]:+.2f} |"
        )
    lines += [
        "",
        "A force costs almost nothing to evaluate (the coupling's sample + forces phase is a few % of a step, "
        "`docs/benchmarks.md`), so leaving one out buys no time; what it changes in the result is the reason to keep it. "
        "The savings that buy time are the fluid's: fewer cells (the tank, the grid) and fewer or cheaper steps. "
        "The pipe is not planar, so a 2D grid does not apply to it; the settling family shows what a 2D slab does to a single rock.",
    ]
    return "\n".join(lines)


HEADER = """# Speed against accuracy

The user asked to *chart speed against accuracy*. Each family below runs one scene with a base
setting and with one setting changed at a time, and charts the error against the wall time of the
run; a setting is on the Pareto front when no cheaper run of its family is more accurate. Settings
whose effect does not depend on the scene (kernel type, DEM sub-steps per collision, Young's
modulus, pressure tolerance) and that the study found *dominated* (at least {cost}x the cost of a
cheaper one, {cost_eq}x where both runs do the same load-free work, without being more accurate than it
by more than {pp} percentage points or the family's seed-to-seed noise)
are written to `python/ifprs/data/pareto.json`, and `ifprs info` warns about them with the measured
cost and the cheaper setting. Grid spacing and dt depend on the scene, so they are charted here, not guessed by
`ifprs info`; stability limits are in `docs/stability.md`.

Regenerate: `.venv/bin/python scripts/speed_accuracy.py` (runs what `studies/results/speed-accuracy/record.json`
lacks; `--docs-only` rewrites this page, the figures and `pareto.json` from the record; `--rerun --only FAMILY`
runs a family again).
"""


FINDINGS = "## Findings"


def kept_findings() -> str:
    """The hand-written reading of the tables (section ``## Findings``), kept across rewrites."""
    if not DOC.exists():
        return ""
    text = DOC.read_text()
    i = text.find(f"\n{FINDINGS}\n")
    if i < 0:
        return ""
    j = text.find("\n## ", i + len(FINDINGS) + 2)
    return text[i + 1 : j + 1 if j >= 0 else len(text)].rstrip() + "\n\n"


def front_data(rec: dict) -> dict:
    """What ``ifprs/data/pareto.json`` holds: the dominated settings and the measured ones."""
    dom, measured = [], []
    for fam in FAMILIES.values():
        rows = rec.get(fam.name, {})
        if not rows:
            continue
        dom += dominated(fam, rows, errors(fam, rows))
        for name, over in fam.variants.items():
            if len(over) == 1 and rows.get(name, {}).get("status") == "ok":
                (k, v), = over.items()
                if k in fam.transferable:
                    measured.append({"family": fam.name, "setting": k, "dp_over_dx": round(fam.dp_over_dx, 3), "values": [fam.base[k], v]})
    return {
        "note": "settings found dominated by scripts/speed_accuracy.py (docs/speed-vs-accuracy.md): the base setting of the family gives the same accuracy for less",
        "dominated": dom,
        "measured": measured,
    }


def write_outputs(rec: dict) -> None:
    sections = []
    for fam in FAMILIES.values():
        rows = rec.get(fam.name, {})
        if not rows:
            continue
        figure(fam, rows)
        s, _ = family_section(fam, rows)
        sections.append(s)
    m = model_section(rec)
    if m:
        sections.append(m)
    DOC.write_text(HEADER.format(cost=DOMINATED_COST, cost_eq=DOMINATED_COST_EQUAL_WORK, pp=SAME_ACCURACY_PP) + "\n" + kept_findings() + "\n\n".join(sections) + "\n")
    DATA.write_text(json.dumps(front_data(rec), indent=1) + "\n")
    print(f"wrote {DOC.relative_to(ROOT)}, {DATA.relative_to(ROOT)}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", action="append", default=[], choices=sorted(FAMILIES), help="run only this family (repeatable)")
    ap.add_argument("--variant", action="append", default=[], help="run only the variant of this name (repeatable)")
    ap.add_argument("--rerun", action="store_true", help="run again what the record has")
    ap.add_argument("--docs-only", action="store_true", help="write the docs and data from the record without running")
    ap.add_argument("--check-data", action="store_true", help="exit 1 unless ifprs/data/pareto.json is what the record gives (writes nothing)")
    a = ap.parse_args(argv)
    rec = load_record()
    if a.check_data:
        want = front_data(rec)
        have = json.loads(DATA.read_text())
        if have != want:
            print(f"{DATA.relative_to(ROOT)} differs from what {RECORD.relative_to(ROOT)} gives; rerun with --docs-only", file=sys.stderr)
            return 1
        print(f"{DATA.relative_to(ROOT)} is what the record gives ({len(want['dominated'])} dominated settings)")
        return 0
    if not a.docs_only:
        for name in a.only or list(FAMILIES):
            run_family(FAMILIES[name], rec, a.rerun, a.variant)
    write_outputs(rec)
    return 0


if __name__ == "__main__":
    sys.exit(main())
