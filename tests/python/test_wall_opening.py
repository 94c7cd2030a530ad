"""An opening in a pipe wall (issue 20, the second lever against clusters): a hole below the
water surface for the water (fluid.geometry[] with role = "opening") and for the rocks
(dem.walls[].openings[]). The DEM crate checks the rim contacts (crates/dem/src/walls.rs);
here: the volume balance of water let in at one end of a pipe and out through the hole, rocks
that fall through a hole wider than they are and roll over one narrower, the preset's
lever, and the refusals with the key named."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ifprs import Simulation, scenes
from ifprs.errors import SceneError

U_IN = 0.1  # m/s, up the pipe
R, WALL = 0.05, 0.01  # m
HOLE = (0.25, 0.32)  # m along the pipe
CHORD = 0.02  # m, half the hole's width


def holed_pipe_scene() -> dict:
    """A vertical pipe (radius 0.05 m) closed at the top, water let in through its bottom and out
    through a hole in its wall: a channel from the hole to the grid's open +x face."""
    walls = {f: "no_slip" for f in ("x_lo", "y_lo", "y_hi", "z_hi")}
    return {
        "materials": [{"name": "rock", "density_kg_m3": 2650.0}],
        "fluid": {
            "grid": {
                "lower_m": [-0.1, -0.1, 0.0],
                "upper_m": [0.1, 0.1, 0.5],
                "spacing_m": 0.01,
                "boundaries": {**walls, "z_lo": "inflow", "x_hi": "open"},
                "inflow_m_s": {"z_lo": [0.0, 0.0, U_IN]},
            },
            "geometry": [
                {"shape": "cylinder", "start_m": [0.0, 0.0, -1.0], "end_m": [0.0, 0.0, 0.4], "radius_m": R, "role": "fluid"},
                {"shape": "tube_wall", "start_m": [0.0, 0.0, 0.0], "end_m": [0.0, 0.0, 0.4], "inner_radius_m": R, "outer_radius_m": R + WALL, "role": "solid"},
                {"shape": "box", "lower_m": [0.0, -CHORD, HOLE[0]], "upper_m": [1.0, CHORD, HOLE[1]], "role": "opening"},
            ],
            "pressure_tolerance": 1e-10,
        },
        "time": {"dt_s": 2e-3},
    }


def test_water_let_into_a_closed_pipe_leaves_through_the_hole_in_its_wall():
    sim = Simulation(holed_pipe_scene(), threads=1)
    sim.step(5)
    f = sim.fields()
    x, y, z, u, w, ff = (f.column(c).to_numpy() for c in ("x", "y", "z", "u", "w", "fluid_fraction"))
    h = 0.01
    # the volume rate up the pipe below the hole: what the inflow face lets in (its speed times
    # the open area the grid resolves of the pipe's section, here 3 % below pi R^2)
    pipe = np.hypot(x, y) < R + h
    q_below = [float((w * ff)[pipe & (np.abs(z - zz) < 0.5 * h)].sum()) * h * h for zz in (0.055, 0.155, 0.215)]
    q_in = q_below[0]
    assert q_in == pytest.approx(U_IN * math.pi * R * R, rel=0.05)
    assert np.allclose(q_below, q_in, rtol=1e-6, atol=0), q_below
    # above the hole nothing passes the closed pipe (the water between the hole and the cap only turns round)
    q_above = [float((w * ff)[pipe & (np.abs(z - zz) < 0.5 * h)].sum()) * h * h for zz in (0.345, 0.375)]
    assert np.allclose(q_above, 0.0, rtol=0, atol=1e-6 * q_in), q_above
    # and all of it leaves through the channel from the hole to the open face
    q_out = [float((u * ff)[(np.abs(x - xx) < 0.5 * h) & (z > 0.2) & (z < 0.4)].sum()) * h * h for xx in (0.075, 0.095)]
    assert np.allclose(q_out, q_in, rtol=1e-6, atol=0), (q_out, q_in)


def test_without_the_opening_the_hole_is_shut_and_the_balance_is_refused():
    # the same scene with no opening: the water has no way out, and the engine says so
    sc = holed_pipe_scene()
    sc["fluid"]["geometry"].pop()
    with pytest.raises(SceneError, match="no open face with open area drains"):
        Simulation(sc, threads=1).step(1)


