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
- **fluid-side drag, explicit against semi-implicit** (:func:`suspension_run`):
  a settling suspension of 2 mm beads in a viscous liquid, whose drag number
  ``K dt / (rho alpha)`` (reported every step as ``drag_number``) the step
  length moves through 1, with the reaction of the drag on the fluid explicit
  or semi-implicit.
- **fluid Courant number** (:func:`sliding_layer_run`): the production-fed
  sliding layer of the continuity case (a 0.6 m pipe at 60 degrees, 0.32 kg/s)
  with fixed steps whose largest Courant number spans 0.1 to past the engine's
  limit of 1; the time-averaged particle speed against the smallest step.
- **overlap at placement** (:func:`overlap_release`): two rocks placed at rest
  overlapping by a fraction of their diameter fly apart with the elastic
  energy of the overlap; the speed against the Hertz energy
  ``(8/15) E* sqrt(R*) delta^(5/2)`` (:func:`hertz_release_speed`); the
  damped contact keeps the fraction ``e`` of it, so the rocks part at
  ``sqrt(e)`` times the undamped speed (:func:`release_speed`; measured to
  0.5 %). The engine refuses overlaps above 1 % of the smaller diameter;
  ``ifprs info`` warns when an explicit placement's largest overlap would
  throw rocks apart faster than ``RELEASE_SPEED_LIMIT``.
- **alpha_c approaching packing** (:func:`bed_run`): 5 mm rocks settle from a
  suspension into a packed bed in a closed box of water, for a range of
  particle-to-cell size ratios d_p / dx and each kernel; the largest cell
  particle fraction alpha_p of the spread field against the densest packing
  of spheres (``DENSEST_PACKING``), the cells where alpha_c had to be
  clamped, whether the bed comes to rest, and whether the run went through.
  The boundary is, per kernel, the largest mapped d_p / dx whose run stayed
  below the densest packing (:func:`max_bed_ratio`).
