"""``ifprs info``: what a scene resolves to and what it will cost."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any, Iterator, Optional

from . import stability
from .errors import SceneError
from .scene import Scene, diameter_range
from .scene_schema import SCENE
from .schema import walk
from .simulation import Simulation


def _units() -> dict:
    """Unit of every scene key path (list indices as ``[]``, variants merged)."""

    out: dict = {}
    for path, param in walk(SCENE):
        out.setdefault(re.sub(r"\([^)]*\)", "", path), param.unit)
    return out


def _flatten(v: Any, path: str = "") -> Iterator[tuple[str, Any]]:
    if isinstance(v, dict):
        for k, x in v.items():
            yield from _flatten(x, f"{path}.{k}" if path else k)
    elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
        for i, x in enumerate(v):
            yield from _flatten(x, f"{path}[{i}]")
    else:
        yield path, v


def resolved_parameters(scene: Any) -> list[tuple[str, Any, str]]:
    """(key path, resolved value, unit) of every parameter the scene sets or defaults;
    long lists (explicit positions) are summarised by their length."""
    units = _units()
    rows = []
    for path, v in _flatten(scene.to_dict()):
        if v is None:
            continue
        if isinstance(v, list) and len(v) > 6:
            v = f"<{len(v)} values>"
        rows.append((path, v, units.get(re.sub(r"\[\d+\]", "[]", path), "")))
    return rows


def collision_warnings(scene: Any) -> list[str]:
    """DEM sub-steps per collision below the accuracy boundary of ``docs/stability.md``
    (``ifprs.stability.min_collision_steps``) for the least elastic material."""

    dem = scene["dem"]
    n, model = int(dem["collision_resolution_steps"]), dem["contact_model"]
    out = []
    mats = [m for m in scene["materials"] if m.get("restitution") is not None]
    if not mats:
        return out
    m = min(mats, key=lambda m: m["restitution"])
    need = stability.min_collision_steps(m["restitution"], model)
    if need is not None and n < need:
        out.append(
            f"dem.collision_resolution_steps = {n} is below {need}, the fewest sub-steps per collision that keep the restitution "
            f"error of a {model} contact with e = {m['restitution']:g} (material '{m['name']}') below 1 % (docs/stability.md); "
            f"set dem.collision_resolution_steps to at least {need}"
        )
    elif need is None and stability.boundaries():
        out.append(
            f"dem.collision_resolution_steps = {n}: no mapped step count kept the restitution error of a {model} contact with "
            f"e = {m['restitution']:g} below 1 % (docs/stability.md); check the collisions of this scene"
        )
    return out


# |g| beyond which a scene is unlikely to mean it [m/s^2] (10 g: a centrifuge model would say so)
GRAVITY_WARN_M_S2 = 10 * 9.81
# snapshots of one `ifprs run` beyond which the output is unlikely to be meant
SNAPSHOTS_WARN = 10_000


def oddity_warnings(scene: Any) -> list[str]:
    """Values that validate but are unlikely to be meant: gravity above 10 g, or an output
    interval that writes more than SNAPSHOTS_WARN snapshots (or more than one per step)."""
    out = []
    g = math.sqrt(sum(x * x for x in scene["gravity_m_s2"]))
    if g > GRAVITY_WARN_M_S2:
        out.append(f"gravity_m_s2 has magnitude {g:.3g} m/s^2, {g / 9.81:.3g} g: above {GRAVITY_WARN_M_S2 / 9.81:.0f} g (earth: 9.81; check the units)")
    every, end, dt = scene["output"]["every_s"], scene["time"]["end_s"], scene["time"]["dt_s"]
    snaps = end / every
    if snaps > SNAPSHOTS_WARN:
        out.append(
            f"output.every_s = {every:.3g} s writes about {snaps:.3g} snapshots over time.end_s = {end:.3g} s (more than {SNAPSHOTS_WARN}): "
            f"raise output.every_s to at least {end / SNAPSHOTS_WARN:.3g} s"
        )
    elif every < dt:
        out.append(f"output.every_s = {every:.3g} s is below the step time.dt_s = {dt:.3g} s: snapshots come once per step at most (every step)")
    return out


def largest_diameter(dist: Any) -> float:
    """The largest diameter [m] a resolved size distribution can draw (:func:`ifprs.scene.diameter_range`)."""

    return diameter_range(dist)[1]


def overlap_warnings(scene: Any, max_particles: int = 5000) -> list[str]:
    """Explicitly placed particles whose largest mutual overlap would throw them
    apart faster than ``stability.RELEASE_SPEED_LIMIT`` when released
    (``stability.release_speed``, docs/stability.md). Random and lattice
    placements have no overlap; more than ``max_particles`` explicit ones are
    not checked (said so)."""
    import numpy as np


    mats = {m["name"]: m for m in scene["materials"]}
    pos, dia, mat = [], [], []
    for g in scene["particles"]:
        if g.get("placement") != "explicit":
            continue
        p = np.asarray(g["positions_m"], float).reshape(-1, 3)
        if g.get("diameters_m") is None:
            # sizes drawn from the group's distribution: check with the largest it can draw
            d = np.full(len(p), largest_diameter(g["diameter"]))
        else:
            d = np.asarray(g["diameters_m"], float)
            d = np.full(len(p), d[0]) if d.size == 1 else d
        pos.append(p)
        dia.append(d)
        mat += [g["material"]] * len(p)
    if not pos:
        return []
    p, d = np.vstack(pos), np.concatenate(dia)
    if len(p) > max_particles:
        return [f"{len(p)} explicitly placed particles: their overlaps were not checked (more than {max_particles})"]
    worst = (0.0, -1, -1)
    for i in range(len(p) - 1):
        dist = np.linalg.norm(p[i + 1 :] - p[i], axis=1)
        ov = (0.5 * (d[i] + d[i + 1 :]) - dist) / np.minimum(d[i], d[i + 1 :])
        j = int(np.argmax(ov))
        if ov[j] > worst[0]:
            worst = (float(ov[j]), i, i + 1 + j)
    f, i, j = worst
    if f <= 0.0:
        return []
    m = mats[mat[i]]
    v = stability.release_speed(f, m["restitution"], d_p=float(min(d[i], d[j])), rho_p=m["density_kg_m3"], youngs_modulus_pa=m["youngs_modulus_pa"], poisson=m["poisson_ratio"])
    if v <= stability.RELEASE_SPEED_LIMIT:
        return []
    return [
        f"explicit particles {i} and {j} overlap by {f:.3g} of the smaller diameter: released at rest they part at {v:.3g} m/s "
        f"(Hertz energy of the overlap, docs/stability.md), above {stability.RELEASE_SPEED_LIMIT} m/s; move them apart, "
        "or start from a bed that rests under its weight (its overlaps are balanced)"
    ]


PARETO = Path(__file__).resolve().parent / "data" / "pareto.json"

# Where each transferable setting of scripts/speed_accuracy.py lives in a scene:
# (description, values in the scene).
_SETTINGS = {
    "kernel": ("coupling.kernel", lambda s: [s["coupling"]["kernel"]] if s.get("coupling") else []),
    "youngs_modulus_pa": ("materials[].youngs_modulus_pa", lambda s: [m["youngs_modulus_pa"] for m in s["materials"] if m.get("youngs_modulus_pa") is not None]),
    "collision_steps": ("dem.collision_resolution_steps", lambda s: [s["dem"]["collision_resolution_steps"]]),
    "pressure_tolerance": ("fluid.pressure_tolerance", lambda s: [s["fluid"]["pressure_tolerance"]] if s.get("fluid") else []),
}


def pareto_rules() -> dict:
    """The settings ``scripts/speed_accuracy.py`` found dominated (``ifprs/data/pareto.json``)."""
    return json.loads(PARETO.read_text()) if PARETO.exists() else {"dominated": [], "measured": []}


def _matches(value: Any, dominated: Any, suggested: Any) -> bool:
    """Whether a scene's ``value`` sits where a dominated setting did: the same choice,
    or a number at least as far from the suggested one."""
    if isinstance(dominated, str) or isinstance(value, str):
        return value == dominated
    return value >= dominated if dominated > suggested else value <= dominated


# a family's findings apply to scenes whose d_p / dx is within this factor of its own
DP_OVER_DX_FACTOR = 1.5


def _near(rule: dict, dp_over_dx: Optional[float]) -> bool:
    if dp_over_dx is None or "dp_over_dx" not in rule:
        return True
    return abs(math.log(dp_over_dx / rule["dp_over_dx"])) <= math.log(DP_OVER_DX_FACTOR)


def _stable_suggestion(scene: Any, key: str, suggested: Any) -> bool:
    """A suggestion must not cross a stability boundary of docs/stability.md (fewer
    sub-steps per collision than the restitution needs)."""
    if key != "collision_steps":
        return True

    for m in scene["materials"]:
        if m.get("restitution") is None:
            continue
        need = stability.min_collision_steps(m["restitution"], scene["dem"]["contact_model"])
        if need is None or suggested < need:
            return False
    return True


def _largest_dp_over_dx(sim: Any, info: dict) -> Optional[float]:
    """Largest particle diameter over the smallest cell width (None without a fluid);
    from the placed particles, or from the kernel ratio when none is placed yet."""
    dx = info.get("min_spacing_m")
    if not dx:
        return None
    d = sim.particles().column("diameter").to_numpy()
    if d.size:
        return float(d.max()) / dx
    ratio, gamma = info.get("gamma_dp_over_dx_min"), (sim.scene.get("coupling") or {}).get("gamma")
    return ratio / gamma if ratio and gamma else None


def packing_warnings(scene: Any, dp_over_dx: Optional[float]) -> list[str]:
    """A warning when the scene's kernel spreads particles of ``dp_over_dx`` (largest
    diameter over smallest cell) past the largest ratio at which it kept a packed bed
    below the densest sphere packing without clamped cells (``stability.max_bed_ratio``,
    docs/stability.md "alpha_c approaching packing")."""

    coupling = scene.get("coupling") or {}
    kernel = coupling.get("kernel", "gaussian_polynomial")
    data = stability.boundaries()
    table = data.get("packing_max_d_over_dx", {})
    mapped_at_gamma_1 = float(coupling.get("gamma", 1.0)) == 1.0 or not kernel.startswith("gaussian")
    if dp_over_dx is None or kernel not in table or not mapped_at_gamma_1:
        return []
    bound = stability.max_bed_ratio(kernel)
    if bound is not None and dp_over_dx <= bound * (1.0 + 1e-9):
        return []
    mapped = data.get("packing_mapped_max_d_over_dx")
    if bound is not None and mapped is not None and bound >= mapped:
        return []  # stable at every mapped ratio: nothing measured against it beyond
    where = f"only up to d_p / dx = {bound:g}" if bound is not None else "at no mapped d_p / dx"
    best = max(((k, v) for k, v in table.items() if v is not None), key=lambda kv: kv[1], default=None)
    remedy = f"use coupling.kernel = {best[0]!r} (stable there up to d_p / dx = {best[1]:g})" if best and best[0] != kernel else "use a Gaussian kernel"
    if bound is not None:
        remedy += f", or cells of at least d_p / {bound:g}"
    return [
        f"coupling.kernel = {kernel!r} at d_p / dx = {dp_over_dx:.3g}: in the packed-bed map it kept every cell below the densest "
        f"sphere packing ({stability.DENSEST_PACKING:.3f}) without clamped cells {where} (docs/stability.md, 'alpha_c approaching packing'); "
        f"where rocks pile up (a bed, a sliding layer) cells get denser than any packing, and a cell that needs clamping stops the run: {remedy}"
    ]


def front_warnings(scene: Any, rules: Optional[dict] = None, dp_over_dx: Optional[float] = None) -> list[str]:
    """Settings of the scene that the speed-against-accuracy study found dominated (a
    cheaper setting gave the same accuracy, docs/speed-vs-accuracy.md) in every family
    of a similar ``dp_over_dx`` (within ``DP_OVER_DX_FACTOR``; any family when None)
    that measured the pair, and whose cheaper setting crosses no stability boundary.
    Each warning names the cheaper setting and the measurement."""
    rules = pareto_rules() if rules is None else rules
    dominated = [d for d in rules.get("dominated", []) if _near(d, dp_over_dx) and _stable_suggestion(scene, d["setting"], d["suggested"])]
    measured_all = [m for m in rules.get("measured", []) if _near(m, dp_over_dx)]
    out = []
    for key, (where, values) in _SETTINGS.items():
        for v in sorted(set(values(scene)), key=str):
            hits = [d for d in dominated if d["setting"] == key and _matches(v, d["value"], d["suggested"])]
            for sug in sorted({str(d["suggested"]) for d in hits}):
                hs = [d for d in hits if str(d["suggested"]) == sug]
                pair = sorted(map(str, (hs[0]["value"], hs[0]["suggested"])))
                measured = {m["family"] for m in measured_all if m["setting"] == key and sorted(map(str, m["values"])) == pair}
                if not {d["family"] for d in hs} >= measured:
                    continue  # the pair was measured somewhere without the saving: no advice
                what = "; ".join(f"{d['family']}: {d['cost_ratio']:.2g}x the cost of {d['suggested']!r}, error {d['error_pct']:+.2f} % against {d['suggested_error_pct']:+.2f} %" for d in hs)
                out.append(f"{where} = {v!r} sits off the speed-accuracy front ({what}; docs/speed-vs-accuracy.md): {where} = {hs[0]['suggested']!r} gave the same accuracy for less")
                break
    return out


def scene_info(scene: Any, threads: Optional[int] = None, probe_s: float = 0.0) -> dict:
    """Builds the scene (without running it) and reports its resolved numbers and warnings;
    with ``probe_s`` > 0 it also runs the scene that long and reports its force budget
    (:func:`probe_budget`) and the forces it could switch off."""
    import math


    if not (isinstance(probe_s, (int, float)) and math.isfinite(probe_s) and probe_s >= 0.0):
        raise SceneError(f"probe_s = {probe_s!r}: the probe run must be a finite time >= 0 s (0: no probe)")


    scene = scene if isinstance(scene, Scene) else Scene(scene)
    sim = Simulation(scene, threads=threads)
    info = dict(sim.info())
    info["scene"] = scene["name"]
    info["scene_hash"] = scene.hash()
    warnings = []
    f = scene["fluid"]
    cells = info.get("cells", 0)
    n = info["particles"]
    # memory: the engine's estimate (ifprs_engine::build::predicted_memory_bytes, ~1 kB per
    # fluid cell, measured); a DEM-only scene holds particles only
    info["predicted_memory_mb"] = info.get("predicted_memory_mb", n * 2000 / 1e6)
    if f is not None:
        ratio = info.get("gamma_dp_over_dx_min", float("inf"))
        thr = info.get("gamma_ratio_threshold", 0.5)
        if ratio < thr and scene["coupling"]["kernel"].startswith("gaussian"):
            warnings.append(
                f"gamma d_p / dx = {ratio:.3g} is below {thr}: the kernel covers too few cells and the settling velocity error exceeds 2%; raise coupling.gamma to at least {thr / ratio * scene['coupling']['gamma']:.3g} or refine the grid"
            )
    warnings += collision_warnings(scene)
    warnings += overlap_warnings(scene)
    warnings += packing_warnings(scene, _largest_dp_over_dx(sim, info))
    warnings += oddity_warnings(scene)
    ratio = info.get("gamma_dp_over_dx_min")
    gamma = (scene.get("coupling") or {}).get("gamma")
    warnings += front_warnings(scene, dp_over_dx=ratio / gamma if ratio and gamma else None)
    info["warnings"] = warnings
    rows = resolved_parameters(scene)
    info["parameters"] = {p: v for p, v, _ in rows}
    info["parameter_units"] = {p: u for p, _, u in rows}
    if probe_s > 0 and f is not None:
        info["force_budget"] = probe_budget(scene, probe_s, threads=threads)
        info["notes"] = budget_notes(info["force_budget"], scene, probe_s)
    return info


# A fluid-force term is negligible for a scene when, on 99 % of the particle
# snapshots of a probe run, it is below this fraction of the particle's largest
# fluid-force term (docs/speed-vs-accuracy.md, "Model no more than a scene needs").
BUDGET_FRACTION = 0.01
FORCE_TERMS = ("buoyancy", "pressure_viscous", "added_mass", "drag", "lateral")
# What switching a negligible term off sets in the scene (``prune``). Drag is
# the coupling itself and is never switched off. The lateral term is the explicit
# lateral force: the lifts (Magnus, Saffman, the shape lift) and vortex shedding;
# the models that act through the drag (shape and wall drag factors, the dispersion
# of the seen velocity) and the rotational drag torque are not part of it. Auto-off
# keeps the lateral term even when it is negligible by this measure (``_LATERAL_KEPT``).
_PRUNE = {
    "buoyancy": {"buoyancy": False},
    "pressure_viscous": {"fluid_stress": "off"},
    "added_mass": {"added_mass": False},
}
_LATERAL_OFF = {"magnus": False, "saffman": False, "vortex_shedding": False}
# Why: a lateral force acts across the flow, where little else acts, so a small one
# still moves the rocks across the pipe. Measured in the lateral study (docs/results.md,
# "Lateral study: reading"): the Saffman lift, 0.7 % of the largest force on the 99th
# percentile, moved the vertical pipe's off-wall fraction by -0.17 and -0.26 (seeds 1
# and 2) against +0.03 between two seeds of the baseline.
_LATERAL_KEPT = (
    "a lateral force acts across the flow, where little else acts: in the lateral study the Saffman lift, at 0.7 % of the "
    "largest force, moved the vertical pipe's off-wall fraction by -0.17 and -0.26 in two seeds (docs/results.md, 'Lateral "
    "study: reading'); switch it off by hand where the spread across the pipe does not matter"
)


def _switch_text(sets: dict) -> str:
    return ", ".join(f"forces.{k} = {v!r}".replace("False", "false").replace("'", '"') for k, v in sets.items())


# the scene switch of each term (forces.<key>), as advice
_TERM_SWITCH = {t: _switch_text(sets) for t, sets in _PRUNE.items()} | {
    "drag": "forces.drag = false",
    "lateral": _switch_text(_LATERAL_OFF) + " (and forces.shape_lift_max = 0 with the shape model)",
}


def force_budget(snapshots: Any) -> dict:
    """The force budget of particle snapshots taken with ``forces=True``
    (``force_<term>`` columns, ``ifprs_coupling::step::CoupledSystem::force_terms``):
    per term, the share of each particle's largest fluid-force term, as its median,
    99th percentile and maximum over every particle of every snapshot, and whether it
    is negligible (99th percentile below ``BUDGET_FRACTION``)."""
    import numpy as np

    tables = [snapshots] if hasattr(snapshots, "column") else list(snapshots)
    cols = {t: [] for t in FORCE_TERMS}
    for tab in tables:
        if tab.num_rows == 0:
            continue
        missing = [f"force_{t}" for t in FORCE_TERMS if f"force_{t}" not in tab.schema.names]
        if missing:

            raise SceneError(f"force_budget: the snapshot has no column {missing[0]}; take the snapshots with particles(forces=True) of a scene with a fluid")
        for t in FORCE_TERMS:
            cols[t].append(tab.column(f"force_{t}").to_numpy())
    if not cols["drag"]:
        return {}
    mags = {t: np.concatenate(cols[t]) for t in FORCE_TERMS}
    largest = np.max(np.vstack([mags[t] for t in FORCE_TERMS]), axis=0)
    ok = largest > 0
    out = {}
    for t in FORCE_TERMS:
        share = mags[t][ok] / largest[ok]
        p99 = float(np.quantile(share, 0.99)) if share.size else 0.0
        out[t] = {
            "median_share": float(np.median(share)) if share.size else 0.0,
            "p99_share": p99,
            "max_share": float(share.max()) if share.size else 0.0,
            "negligible": p99 < BUDGET_FRACTION,
            "samples": int(share.size),
        }
    return out


def probe_budget(scene: Any, probe_s: float, every_steps: int = 5, threads: Optional[int] = None) -> dict:
    """Runs the scene for ``probe_s`` simulated seconds and returns its force budget
    (:func:`force_budget`) over snapshots every ``every_steps`` steps. The probe sees only
    the start of the run: a force negligible there may matter later (say so)."""

    sim = Simulation(scene, threads=threads)
    snaps = []
    sim.run(until=sim.time + probe_s, progress=False, callbacks=[lambda s: snaps.append(s.particles(forces=True))], every=every_steps)
    return force_budget(snaps)


_AUTO_OFF_SAYS = {"drag": "", "lateral": "; `ifprs run --auto-off` keeps it: " + _LATERAL_KEPT}


def budget_notes(budget: dict, scene: Any, probe_s: float) -> list[str]:
    """What the budget says a scene could switch off: the terms switched on in the
    scene but negligible over the probe."""
    out = []
    for t, b in budget.items():
        if not b["negligible"] or b["max_share"] == 0.0:
            continue
        out.append(
            f"the {t.replace('_', ' ')} force stayed below {BUDGET_FRACTION:.0%} of each particle's largest fluid force on 99 % of "
            f"the particle snapshots of the first {probe_s:g} s (at most {b['max_share']:.2%}); {_TERM_SWITCH[t]} would model no more "
            f"than this scene needs (check over the whole run: the probe sees only its start){_AUTO_OFF_SAYS.get(t, f'; `ifprs run --auto-off {probe_s:g}` switches it off')}"
        )
    return out


def prune(scene: Any, probe_s: float, threads: Optional[int] = None, budget: Optional[dict] = None) -> tuple[Any, list[str]]:
    """Model no more than a scene needs: runs :func:`probe_budget` for ``probe_s``
    simulated seconds from the scene's initial state and returns the scene with every
    fluid-force term switched off whose share stayed below ``BUDGET_FRACTION`` of each
    particle's largest fluid force on 99 % of the probe's particle snapshots, with one
    note per term switched off (what, why, and the switch). Drag is never switched off,
    and neither is the lateral force (the lifts and shedding), which gets a note saying
    why when it is negligible by this measure (``_LATERAL_KEPT``). The probe sees
    only the start of the run: a term negligible there may matter later, so choose a
    probe that covers the run's regimes (docs/speed-vs-accuracy.md, "Model no more than
    a scene needs"). ``budget``: the probe's budget when it was already taken
    (:func:`probe_budget` of the same scene and ``probe_s``)."""
    import math


    if not (isinstance(probe_s, (int, float)) and math.isfinite(probe_s) and probe_s > 0.0):
        raise SceneError(f"auto_off = {probe_s!r}: the probe must be a finite time > 0 s")
    scene = scene if isinstance(scene, Scene) else Scene(scene)
    if scene["fluid"] is None:
        return scene, []
    budget = probe_budget(scene, probe_s, threads=threads) if budget is None else budget
    d = scene.to_dict()
    notes = []
    for term, sets in _PRUNE.items():
        b = budget.get(term)
        if b is None or not b["negligible"]:
            continue  # measured as needed
        changes = {k: v for k, v in sets.items() if d["forces"].get(k) != v}
        if not changes:
            continue  # already off
        d["forces"].update(changes)
        what = _switch_text(changes)
        notes.append(
            f"switched off the {term.replace('_', ' ')} force ({what}): below {BUDGET_FRACTION:.0%} of each particle's largest fluid "
            f"force on 99 % of {b['samples']} particle snapshots over a {probe_s:g} s probe (99th percentile {b['p99_share']:.2%}, "
            f"largest {b['max_share']:.2%})"
        )
    b = budget.get("lateral")
    lifts = [k for k in _LATERAL_OFF if d["forces"].get(k)] + (["shape lift"] if d["forces"].get("shape") and d["forces"].get("shape_lift_max", 0) > 0 else [])
    if b is not None and b["negligible"] and lifts:
        notes.append(f"kept the lateral force ({', '.join(lifts)}) although it stayed below {BUDGET_FRACTION:.0%} (99th percentile {b['p99_share']:.2%}): " + _LATERAL_KEPT)
    return Scene(d), notes


def format_budget(budget: dict) -> str:
    lines = ["force budget (share of each particle's largest fluid-force term over the probe)", f"  {'term':18s} {'median':>8s} {'99 %':>8s} {'max':>8s}"]
    for t, b in budget.items():
        lines.append(f"  {t:18s} {b['median_share']:8.2%} {b['p99_share']:8.2%} {b['max_share']:8.2%}{'  negligible' if b['negligible'] and b['max_share'] > 0 else ''}")
    return "\n".join(lines)


def format_info(info: dict) -> str:
    lines = [f"scene {info['scene']} ({info['scene_hash'][:12]})"]
    for k, v in info.items():
        if k in ("scene", "scene_hash", "warnings", "parameters", "parameter_units", "force_budget", "notes"):
            continue
        lines.append(f"  {k:28s} {v}")
    for w in info["warnings"]:
        lines.append(f"  WARNING: {w}")
    if info.get("force_budget"):
        lines.append(format_budget(info["force_budget"]))
    for n in info.get("notes", []):
        lines.append(f"  NOTE: {n}")
    params = info.get("parameters", {})
    if params:
        units = info.get("parameter_units", {})
        lines.append("resolved parameters (key path, value, unit)")
        for k, v in params.items():
            u = units.get(k, "")
            lines.append(f"  {k:48s} {v}{' ' + u if u else ''}")
    return "\n".join(lines)