def dry_pipe(diameter_m: float, hole_half_angle_deg: float) -> dict:
    """One rock sliding down a pipe inclined 30 degrees from 2 cm above a hole in its lower side
    (it reaches the hole at about 0.4 m/s and needs about 0.06 s to drop its diameter)."""
    a = math.radians(30.0)
    return {
        "gravity_m_s2": [-9.81 * math.cos(a), 0.0, -9.81 * math.sin(a)],
        "materials": [{"name": "rock", "density_kg_m3": 2650.0, "youngs_modulus_pa": 6e7, "sliding_friction": 0.3}],
        "particles": [{"material": "rock", "placement": "explicit", "positions_m": [-0.06 + 0.5 * diameter_m + 1e-4, 0.0, 0.58], "diameters_m": [diameter_m]}],
        "dem": {
            "walls": [
                {
                    "shape": "pipe",
                    "start_m": [0.0, 0.0, 0.0],
                    "end_m": [0.0, 0.0, 1.0],
                    "radius_m": 0.06,
                    "cap_start": True,
                    "cap_end": True,
                    "openings": [{"along_m": [0.5, 0.56], "toward": [-1.0, 0.0, 0.0], "half_angle_deg": hole_half_angle_deg}],
                }
            ]
        },
        "time": {"dt_s": 1e-3},
    }


def test_a_rock_falls_through_a_hole_wider_than_it_and_rolls_over_a_narrower_one():
    # 60 mm along the pipe and 2 x 30 degrees (60 mm of arc) wide: a 14 mm rock drops through it
    sim = Simulation(dry_pipe(0.014, 30.0), threads=1)
    out = None
    for k in range(1, 61):
        sim.run(until=0.01 * k, progress=False)
        p = sim.particles()
        x, z = float(p.column("x").to_numpy()[0]), float(p.column("z").to_numpy()[0])
        if x < -0.06 - 0.007:  # the whole rock outside the pipe
            out = (sim.time, z)
            break
    # it left within the hole's axial range (0.5-0.56 m, give or take its radius)
    assert out is not None and 0.5 - 0.007 < out[1] < 0.56 + 0.007, out
    # 60 mm along but only 2 x 4 degrees (8 mm) wide: the rock rides over the slot and reaches the cap
    sim = Simulation(dry_pipe(0.014, 4.0), threads=1)
    sim.run(until=1.0, progress=False)
    p = sim.particles()
    x, z = p.column("x").to_numpy(), p.column("z").to_numpy()
    assert x.size == 1 and x[0] > -0.06 and z[0] < 0.1, (x, z)


def test_the_fall_pipe_preset_cuts_its_hole_for_the_water_and_the_rocks():
    sc = scenes.inclined_fall_pipe(n_particles=0, dx_pipe=0.015, opening_along_m=(2.0, 2.1), opening_half_angle_deg=30.0).replace(particles=[])
    (wall,) = [w for w in sc["dem"]["walls"] if w["shape"] == "pipe"]
    assert wall["openings"] == [{"along_m": [2.0, 2.1], "toward": [1.0, 0.0, 0.0], "half_angle_deg": 30.0}]
    assert [g["role"] for g in sc["fluid"]["geometry"]].count("opening") == 1
    assert sc["fluid"]["grid"]["boundaries"]["x_hi"] == "open"
    sim = Simulation(sc, threads=2)
    sim.step(1)
    f = sim.fields()
    x, y, z, ff = (f.column(c).to_numpy() for c in ("x", "y", "z", "fluid_fraction"))
    # the cells across the wall (0.06-0.065 m from the axis) and beyond it are water where the
    # hole is, all the way to the open face, and (almost) solid beside it
    beyond = (x > 0.06) & (np.abs(y) < 0.01)
    assert ff[beyond & (z > 2.01) & (z < 2.09)].min() == 1.0
    assert ff[beyond & (z > 1.5) & (z < 1.9)].max() < 0.1


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (lambda w: w["openings"][0].update(along_m=[0.6, 0.5]), r"dem\.walls\[0\]\.openings\[0\]\.along_m"),
        (lambda w: w["openings"][0].update(along_m=[0.5, 1.5]), r"dem\.walls\[0\]\.openings\[0\]\.along_m"),
        (lambda w: w["openings"][0].update(toward=[0.0, 0.0, 2.0]), r"dem\.walls\[0\]\.openings\[0\]\.toward"),
        (lambda w: w["openings"][0].update(half_angle_deg=0.0), r"half_angle_deg"),
        (lambda w: w["openings"][0].update(half_angle_deg=200.0), r"half_angle_deg"),
        (lambda w: w["openings"][0].update(size=1.0), r"size"),
    ],
)
def test_an_opening_outside_the_pipe_or_without_width_is_refused_with_its_key(edit, key):
    sc = dry_pipe(0.014, 30.0)
    edit(sc["dem"]["walls"][0])
    with pytest.raises(SceneError, match=key):
        Simulation(sc, threads=1)


def test_the_preset_refuses_an_opening_outside_its_pipe():
    with pytest.raises(SceneError, match="opening_along_m"):
        scenes.inclined_fall_pipe(opening_along_m=(2.5, 3.0))
    with pytest.raises(SceneError, match="opening_half_angle_deg"):
        scenes.inclined_fall_pipe(opening_along_m=(2.0, 2.1), opening_half_angle_deg=120.0)
    with pytest.raises(SceneError, match="oval_aspect"):
        scenes.inclined_fall_pipe(opening_along_m=(2.0, 2.1), oval_aspect=2.0)
