"""Regions and size distributions are one type each from the scene to the DEM
(crates/dem/src/region.rs, sizes.rs): a cylinder can be an outlet, and the rocks
placed at the start follow a sieve curve as exactly as the inserted ones."""

from __future__ import annotations

import numpy as np
import pytest

from ifprs import Simulation
from ifprs.errors import IfprsError


def _scattered_rocks(n: int, spacing: float, diameter: dict | None = None) -> dict:
    """n rocks on a loose line of sites (no contacts), no walls, no fluid."""
    xs = np.arange(n) * spacing
    pos = np.column_stack([xs, np.zeros(n), np.full(n, 0.5)]).ravel().tolist()
    group = {"material": "rock", "placement": "explicit", "positions_m": pos}
    if diameter is None:
        group["diameters_m"] = [0.01] * n
    else:
        group["diameter"] = diameter
    return {"seed": 3, "materials": [{"name": "rock"}], "particles": [group], "time": {"dt_s": 1e-4}}


def test_a_cylinder_outlet_removes_the_rocks_whose_centre_is_inside_it():
    scene = _scattered_rocks(40, 0.05)
    # axis along x from 0.42 to 1.38 m at the rocks' height; radius 0.01 m
    scene["removal"] = [{"region": {"shape": "cylinder", "start_m": [0.42, 0.0, 0.5], "end_m": [1.38, 0.0, 0.5], "radius_m": 0.01}}]
    sim = Simulation(scene, threads=1)
    sim.step(1)
    x = np.sort(sim.particles().column("x").to_numpy())
    xs = np.arange(40) * 0.05
    kept = xs[(xs < 0.42) | (xs > 1.38)]
    assert len(kept) == 21 and len(x) == len(kept)
    # one step of 1e-4 s under gravity moves a rock by 5e-8 m in z only
    assert np.allclose(x, kept, atol=1e-12, rtol=0)


def test_rocks_placed_at_the_start_follow_the_sieve_curve_by_mass():
    # 30 % of the mass passes 12 mm, 100 % passes 16 mm (the DEM sampler's own unit test uses the same curve)
    curve = {"kind": "sieve", "diameters_m": [0.008, 0.012, 0.016], "passing": [0.0, 0.3, 1.0]}
    n = 20_000
    sim = Simulation(_scattered_rocks(n, 0.02, curve), threads=1)
    d = sim.particles().column("diameter").to_numpy()
    assert len(d) == n and d.min() >= 0.008 and d.max() <= 0.016
    m = d**3
    below = m[d < 0.012].sum() / m.sum()
    # binomial-type sampling error of a mass fraction from 20k draws is ~0.4 %; 4 sigma
    assert abs(below - 0.3) < 0.016, below


def test_an_insertion_region_must_be_bounded():
    scene = _scattered_rocks(2, 0.05)
    scene["insertion"] = [{"material": "rock", "region": {"shape": "half_space", "point_m": [0, 0, 0], "normal": [0, 0, 1]}, "mass_rate_kg_s": 0.1, "diameter": {"kind": "constant", "diameter_m": 0.01}}]
    with pytest.raises(IfprsError, match=r"insertion\[0\]\.region.*bounded"):
        Simulation(scene, threads=1)

