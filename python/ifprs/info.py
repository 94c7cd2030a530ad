"""``ifprs info``: what a scene resolves to and what it will cost."""

from __future__ import annotations

from typing import Any, Optional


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
    info["warnings"] = warnings
    return info


def format_info(info: dict) -> str:
    lines = [f"scene {info['scene']} ({info['scene_hash'][:12]})"]
    for k, v in info.items():
        if k in ("scene", "scene_hash", "warnings"):
            continue
        lines.append(f"  {k:28s} {v}")
    for w in info["warnings"]:
        lines.append(f"  WARNING: {w}")
    return "\n".join(lines)
