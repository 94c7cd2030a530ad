"""Where methods fail: measured stability and accuracy limits (issue 7, ``docs/stability.md``).

Each mechanism has a measurement (a small run whose answer is known), a map
over its parameters drawn by ``scripts/stability_map.py``, and the boundary
found there, kept in ``ifprs/data/stability.json`` and used by
``ifprs info`` to warn before a run crosses it.

Mechanisms so far:

- **DEM sub-steps per collision** (:func:`pair_restitution`): a dry head-on
  collision of two 14 mm rocks resolved with ``collision_resolution_steps``
  sub-steps per (estimated) collision time; the measured coefficient of
  restitution against the set one. The boundary is the fewest steps from
  which on the error stays below 1 %, per restitution and contact law
  (:func:`min_collision_steps`). The engine refuses fewer than 4 steps.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path
from typing import Optional

DATA = Path(__file__).resolve().parent / "data" / "stability.json"
RESTITUTION_TOLERANCE = 0.01


def pair_scene(e: float, steps: int, model: str = "hertz", speed_m_s: float = 1.0, gap_m: float = 1e-3, d_p: float = 0.014, youngs_modulus_pa: float = 6e7) -> dict:
    """Two rocks of ``d_p`` [m], ``2 gap_m`` apart, approaching head-on at ``speed_m_s`` [m/s] without fluid or gravity."""
    gap = gap_m
    c = 0.1
    return {
        "name": f"pair_e{e:g}_n{steps}_{model}",
        "gravity_m_s2": [0.0, 0.0, 0.0],
        "materials": [{"name": "rock", "density_kg_m3": 2650.0, "youngs_modulus_pa": youngs_modulus_pa, "restitution": e}],
        "particles": [
            {"material": "rock", "placement": "explicit", "positions_m": [c, c, c - 0.5 * d_p - gap], "diameters_m": [d_p], "velocity_m_s": [0.0, 0.0, 0.5 * speed_m_s]},
            {"material": "rock", "placement": "explicit", "positions_m": [c, c, c + 0.5 * d_p + gap], "diameters_m": [d_p], "velocity_m_s": [0.0, 0.0, -0.5 * speed_m_s]},
        ],
        "dem": {"contact_model": model, "collision_resolution_steps": int(steps), "walls": [{"shape": "box", "lower_m": [0.0, 0.0, 0.0], "upper_m": [2 * c, 2 * c, 2 * c]}]},
        "time": {"dt_s": 1e-3},
    }


GAPS_M = (1.0e-3, 1.13e-3, 1.27e-3)


def pair_restitution(e: float, steps: int, model: str = "hertz", speed_m_s: float = 1.0, gap_m: float = 1e-3) -> float:
    """Measured coefficient of restitution of :func:`pair_scene`: the relative normal
    speed after the rocks have separated over the one before (exact without fluid and
    gravity: nothing else acts on them)."""
    from .simulation import Simulation

    sim = Simulation(pair_scene(e, steps, model, speed_m_s, gap_m))
    try:
        for _ in range(1000):
            sim.step()
            p = sim.particles()
            w, z = p.column("w").to_numpy(), p.column("z").to_numpy()
            if w[1] - w[0] > 0 and z[1] - z[0] > 0.014 * 1.02:
                return float((w[1] - w[0]) / speed_m_s)
        raise RuntimeError(f"pair e={e}, steps={steps}: the rocks did not separate")
    finally:
        sim.close()


@lru_cache(maxsize=1)
def boundaries() -> dict:
    """The boundaries found by ``scripts/stability_map.py`` (``ifprs/data/stability.json``)."""
    return json.loads(DATA.read_text()) if DATA.exists() else {}


def worst_pair_error(e: float, steps: int, model: str = "hertz") -> float:
    """The largest relative restitution error of :func:`pair_restitution` over the
    initial gaps ``GAPS_M`` (they put the contact's start at different points of a
    sub-step, which moves the error by up to a few per cent at few steps)."""
    errs = [pair_restitution(e, steps, model, gap_m=g) / e - 1.0 for g in GAPS_M]
    return max(errs, key=abs)


def min_collision_steps(e: float, model: str = "hertz") -> Optional[int]:
    """Fewest DEM sub-steps per collision from which on the restitution error stayed
    below 1 % in the map, for restitution ``e`` and the contact law: the larger of
    the two mapped restitutions around ``e`` (the nearest one outside the mapped
    range). None if not mapped, or if no mapped N was accurate."""
    table = boundaries().get("collision_steps", {}).get(model)
    if not table:
        return None
    mapped = sorted((float(k), v) for k, v in table.items())
    lo = [v for k, v in mapped if k <= e + 1e-12]
    hi = [v for k, v in mapped if k >= e - 1e-12]
    near = (lo[-1:] + hi[:1]) or [mapped[0][1]]
    if any(n is None for n in near):
        return None
    return int(max(near))


__all__ = ["pair_scene", "pair_restitution", "worst_pair_error", "boundaries", "min_collision_steps", "RESTITUTION_TOLERANCE", "GAPS_M"]
