"""Elliptic pipes in a scene (issue 20, an oval cross-section of the same area):
the fluid's elliptic_cylinder / elliptic_tube_wall and the DEM's elliptic_pipe
wall. The physics is verified in Rust (crates/fvm/tests/poiseuille.rs: the
laminar flow rate of an elliptic duct; crates/dem/tests/elliptic_pipe.rs: wall
normals and the resting height); here: a scene with them builds and runs, the
rocks stay inside the ellipse, and bad values are refused with the key named."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ifprs import Scene, Simulation
from ifprs.errors import SceneError

A, B = 0.07, 0.045  # semi-axes [m]: along y, along x (the pipe runs along z)


def elliptic_scene() -> dict:
    """A closed elliptic pipe of water along z, 0.3 m long, and rocks dropped in it."""
    L = 0.3
    ends = {"start_m": [0.0, 0.0, 0.0], "end_m": [0.0, 0.0, L]}
    return {
        "seed": 2,
        "materials": [{"name": "rock", "youngs_modulus_pa": 6e7, "restitution": 0.5}],
        "particles": [
            {
                "material": "rock",
                "count": 12,
                # the inscribed circle of the ellipse, so every rock starts inside it
                "region": {"shape": "cylinder", **ends, "radius_m": B},
                "diameter": {"kind": "constant", "diameter_m": 0.012},
                "velocity_m_s": [0.3, 0.4, 0.0],
            }
        ],
        "fluid": {
            "grid": {"lower_m": [-0.06, -0.085, -0.0075], "upper_m": [0.06, 0.085, L + 0.0075], "spacing_m": 0.0075},
            "geometry": [{"shape": "elliptic_cylinder", **ends, "semi_axes_m": [A, B], "major_axis": [0.0, 1.0, 0.0]}],
        },
        "dem": {"walls": [{"shape": "elliptic_pipe", **ends, "semi_axes_m": [A, B], "major_axis": [0.0, 1.0, 0.0], "cap_start": True, "cap_end": True}]},
        "time": {"dt_s": 2e-3},
        # gravity across the pipe, along x: the rocks fall onto the flat side of the oval
        "gravity_m_s2": [-9.81, 0.0, 0.0],
    }


def test_rocks_in_an_elliptic_pipe_of_water_stay_inside_the_ellipse():
    sim = Simulation(elliptic_scene(), threads=2)
    sim.run(until=0.3, progress=False)
    t = sim.particles()
    x, y, r = t.column("x").to_numpy(), t.column("y").to_numpy(), 0.5 * t.column("diameter").to_numpy()
    assert len(x) == 12
    # the centre at least a radius inside the ellipse, less a small contact overlap
    # (a point at distance r inside lies within the ellipse of semi-axes (A - r, B - r) to first order)
    inside = (y / (A - r + 5e-4)) ** 2 + (x / (B - r + 5e-4)) ** 2
    assert inside.max() <= 1.0, inside.max()
    # they fell along -x onto the wall: most are near the wall's lowest line x = -B
    assert np.median(x) < -B + 0.03, np.median(x)


def test_the_oval_of_the_same_area_as_a_120_mm_pipe_is_written_and_read_back():
    sc = elliptic_scene()
    r_c = 0.06
    a = 0.075
    sc["dem"]["walls"][0]["semi_axes_m"] = [a, r_c * r_c / a]
    text = Scene(sc).to_toml()
    assert "elliptic_pipe" in text and "elliptic_cylinder" in text
    back = Scene.from_toml(text)
    w = back["dem"]["walls"][0]
    assert math.isclose(math.pi * w["semi_axes_m"][0] * w["semi_axes_m"][1], math.pi * r_c * r_c, rel_tol=1e-15)


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (lambda s: s["dem"]["walls"][0].update(major_axis=[0.0, 0.0, 2.0]), r"dem\.walls\[0\]\.major_axis"),
        (lambda s: s["fluid"]["geometry"][0].update(major_axis=[0.0, 0.0, -1.0]), r"fluid\.geometry\[0\]\.major_axis"),
        (lambda s: s["dem"]["walls"][0].update(semi_axes_m=[0.07, 0.0]), r"dem\.walls\[0\]\.semi_axes_m"),
        (
            lambda s: s["fluid"]["geometry"].append(
                {"shape": "elliptic_tube_wall", "start_m": [0, 0, 0], "end_m": [0, 0, 0.3], "inner_semi_axes_m": [A, B], "outer_semi_axes_m": [A + 0.005, B - 0.001], "major_axis": [0, 1, 0]}
            ),
            r"fluid\.geometry\[1\]\.inner_semi_axes_m",
        ),
    ],
)
def test_bad_elliptic_shapes_are_refused_with_the_key(edit, key):
    sc = elliptic_scene()
    edit(sc)
    with pytest.raises(SceneError, match=key):
        Simulation(sc, threads=1)


def test_the_fall_pipe_preset_as_an_oval_of_the_same_area():
    from ifprs import scenes

    assert scenes.inclined_fall_pipe(oval_aspect=1.0).hash() == scenes.inclined_fall_pipe().hash()
    sc = scenes.inclined_fall_pipe(oval_aspect=1.5, n_particles=60, dx_pipe=0.015, dx_tank=0.03)
    (wall,) = [w for w in sc["dem"]["walls"] if w["shape"] == "elliptic_pipe"]
    a, b = wall["semi_axes_m"]
    assert math.isclose(a * b, 0.06**2, rel_tol=1e-12) and math.isclose(a / b, 1.5, rel_tol=1e-12)
    kinds = [g["shape"] for g in sc["fluid"]["geometry"]]
    assert kinds == ["elliptic_cylinder", "box", "elliptic_tube_wall"]
    sim = Simulation(sc, threads=2)
    sim.step(3)
    t = sim.particles()
    x, y = t.column("x").to_numpy(), t.column("y").to_numpy()
    assert len(x) == 60 and np.all(np.hypot(x, y) <= b)  # placed in the inscribed circle
    with pytest.raises(SceneError, match="oval_aspect"):
        scenes.inclined_fall_pipe(oval_aspect=0.5)


def test_the_analysis_distance_to_an_ellipse_matches_brute_force_and_the_circle():
    from ifprs.analysis import ellipse_signed_distance

    rng = np.random.default_rng(3)
    for a, b in [(0.0735, 0.049), (0.04, 0.07)]:
        x = rng.uniform(-1.5 * a, 1.5 * a, 150)
        y = rng.uniform(-1.5 * b, 1.5 * b, 150)
        x[:3], y[:3] = [0.0, 0.3 * a, 0.0], [0.0, 0.0, 0.2 * b]  # the centre and points on the axes
        t = np.linspace(0, 2 * np.pi, 100_001)
        brute = np.min(np.hypot(x[:, None] - a * np.cos(t), y[:, None] - b * np.sin(t)), axis=1)
        inside = (x / a) ** 2 + (y / b) ** 2 <= 1
        d = ellipse_signed_distance(a, b, x, y)
        # no sampled point of the ellipse is nearer (the brute force is never below the true distance),
        # and none is much farther (a wrong foot of the normal would be off by millimetres)
        assert np.all(np.abs(d) <= brute + 1e-12) and np.all(np.abs(d) >= brute - 1e-6)
        assert np.array_equal(d < 0, inside)
    r = rng.uniform(0, 0.1, 100)
    th = rng.uniform(0, 2 * np.pi, 100)
    assert np.allclose(ellipse_signed_distance(0.06, 0.06, r * np.cos(th), r * np.sin(th)), r - 0.06, atol=1e-13)
    assert ellipse_signed_distance(0.06, 0.06, np.array([0.0]), np.array([0.0]))[0] == -0.06  # the centre
    # a rounding error off the major axis inside the cusp: no cancellation (the distance of the axis point)
    on_axis = ellipse_signed_distance(0.08, 0.045, np.array([0.04]), np.array([0.0]))[0]
    off = ellipse_signed_distance(0.08, 0.045, np.full(4, 0.04), np.array([1e-12, 1e-17, 1e-20, -1e-17]))
    assert np.allclose(off, on_axis, rtol=0, atol=1e-9), (off, on_axis)


def test_the_pipe_analysis_measures_an_oval_pipe_by_its_own_section():
    import pyarrow as pa

    from ifprs import analysis, scenes

    sc = scenes.inclined_fall_pipe(oval_aspect=1.5)
    assert analysis.has_pipe(sc)
    geom = analysis.PipeGeometry.of(sc)
    a, b = geom.semi_axes_m
    assert math.isclose(geom.radius_m, 0.06, rel_tol=1e-12) and geom.major_axis == (0.0, 1.0)
    # a rock near the end of the long semi-axis (along y) is in the pipe, one as far along x is not
    d = 0.014
    snap = pa.table({"x": [0.0, 0.9 * a, -b + 0.5 * d + 0.001, 0.0], "y": [0.9 * a, 0.0, 0.0, 0.0], "z": [0.5, 0.5, 0.5, 0.5], "diameter": [d] * 4, "id": [0, 1, 2, 3]})
    assert analysis.in_pipe(snap, geom).tolist() == [True, False, True, True]
    wall = geom.wall_distance(np.array([0.0, -b + 0.008]), np.array([0.0, 0.0]))
    assert np.allclose(wall, [b, 0.008], atol=1e-12)
    off, _, _ = analysis.lateral_spread(snap, geom)
    # of the three inside only the centre is more than d off the wall (0.9 a along y is 0.1 a = 7.4 mm from it)
    assert math.isclose(off, 1 / 3)
