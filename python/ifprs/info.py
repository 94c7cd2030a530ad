"""``ifprs info``: what a scene resolves to and what it will cost."""

from __future__ import annotations

import re
from typing import Any, Iterator, Optional


def _units() -> dict:
    """Unit of every scene key path (list indices as ``[]``, variants merged)."""
    from .schema import walk
    from .scene_schema import SCENE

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
    from . import stability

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


def overlap_warnings(scene: Any, max_particles: int = 5000) -> list[str]:
    """Explicitly placed particles whose largest mutual overlap would throw them
    apart faster than ``stability.RELEASE_SPEED_LIMIT`` when released
    (``stability.release_speed``, docs/stability.md). Random and lattice
    placements have no overlap; more than ``max_particles`` explicit ones are
    not checked (said so)."""
    import numpy as np

    from . import stability

    mats = {m["name"]: m for m in scene["materials"]}
    pos, dia, mat = [], [], []
    for g in scene["particles"]:
        if g.get("placement") != "explicit":
            continue
        p = np.asarray(g["positions_m"], float).reshape(-1, 3)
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


def scene_info(scene: Any, threads: Optional[int] = None) -> dict:
    """Builds the scene (without running it) and reports its resolved numbers and warnings."""
    from .simulation import Simulation

    sim = Simulation(scene, threads=threads)
    info = dict(sim.info())
    info["scene"] = scene["name"]
    info["scene_hash"] = scene.hash()
    warnings = []
    f = scene["fluid"]
    cells = info.get("cells", 0)
    n = info["particles"]
    # memory: ~40 doubles per cell (faces, scratch, multigrid) and ~60 per particle
    info["predicted_memory_mb"] = (cells * 40 * 8 + n * 60 * 8) / 1e6
    if f is not None:
        ratio = info.get("gamma_dp_over_dx_min", float("inf"))
        thr = info.get("gamma_ratio_threshold", 0.5)
        if ratio < thr and scene["coupling"]["kernel"].startswith("gaussian"):
            warnings.append(
                f"gamma d_p / dx = {ratio:.3g} is below {thr}: the kernel covers too few cells and the settling velocity error exceeds 2%; raise coupling.gamma to at least {thr / ratio * scene['coupling']['gamma']:.3g} or refine the grid"
            )
    warnings += collision_warnings(scene)
    warnings += overlap_warnings(scene)
    info["warnings"] = warnings
    rows = resolved_parameters(scene)
    info["parameters"] = {p: v for p, v, _ in rows}
    info["parameter_units"] = {p: u for p, _, u in rows}
    return info


def format_info(info: dict) -> str:
    lines = [f"scene {info['scene']} ({info['scene_hash'][:12]})"]
    for k, v in info.items():
        if k in ("scene", "scene_hash", "warnings", "parameters", "parameter_units"):
            continue
        lines.append(f"  {k:28s} {v}")
    for w in info["warnings"]:
        lines.append(f"  WARNING: {w}")
    params = info.get("parameters", {})
    if params:
        units = info.get("parameter_units", {})
        lines.append("resolved parameters (key path, value, unit)")
        for k, v in params.items():
            u = units.get(k, "")
            lines.append(f"  {k:48s} {v}{' ' + u if u else ''}")
    return "\n".join(lines)
