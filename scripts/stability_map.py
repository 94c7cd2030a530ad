"""Stability and accuracy maps of ``docs/stability.md`` (issue 7), one per mechanism.

Mechanism ``collision``: the DEM's sub-steps per collision. A dry head-on
collision of two 14 mm rocks (``ifprs.stability.pair_restitution``) for every
set restitution e and ``dem.collision_resolution_steps`` N of the grid below,
Hertz and linear contacts; the measured restitution against the set one. The
region is *accurate* where the error is below 1 %, *inaccurate* up to 5 %,
*poor* beyond. The boundary written to ``python/ifprs/data/stability.json``
(and used by ``ifprs info``) is, per e, the smallest N from which on every
mapped N stays accurate.

Mechanism ``drag``: the fluid-side drag reaction. A settling suspension of
2 mm beads in a viscous liquid (``ifprs.stability.suspension_run``) run to
0.2 s with fixed steps whose drag number ``K dt / (rho alpha)`` spans 0.1-10,
the reaction explicit or semi-implicit; the mean particle velocity against
the explicit run at the smallest step, and whether the run went through.

Mechanism ``courant``: the production-fed sliding layer of the continuity case
(``ifprs.stability.sliding_layer_run``) with fixed fluid steps whose largest
Courant number spans 0.1 to past the engine's limit of 1; the particle speed
averaged over 0.5-1 s against the smallest step.

Mechanism ``packing``: alpha_c approaching packing. 5 mm rocks settle into a
packed bed in a closed box of water (``ifprs.stability.bed_run``) for each
kernel (and the Gaussian polynomial at gamma 0.5) and particle-to-cell ratios
d_p / dx of 1/3-2.5; the largest cell particle fraction against the densest
sphere packing, clamped cells, the bed's rms speed at rest and whether the run
went through. The boundary written to ``stability.json`` (used by ``ifprs
info``) is, per kernel at gamma 1, the largest mapped ratio up to which every
run was stable. The runs are kept in ``studies/results/stability-packing.json``;
``--from-record`` redraws the section from it.

Mechanism ``overlap``: two 14 mm rocks placed at rest overlapping by a fraction
of their diameter (``ifprs.stability.overlap_release``) for three Young's
moduli; the speed at which they part against sqrt(e) times the Hertz energy
release, and where ``ifprs info`` warns (``RELEASE_SPEED_LIMIT``).

    .venv/bin/python scripts/stability_map.py                    # every mechanism
    .venv/bin/python scripts/stability_map.py --only drag        # one
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from ifprs.studies.docs import write_section

ROOT = Path(__file__).resolve().parents[1]

from ifprs import stability  # noqa: E402

RESTITUTIONS = [0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9]
STEPS = [4, 5, 6, 7, 8, 10, 12, 14, 16, 20, 25, 30, 40]
MODELS = ["hertz", "linear"]


def classify(err: float) -> str:
    a = abs(err)
    return "accurate" if a < stability.RESTITUTION_TOLERANCE else ("inaccurate" if a < 0.05 else "poor")


def collision_map(out_fig: Path) -> tuple[str, dict]:
    t0 = time.perf_counter()
    err = {m: {e: {} for e in RESTITUTIONS} for m in MODELS}
    for m in MODELS:
        for e in RESTITUTIONS:
            for n in STEPS:
                err[m][e][n] = stability.worst_pair_error(e, n, m)
    wall = time.perf_counter() - t0
    bounds = {}
    for m in MODELS:
        bounds[m] = {}
        for e in RESTITUTIONS:
            ok = [abs(err[m][e][n]) < stability.RESTITUTION_TOLERANCE for n in STEPS]
            first = None
            for i in range(len(STEPS)):
                if all(ok[i:]):
                    first = STEPS[i]
                    break
            bounds[m][f"{e:g}"] = first
    # figure: error over N per e, one panel per contact law
    from ifprs import plots

    plt = plots._mpl()
    fig, axes = plt.subplots(1, len(MODELS), figsize=(11, 4.2), sharey=True)
    for ax, m in zip(axes, MODELS):
        for e in RESTITUTIONS:
            ax.plot(STEPS, [max(abs(err[m][e][n]), 1e-5) for n in STEPS], "o-", ms=3, label=f"e = {e:g}")
        ax.axhspan(1e-5, 0.01, color="tab:green", alpha=0.08)
        ax.axhspan(0.01, 0.05, color="tab:orange", alpha=0.08)
        ax.axhspan(0.05, 1.0, color="tab:red", alpha=0.08)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylim(1e-5, 1.0)
        ax.set_xlabel("DEM sub-steps per collision (collision_resolution_steps)")
        ax.set_title(f"{m} contact")
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("|e measured / e set - 1|")
    axes[-1].legend(fontsize=7, ncol=2)
    fig.suptitle("Dry head-on collision of two 14 mm rocks at 1 m/s: green < 1 %, orange < 5 %, red beyond")
    fig.tight_layout()
    fig.savefig(out_fig, dpi=120)
    plt.close(fig)
    head = "| contact | e set | " + " | ".join(f"N={n}" for n in STEPS) + " | fewest accurate N |"
    lines = [head, "|---|---:|" + "---:|" * len(STEPS) + "---:|"]
    for m in MODELS:
        for e in RESTITUTIONS:
            cells = []
            for n in STEPS:
                x = err[m][e][n]
                mark = {"accurate": "", "inaccurate": " (i)", "poor": " (**p**)"}[classify(x)]
                cells.append(f"{100 * x:+.2f} %{mark}")
            b = bounds[m][f"{e:g}"]
            lines.append(f"| {m} | {e:g} | " + " | ".join(cells) + f" | {b if b is not None else 'none'} |")
    body = (
        "Command: `.venv/bin/python scripts/stability_map.py` "
        f"({3 * len(MODELS) * len(RESTITUTIONS) * len(STEPS)} collisions, {wall:.0f} s). "
        "Two 14 mm rocks (2650 kg/m^3, E = 60 MPa, Poisson 0.25) meet head-on at 1 m/s without fluid or gravity; "
        "`dem.collision_resolution_steps` = N sets the sub-step to the estimated collision time over N. Error of the measured "
        "coefficient of restitution (relative normal speed after separation over before), the largest of three initial gaps "
        "(1, 1.13, 1.27 mm: the contact starts at different points of a sub-step); (i) inaccurate, 1-5 %; (p) poor, "
        "beyond 5 %. The engine refuses N < 4 (a scene error), so no run reaches the region where a collision is "
        "missed altogether. The last column, the fewest N from which on every mapped N is accurate, is written to "
        "`python/ifprs/data/stability.json`; `ifprs info` warns when a scene's N is below it for the smallest restitution "
        "of its materials.\n\n" + "\n".join(lines) + f"\n\n![restitution error over DEM sub-steps per collision](figures/{out_fig.name})\n"
    )
    return body, bounds


DRAG_DTS = [1e-3, 3e-3, 1e-2, 2e-2, 4e-2, 8e-2]
DRAG_MODES = ["explicit", "semi_implicit"]


def drag_map(out_fig: Path) -> str:
    t0 = time.perf_counter()
    runs = {(m, dt): stability.suspension_run(dt, m) for m in DRAG_MODES for dt in DRAG_DTS}
    wall = time.perf_counter() - t0
    ref = runs[("explicit", DRAG_DTS[0])]["mean_w_m_s"]
    lines = [
        "| fluid-side drag | dt [s] | largest drag number K dt / (rho alpha) | mean particle velocity [m/s] | error against explicit at 1 ms | largest fluid speed [m/s] | outcome |",
        "|---|---:|---:|---:|---:|---:|---|",
    ]
    from ifprs import plots

    plt = plots._mpl()
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for m in DRAG_MODES:
        xs, ys = [], []
        for dt in DRAG_DTS:
            r = runs[(m, dt)]
            if r["error"]:
                outcome = "stopped: " + r["error"][:120]
                err = "-"
            else:
                e = r["mean_w_m_s"] / ref - 1.0
                err = f"{100 * e:+.2f} %"
                outcome = "accurate" if abs(e) < 0.02 else "inaccurate (> 2 %)"
                xs.append(r["drag_number"])
                ys.append(max(abs(e), 1e-5))
            dn = "-" if r["error"] else f"{r['drag_number']:.3g}"
            w = "-" if r["error"] else f"{r['mean_w_m_s']:.5f}"
            uf = "-" if r["error"] else f"{r['max_fluid_speed_m_s']:.4f}"
            lines.append(f"| {m} | {dt:g} | {dn} | {w} | {err} | {uf} | {outcome} |")
        ax.plot(xs, ys, "o-", label=m)
    ax.axvline(1.0, color="grey", ls=":", lw=1)
    ax.axhspan(1e-5, 0.02, color="tab:green", alpha=0.08)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("largest drag number K dt / (rho alpha) of the run")
    ax.set_ylabel("|mean particle velocity / reference - 1|")
    ax.set_title("Settling suspension of 2 mm beads, alpha_p 0.2, nu 1e-4 m^2/s")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out_fig, dpi=120)
    plt.close(fig)
    return (
        "Command: `.venv/bin/python scripts/stability_map.py --only drag` "
        f"({len(runs)} runs, {wall:.0f} s). Beads of 2 mm (2650 kg/m^3) at alpha_p = 0.2 on a lattice settle in a closed "
        "20 x 20 x 60 mm box of a liquid of 1000 kg/m^3 and nu = 1e-4 m^2/s (5 mm cells, trilinear kernel), 0.2 s with a "
        "fixed step; the drag number is the engine's (`drag_number` of the step report, max over cells of K dt / (rho "
        "alpha_c)). Reference: the explicit run at dt = 1 ms. `auto` (the default) is semi-implicit in the steps whose drag "
        "number exceeds 1.\n\n" + "\n".join(lines) + f"\n\n![error of the settling velocity over the drag number](figures/{out_fig.name})\n"
    )


COURANT_DTS = [1e-3, 2e-3, 4e-3, 6e-3, 8e-3, 1e-2, 1.2e-2]


def courant_map(out_fig: Path) -> str:
    t0 = time.perf_counter()
    runs = [stability.sliding_layer_run(dt) for dt in COURANT_DTS]
    wall = time.perf_counter() - t0
    ref = runs[0]["mean_speed_m_s"]
    lines = ["| dt [s] | largest Courant number | mean particle speed 0.5-1 s [m/s] | error against dt = 1 ms | rocks at 1 s | outcome |", "|---:|---:|---:|---:|---:|---|"]
    xs, ys = [], []
    for r in runs:
        if r["error"]:
            lines.append(f"| {r['dt_s']:g} | {r['courant']:.3g} (before the stop) | - | - | - | stopped: {r['error'][:160]} |")
            continue
        e = r["mean_speed_m_s"] / ref - 1.0
        xs.append(r["courant"])
        ys.append(max(abs(e), 1e-5))
        lines.append(f"| {r['dt_s']:g} | {r['courant']:.3g} | {r['mean_speed_m_s']:.4f} | {100 * e:+.2f} % | {r['particles']} | {'accurate' if abs(e) < 0.02 else 'inaccurate (> 2 %)'} |")
    from ifprs import plots

    plt = plots._mpl()
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(xs, ys, "o-")
    ax.axhspan(1e-5, 0.02, color="tab:green", alpha=0.08)
    ax.axvline(1.0, color="tab:red", ls=":", lw=1, label="engine limit (run stops)")
    ax.axvline(0.5, color="grey", ls="--", lw=1, label="fluid.courant_max default (adaptive)")
    ax.set_yscale("log")
    ax.set_xlabel("largest fluid Courant number of the run")
    ax.set_ylabel("|mean particle speed / reference - 1|")
    ax.set_title("Production-fed sliding layer, 0.6 m pipe at 60 degrees")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out_fig, dpi=120)
    plt.close(fig)
    return (
        f"Command: `.venv/bin/python scripts/stability_map.py --only courant` ({len(runs)} runs, {wall:.0f} s). "
        "The sliding layer of the continuity case (0.6 m pipe at 60 degrees fed with 14 mm rocks at 0.32 kg/s, closed tank) "
        "with fixed fluid steps (`time.adaptive = false`) to 1 s; the particle speed averaged over the rocks and the steps "
        "from 0.5 s, against the run at dt = 1 ms.\n\n" + "\n".join(lines) + f"\n\n![error over the Courant number](figures/{out_fig.name})\n"
    )


OVERLAPS = [1e-4, 3e-4, 1e-3, 3e-3, 1e-2]
MODULI = [6e7, 6e8, 6e9]


def overlap_map() -> str:
    t0 = time.perf_counter()
    e = 0.5
    lines = ["| E [Pa] | overlap / d | parting speed [m/s] | sqrt(e) x Hertz release [m/s] | ratio | `ifprs info` |", "|---:|---:|---:|---:|---:|---|"]
    for E in MODULI:
        for f in OVERLAPS:
            v = stability.overlap_release(f, e=e, youngs_modulus_pa=E)
            ref = stability.release_speed(f, e, youngs_modulus_pa=E)
            warn = "warns" if ref > stability.RELEASE_SPEED_LIMIT else "-"
            lines.append(f"| {E:.0e} | {f:g} | {v:.4g} | {ref:.4g} | {v / ref:.4f} | {warn} |")
    wall = time.perf_counter() - t0
    return (
        f"Command: `.venv/bin/python scripts/stability_map.py --only overlap` ({len(OVERLAPS) * len(MODULI)} runs, {wall:.0f} s). "
        "Two 14 mm rocks (2650 kg/m^3, Poisson 0.25, e = 0.5) placed at rest with their centres (1 - f) d apart, no fluid or "
        "gravity; the relative speed after they part against the undamped Hertz release sqrt(2 (8/15) E* sqrt(R*) (f d)^(5/2) "
        "/ m*) times sqrt(e).\n\n" + "\n".join(lines) + "\n"
    )


PACKING_RATIOS = [round(1 / 3, 4), 0.5, 0.75, 1.0, 1.5, 2.0, 2.5]
PACKING_KERNELS = [("centroid", 1.0), ("trilinear", 1.0), ("gaussian_polynomial", 0.5), ("gaussian_polynomial", 1.0), ("gaussian_exact", 1.0)]
PACKING_RECORD = ROOT / "studies" / "results" / "stability-packing.json"
PACKING_BEFORE_GUARD = ROOT / "studies" / "results" / "stability-packing-before-guard.jsonl"


def packing_runs(from_record: bool) -> list[dict]:
    if from_record:
        return json.loads(PACKING_RECORD.read_text())["runs"]
    t0 = time.perf_counter()
    runs = []
    for kernel, gamma in PACKING_KERNELS:
        for ratio in PACKING_RATIOS:
            r = stability.bed_run(ratio, kernel, gamma)
            print(json.dumps(r), flush=True)
            runs.append(r)
    PACKING_RECORD.parent.mkdir(parents=True, exist_ok=True)
    PACKING_RECORD.write_text(json.dumps({"command": "scripts/stability_map.py --only packing", "wall_s": time.perf_counter() - t0, "runs": runs}, indent=1) + "\n")
    return runs


def packing_bounds(runs: list[dict]) -> dict:
    """Per kernel at gamma 1: the largest mapped d_p / dx up to which every run was stable."""
    out = {}
    for kernel, gamma in PACKING_KERNELS:
        if gamma != 1.0:
            continue
        best = None
        for r in sorted((r for r in runs if r["kernel"] == kernel and r["gamma"] == gamma), key=lambda r: r["d_over_dx"]):
            if stability.bed_outcome(r) != "stable":
                break
            best = r["d_over_dx"]
        out[kernel] = best
    return out


def packing_map(out_fig: Path, from_record: bool) -> tuple[str, dict]:
    runs = packing_runs(from_record)
    wall = sum(r["wall_s"] for r in runs)
    lines = [
        "| kernel | gamma | d_p / dx | fluid cells | largest cell alpha_p | bed rms speed 0.4-0.6 s [m/s] | largest fluid speed at 0.6 s [m/s] | steps | outcome |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    colour = {"stable": "tab:green", "inaccurate": "tab:orange", "unstable": "tab:red"}
    from ifprs import plots

    plt = plots._mpl()
    fig, ax = plt.subplots(figsize=(8, 3.9))
    labels = []
    for row, (kernel, gamma) in enumerate(PACKING_KERNELS):
        labels.append(f"{kernel}, gamma {gamma:g}")
        for r in (r for r in runs if r["kernel"] == kernel and r["gamma"] == gamma):
            o = stability.bed_outcome(r)
            text = o if not r["error"] else "unstable: " + r["error"][:110]
            f = (lambda k, fmt: "-" if r["error"] or r[k] != r[k] else format(r[k], fmt))  # noqa: E731
            lines.append(
                f"| {kernel} | {gamma:g} | {r['d_over_dx']:g} | {r['fluid_cells'] or '-'} | {r['max_alpha_p']:.3f} | "
                f"{f('bed_rms_speed_m_s', '.4f')} | {f('max_fluid_speed_m_s', '.3f')} | {r['steps']} | {text} |"
            )
            ax.scatter(r["d_over_dx"], row, s=160, color=colour[o], edgecolor="k", zorder=3)
            ax.annotate(f"{r['max_alpha_p']:.2f}", (r["d_over_dx"], row), textcoords="offset points", xytext=(0, 10), ha="center", fontsize=7)
    for o, c in colour.items():
        ax.scatter([], [], s=60, color=c, edgecolor="k", label=o)
    ax.set_yticks(range(len(labels)), labels, fontsize=8)
    ax.set_ylim(-0.6, len(labels) - 0.3)
    ax.set_xlabel("particle diameter / cell size d_p / dx")
    ax.set_title(f"Settling into a packed bed, 5 mm rocks\n(label: largest cell alpha_p; densest packing {stability.DENSEST_PACKING:.3f})", fontsize=9)
    ax.grid(alpha=0.3)
    ax.set_xlim(0.2, 2.7)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(out_fig, dpi=120)
    plt.close(fig)
    bounds = packing_bounds(runs)
    before = ""
    if PACKING_BEFORE_GUARD.exists():
        old = [json.loads(x) for x in PACKING_BEFORE_GUARD.read_text().splitlines() if x.strip()]
        clamped = [r for r in old if r["clamped_cells"] > 0]
        if clamped:
            stopped = [r for r in clamped if r["error"]]
            dt_min = sum("dt_min_s" in r["error"] for r in stopped)
            before = (
                f"\n\nBefore the guard (engine of commit 653bb6b, `{PACKING_BEFORE_GUARD.relative_to(ROOT)}`: the first "
                f"{len(old)} runs of this map, alpha_c clamped to alpha_min and the run going on), {len(stopped)} of the "
                f"{len(clamped)} runs with clamped cells stopped later, after {min(r['steps'] for r in stopped)}-"
                f"{max(r['steps'] for r in stopped)} steps in all, {dt_min} of them with the adaptive step's "
                "'fell below time.dt_min_s' error, which names neither the cause nor the cell. The engine now stops at the "
                "first step whose spread field would need clamping, before that step changes any state, and says why "
                "(`CouplingError::PackingExceeded`)."
            )
    body = (
        f"Command: `.venv/bin/python scripts/stability_map.py --only packing` ({len(runs)} runs, {wall:.0f} s of wall time; "
        "the runs are kept in `studies/results/stability-packing.json`, and `--from-record` redraws this section from them). "
        "Rocks of 5 mm (2650 kg/m^3, E = 60 MPa, e = 0.5) placed at random at alpha_p = 0.25 in the lower 120 mm of a closed "
        "60 x 60 x 150 mm box of water settle into a bed of about 50 mm within 0.3 s; 0.6 s with the adaptive step (Courant 0.5). "
        "Exact answers: no cell of a bed is denser than the densest packing of spheres "
        f"(pi / (3 sqrt 2) = {stability.DENSEST_PACKING:.3f}), no cell needs clamping, and the bed comes to rest. "
        "*Stable*: ran through with every cell below the densest packing and none clamped; *inaccurate*: ran through, but "
        "some cell was denser or clamped; *unstable*: the run stopped (with the packing guard: at the first step, or at the "
        "building of the scene, whose spread field would need clamping; its alpha_p is the one the guard named). The "
        "largest fluid speed at the end is the settling's leftover circulation, not an instability (it decays).\n\n"
        + "\n".join(lines)
        + f"\n\n![packing stability map](figures/{out_fig.name})\n\nBoundary per kernel at gamma 1 (largest mapped d_p / dx up to which every run was stable; "
        "`ifprs info` warns above it): " + ", ".join(f"{k} {v if v is not None else 'none'}" for k, v in bounds.items()) + "." + before + "\n"
    )
    return body, bounds


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--docs", default=str(ROOT / "docs" / "stability.md"))
    ap.add_argument("--json", default=str(stability.DATA))
    ap.add_argument("--only", choices=["collision", "drag", "courant", "overlap", "packing"], action="append", default=[])
    ap.add_argument("--from-record", action="store_true", help="packing: redraw from studies/results/stability-packing.json instead of running")
    args = ap.parse_args()
    which = args.only or ["collision", "drag", "courant", "overlap", "packing"]
    docs = Path(args.docs)
    if not docs.exists():
        docs.write_text("# Stability: where methods fail\n")
    if "collision" in which:
        fig = ROOT / "docs" / "figures" / "stability_collision_steps.png"
        body, bounds = collision_map(fig)
        data = json.loads(Path(args.json).read_text()) if Path(args.json).exists() else {}
        data["collision_steps"] = bounds
        data["collision_steps_note"] = "fewest dem.collision_resolution_steps from which on the restitution error of a dry head-on collision stays below 1 % (scripts/stability_map.py)"
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(data, indent=2) + "\n")
        write_section(docs, "DEM sub-steps per collision", body)
        print(json.dumps(bounds, indent=1))
    if "drag" in which:
        fig = ROOT / "docs" / "figures" / "stability_drag_number.png"
        write_section(docs, "Fluid-side drag: explicit against semi-implicit", drag_map(fig))
    if "courant" in which:
        fig = ROOT / "docs" / "figures" / "stability_courant.png"
        write_section(docs, "Fluid Courant number", courant_map(fig))
    if "overlap" in which:
        write_section(docs, "Overlap at placement", overlap_map())
    if "packing" in which:
        fig = ROOT / "docs" / "figures" / "stability_packing.png"
        body, bounds = packing_map(fig, args.from_record)
        data = json.loads(Path(args.json).read_text()) if Path(args.json).exists() else {}
        data["packing_max_d_over_dx"] = bounds
        data["packing_mapped_max_d_over_dx"] = max(PACKING_RATIOS)
        data["packing_note"] = "per kernel at gamma 1, the largest d_p / dx of the packed-bed map up to which every run stayed below the densest sphere packing without clamped cells (scripts/stability_map.py --only packing)"
        Path(args.json).write_text(json.dumps(data, indent=2) + "\n")
        write_section(docs, "alpha_c approaching packing", body)
    print(f"wrote {docs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