"""

from __future__ import annotations

import json
import math
import re
from functools import lru_cache
from pathlib import Path
from typing import Optional

from .analysis import speed
from .simulation import Simulation
from .verify import cases

DATA = Path(__file__).resolve().parent / "data" / "stability.json"
RESTITUTION_TOLERANCE = 0.01


def _max_fluid_speed(sim) -> float:
    """Largest fluid speed |u_f| of any cell of ``sim`` [m/s]."""

    return float(speed(sim.fields()).max())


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


def suspension_scene(dt_s: float, fluid_side_drag: str, phi: float = 0.2, d_p: float = 0.002, nu_m2_s: float = 1e-4) -> dict:
    """Beads of ``d_p`` [m] (2650 kg/m^3) at volume fraction ``phi`` on a lattice in a closed
    20 x 20 x 60 mm box of a liquid of 1000 kg/m^3 and ``nu_m2_s``, 5 mm cells, fixed step ``dt_s``."""
    w, h = 0.02, 0.06
    box = {"lower_m": [0.0, 0.0, 0.0], "upper_m": [w, w, h]}
    return {
        "name": f"suspension_dt{dt_s:g}_{fluid_side_drag}",
        "seed": 2,
        "materials": [{"name": "bead", "density_kg_m3": 2650.0, "youngs_modulus_pa": 6e7, "restitution": 0.5}],
        "particles": [{"material": "bead", "placement": "lattice", "volume_fraction": phi, "region": {"shape": "box", **box}, "diameter": {"kind": "constant", "diameter_m": d_p}}],
        "fluid": {"density_kg_m3": 1000.0, "kinematic_viscosity_m2_s": nu_m2_s, "grid": {**box, "spacing_m": 0.005}},
        "dem": {"walls": [{"shape": "box", **box}]},
        "coupling": {"kernel": "trilinear", "fluid_side_drag": fluid_side_drag},
        "time": {"dt_s": dt_s, "adaptive": False},
    }


def suspension_run(dt_s: float, fluid_side_drag: str, until_s: float = 0.2) -> dict:
    """Runs :func:`suspension_scene` to ``until_s``: the largest drag number of the run,
    the mean particle velocity along gravity and the largest fluid speed at the end
    [m/s], and the error that stopped it (None if it ran through)."""
    import numpy as np


    sim = Simulation(suspension_scene(dt_s, fluid_side_drag))
    out = {"dt_s": dt_s, "fluid_side_drag": fluid_side_drag, "drag_number": 0.0, "error": None}
    try:
        while sim.time < until_s - 1e-12:
            sim.step()
            out["drag_number"] = max(out["drag_number"], sim.last_report["drag_number"])
        out["mean_w_m_s"] = float(np.mean(sim.particles().column("w").to_numpy()))
        out["max_fluid_speed_m_s"] = _max_fluid_speed(sim)
    except Exception as e:  # noqa: BLE001 - a run the engine stops is a point of the map
        out["error"] = f"{type(e).__name__}: {e}"
        out["mean_w_m_s"] = out["max_fluid_speed_m_s"] = float("nan")
    finally:
        sim.close()
    return out


def sliding_layer_run(dt_s: float, until_s: float = 1.0, average_from_s: float = 0.5) -> dict:
    """The sliding layer of ``verify.cases.sliding_layer_scene`` with a fixed step
    ``dt_s``: the largest Courant number of the run, the particle speed averaged over
    the particles and the steps from ``average_from_s``, the particle count at the
    end, and the error that stopped it (None if it ran through)."""
    import numpy as np


    sc = cases.sliding_layer_scene()
    sc["time"]["dt_s"] = dt_s
    sc["time"]["adaptive"] = False
    sim = Simulation(sc)
    out = {"dt_s": dt_s, "courant": 0.0, "error": None, "mean_speed_m_s": float("nan"), "particles": 0}
    speeds = []
    try:
        while sim.time < until_s - 1e-12:
            sim.step()
            out["courant"] = max(out["courant"], sim.last_report["courant"])
            if sim.time >= average_from_s:
                p = sim.particles()
                if p.num_rows:
                    speeds.append(float(np.mean(speed(p))))
        out["mean_speed_m_s"] = float(np.mean(speeds)) if speeds else float("nan")
        out["particles"] = sim.particles().num_rows
    except Exception as e:  # noqa: BLE001 - a run the engine stops is a point of the map
        out["error"] = f"{type(e).__name__}: {e}"
    finally:
        sim.close()
    return out


def hertz_release_speed(overlap_fraction: float, d_p: float = 0.014, rho_p: float = 2650.0, youngs_modulus_pa: float = 6e7, poisson: float = 0.25) -> float:
    """Relative speed [m/s] two equal spheres reach when an overlap ``overlap_fraction d_p``
    is released without damping: the Hertz energy (8/15) E* sqrt(R*) delta^(5/2) turned into
    the kinetic energy m* v^2 / 2 (E* = E / (2 (1 - nu^2)), R* = d_p / 4, m* = m_p / 2)."""
    e_star = youngs_modulus_pa / (2.0 * (1.0 - poisson**2))
    r_star = 0.25 * d_p
    m_star = 0.5 * rho_p * math.pi / 6.0 * d_p**3
    delta = overlap_fraction * d_p
    energy = 8.0 / 15.0 * e_star * math.sqrt(r_star) * delta**2.5
    return math.sqrt(2.0 * energy / m_star)


RELEASE_SPEED_LIMIT = 0.05  # m/s: a tenth of the rocks' sliding speed in the IFP


def release_speed(overlap_fraction: float, e: float, d_p: float = 0.014, rho_p: float = 2650.0, youngs_modulus_pa: float = 6e7, poisson: float = 0.25) -> float:
    """Relative speed [m/s] at which two equal rocks placed at rest with the overlap
    ``overlap_fraction d_p`` part: ``sqrt(e)`` times :func:`hertz_release_speed` (the
    damped unloading half of a collision keeps the energy fraction e)."""
    return math.sqrt(e) * hertz_release_speed(overlap_fraction, d_p, rho_p, youngs_modulus_pa, poisson)


def overlap_release(overlap_fraction: float, e: float = 0.5, youngs_modulus_pa: float = 6e7, d_p: float = 0.014) -> float:
    """Relative speed [m/s] of two rocks placed at rest overlapping by
    ``overlap_fraction d_p``, after they have separated (no fluid, no gravity)."""

    c = 0.1
    half = 0.5 * d_p * (1.0 - overlap_fraction)
    sc = pair_scene(e, 20, "hertz", 0.0, 0.0, d_p, youngs_modulus_pa)
    for k, z in enumerate((c - half, c + half)):
        sc["particles"][k]["positions_m"] = [c, c, z]
        sc["particles"][k]["velocity_m_s"] = [0.0, 0.0, 0.0]
    sim = Simulation(sc)
    try:
        for _ in range(1000):
            sim.step()
            p = sim.particles()
            w, z = p.column("w").to_numpy(), p.column("z").to_numpy()
            if z[1] - z[0] > d_p * 1.001 and w[1] - w[0] > 0:
                return float(w[1] - w[0])
        raise RuntimeError(f"overlap {overlap_fraction}: the rocks did not separate")
    finally:
        sim.close()


# A cell's particle fraction above that of the densest packing of equal spheres
# (pi / (3 sqrt 2), Kepler / Hales) is an artefact of spreading: no bed is that dense.
DENSEST_PACKING = math.pi / (3.0 * math.sqrt(2.0))
BED_D_P = 0.005  # m


def bed_scene(d_over_dx: float, kernel: str, gamma: float = 1.0, phi: float = 0.25, d_p: float = BED_D_P, seed: int = 3) -> dict:
    """Rocks of ``d_p`` [m] (2650 kg/m^3) placed at random at volume fraction ``phi`` in the
    lower 120 mm of a closed 60 x 60 x 150 mm box of water, cells of ``d_p / d_over_dx``;
    they settle into a bed of about 50 mm (random packing near 0.6) within 0.3 s."""
    w, h, fill = 0.06, 0.15, 0.12
    box = {"lower_m": [0.0, 0.0, 0.0], "upper_m": [w, w, h]}
    return {
        "name": f"bed_{kernel}_d{d_over_dx:g}dx",
        "seed": seed,
        "materials": [{"name": "rock", "density_kg_m3": 2650.0, "youngs_modulus_pa": 6e7, "restitution": 0.5, "sliding_friction": 0.3}],
        "particles": [{"material": "rock", "placement": "random", "volume_fraction": phi, "region": {"shape": "box", "lower_m": [0.0, 0.0, 0.0], "upper_m": [w, w, fill]}, "diameter": {"kind": "constant", "diameter_m": d_p}}],
        "fluid": {"density_kg_m3": 998.2, "kinematic_viscosity_m2_s": 1.0034e-6, "grid": {**box, "spacing_m": d_p / d_over_dx}},
        "dem": {"collision_resolution_steps": 20, "walls": [{"shape": "box", **box}]},
        "coupling": {"gamma": gamma, "kernel": kernel},
        "time": {"dt_s": 2e-3, "adaptive": True},
    }


def bed_run(d_over_dx: float, kernel: str, gamma: float = 1.0, until_s: float = 0.6, rest_from_s: float = 0.4) -> dict:
    """Runs :func:`bed_scene` to ``until_s``: over the run, the largest cell particle
    fraction ``max_alpha_p`` and the most cells clamped in one step; the rms rock speed
    [m/s] averaged over the steps from ``rest_from_s`` (a bed at rest: near 0); the
    largest fluid speed at the end [m/s]; the wall time; and the error that stopped
    it (None if it ran through)."""
    import time

    import numpy as np


    out = {"d_over_dx": d_over_dx, "kernel": kernel, "gamma": gamma, "max_alpha_p": 0.0, "clamped_cells": 0, "steps": 0, "error": None,
           "bed_rms_speed_m_s": float("nan"), "max_fluid_speed_m_s": float("nan"), "fluid_cells": 0}
    rms = []
    t0 = time.perf_counter()
    sim = None
    try:
        sim = Simulation(bed_scene(d_over_dx, kernel, gamma))  # spreads the placed rocks: may stop already
        out["fluid_cells"] = int(sim.info().get("fluid_cells", 0))
        while sim.time < until_s - 1e-12:
            sim.step()
            r = sim.last_report
            out["max_alpha_p"] = max(out["max_alpha_p"], r["max_alpha_p"])
            out["clamped_cells"] = max(out["clamped_cells"], r["clamped_cells"])
            out["steps"] = sim.step_count
            if sim.time >= rest_from_s:
                rms.append(float(np.sqrt(np.mean(speed(sim.particles()) ** 2))))
        out["bed_rms_speed_m_s"] = float(np.mean(rms)) if rms else float("nan")
        out["max_fluid_speed_m_s"] = _max_fluid_speed(sim)
    except Exception as e:  # noqa: BLE001 - a run the engine stops is a point of the map
        out["error"] = f"{type(e).__name__}: {e}"
        m = re.search(r"alpha_p = ([0-9.]+) in the cell", str(e))  # the packing guard names the cell's alpha_p
        if m:
            out["max_alpha_p"] = max(out["max_alpha_p"], float(m.group(1)))
    finally:
        out["wall_s"] = time.perf_counter() - t0
        if sim is not None:
            sim.close()
    return out


def bed_outcome(r: dict) -> str:
    """``unstable`` (the run stopped), ``inaccurate`` (a cell denser than the densest
    packing, or clamped cells) or ``stable``."""
    if r["error"]:
        return "unstable"
    if r["max_alpha_p"] > DENSEST_PACKING or r["clamped_cells"] > 0:
        return "inaccurate"
    return "stable"


def max_bed_ratio(kernel: str) -> Optional[float]:
    """The largest d_p / dx of the packing map whose bed stayed stable for ``kernel``
    (and every smaller mapped ratio did too); None if not mapped."""
    table = boundaries().get("packing_max_d_over_dx", {})
    v = table.get(kernel)
    return None if v is None else float(v)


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


__all__ = ["DENSEST_PACKING", "bed_scene", "bed_run", "bed_outcome", "max_bed_ratio", "sliding_layer_run", "RELEASE_SPEED_LIMIT", "release_speed", "hertz_release_speed", "overlap_release", "suspension_scene", "suspension_run", "pair_scene", "pair_restitution", "worst_pair_error", "boundaries", "min_collision_steps", "RESTITUTION_TOLERANCE", "GAPS_M"]
