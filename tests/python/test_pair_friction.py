"""Contact properties set for a material pair (dem.pairs) instead of mixed from the two materials:
issue 20's raised wall friction, from the scene to the contact law."""

from __future__ import annotations

import numpy as np
import pytest

from ifprs import Simulation
from ifprs.errors import IfprsError


def test_a_raised_or_lowered_pair_friction_from_the_scene_sets_the_sliding_rate_on_an_incline():
    """dem.pairs: a rock on a plane inclined at 30 degrees (gravity tilted) slides at g (sin th - mu cos th)
    with the pair's mu = 0.1, where the mixed mu = 0.5 of the two materials lets it roll at 5/7 g sin th
    (rigid-body mechanics; crates/dem/tests/pair_friction.rs checks the same in Rust)."""
    th, g, d = np.radians(30.0), 9.81, 0.014

    def rate(pairs: list) -> float:
        scene = {
            "materials": [{"name": "rock", "rolling_friction": 0.0}, {"name": "steel", "rolling_friction": 0.0}],
            "particles": [{"material": "rock", "placement": "explicit", "positions_m": [0.0, 0.0, 0.5 * d], "diameters_m": [d]}],
            "dem": {"walls": [{"shape": "plane", "point_m": [0, 0, 0], "normal": [0, 0, 1], "material": "steel"}], "pairs": pairs},
            "gravity_m_s2": [g * np.sin(th), 0.0, -g * np.cos(th)],
            "time": {"dt_s": 1e-3},
        }
        sim = Simulation(scene, threads=1)
        sim.step(100)
        u0 = sim.particles().column("u").to_numpy()[0]
        sim.step(300)
        return (sim.particles().column("u").to_numpy()[0] - u0) / 0.3

    assert abs(rate([]) / (5 / 7 * g * np.sin(th)) - 1) < 0.01
    slide = g * (np.sin(th) - 0.1 * np.cos(th))
    assert abs(rate([{"materials": ["steel", "rock"], "sliding_friction": 0.1}]) / slide - 1) < 0.01
    with pytest.raises(IfprsError, match=r"dem\.pairs\[0\]\.materials\[1\]"):
        Simulation({"materials": [{"name": "rock"}], "dem": {"pairs": [{"materials": ["rock", "stone"]}]}}, threads=1)


def test_the_fall_pipe_preset_sets_its_wall_friction_on_the_rock_wall_pair_only():
    from ifprs import scenes
    from ifprs.errors import SceneError

    base = scenes.inclined_fall_pipe(dx_pipe=0.015)
    raised = scenes.inclined_fall_pipe(dx_pipe=0.015, wall_friction=0.8)
    assert base["dem"]["pairs"] == [] and len(base["materials"]) == 1
    rock, wall = raised["materials"]
    # the wall is the rock's twin but for its name: only the pair's friction differs
    assert {k: v for k, v in wall.items() if k != "name"} == {k: v for k, v in rock.items() if k != "name"}
    assert [(p["materials"], p["sliding_friction"]) for p in raised["dem"]["pairs"]] == [(["rock", "wall"], 0.8)]
    (pipe,) = [w for w in raised["dem"]["walls"] if w["shape"] == "pipe"]
    assert pipe["material"] == "wall"
    # the rock-rock contacts keep the rock's 0.5, and the scene builds and steps
    assert rock["sliding_friction"] == 0.5
    sim = Simulation(raised.replace(particles=[{**raised["particles"][0], "count": 20}]), threads=2)
    sim.step(1)
    with pytest.raises(SceneError, match="wall_friction"):
        scenes.inclined_fall_pipe(wall_friction=-0.1)
