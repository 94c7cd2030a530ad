"""Lateral and shape force models (issue 8) through the scene: off by default
and bit-for-bit neutral when off, reproducible with the seed when on."""

from __future__ import annotations

import copy

import numpy as np

import ifprs
import pytest

from ifprs import SceneError, Simulation
from ifprs.scene import Scene

OFF = {
    "magnus": False,
    "rotational_drag": False,
    "saffman": False,
    "turbulent_dispersion": False,
    "vortex_shedding": False,
    "shape": False,
    "wall_drag": False,
}


def _scene(forces=None, seed=4, turbulence="smagorinsky"):
    """20 rocks in a tilted, water-filled pipe inside a small box (a few steps run in a second)."""
    s = {
        "seed": seed,
        "gravity_m_s2": [-2.54, 0.0, -9.48],
        "materials": [{"name": "rock", "cd_factor": 2.0}],
        "particles": [
            {
                "material": "rock",
                "count": 20,
                "region": {"shape": "cylinder", "start_m": [0.05, 0.05, 0.02], "end_m": [0.05, 0.05, 0.18], "radius_m": 0.04},
                "diameter": {"kind": "uniform", "min_m": 0.008, "max_m": 0.012},
                "velocity_m_s": [0.0, 0.0, -0.3],
            }
        ],
        "fluid": {"grid": {"lower_m": [0, 0, 0], "upper_m": [0.1, 0.1, 0.2], "cells": [10, 10, 20]}, "turbulence": turbulence},
        "dem": {
            "walls": [
                {"shape": "box", "lower_m": [0, 0, 0], "upper_m": [0.1, 0.1, 0.2]},
                {"shape": "pipe", "start_m": [0.05, 0.05, 0], "end_m": [0.05, 0.05, 0.2], "radius_m": 0.045},
            ]
        },
        "time": {"dt_s": 2e-3},
    }
    if forces is not None:
        s["forces"] = forces
    return s


COLUMNS = ("x", "y", "z", "u", "v", "w", "omega_x", "omega_y", "omega_z", "u_f", "v_f", "w_f", "alpha_f")


def _run(scene, steps=15):
    sim = Simulation(scene)
    sim.step(steps)
    t = sim.particles()
    return {c: np.asarray(t.column(c)) for c in COLUMNS}


def _bitwise_equal(a, b):
    return all(a[c].tobytes() == b[c].tobytes() for c in COLUMNS)


def test_lateral_models_are_off_by_default_in_the_schema():
    f = Scene(_scene()).to_dict()["forces"]
    assert all(f[k] is False for k in OFF)


def test_lateral_models_off_reproduce_the_baseline_bit_for_bit():
    base = _run(_scene())
    off = _run(_scene(OFF))
    assert _bitwise_equal(base, off)
    # a model switched on with no effect (dispersion without turbulence: k = 0) runs the
    # lateral code path (extra sampling, state, torque slots) and still changes nothing
    neutral = _run(_scene({"turbulent_dispersion": True, "dispersion_background_k_m2_s2": 0.0}, turbulence="laminar"))
    assert _bitwise_equal(_run(_scene(turbulence="laminar")), neutral)


ON = {
    "magnus": {"magnus": True, "rotational_drag": True},
    "rotational_drag": {"rotational_drag": True},
    "saffman": {"saffman": True},
    "dispersion": {"turbulent_dispersion": True, "dispersion_background_k_m2_s2": 0.01},
    "shedding": {"vortex_shedding": True},
    "shape": {"shape": True},
    "wall_drag": {"wall_drag": True},
}


@pytest.mark.parametrize("name", sorted(ON))
def test_each_model_changes_the_run_and_is_reproducible_with_the_seed(name):
    base = _run(_scene())
    a = _run(_scene(ON[name]))
    b = _run(_scene(ON[name]))
    assert _bitwise_equal(a, b)
    assert not _bitwise_equal(a, base)
    assert all(np.isfinite(a[c]).all() for c in COLUMNS)


@pytest.mark.parametrize("name", ["dispersion", "shedding", "shape"])
def test_stochastic_models_depend_on_the_scene_seed(name):
    # same placement (explicit positions), different seed: only the model draws differ
    s1 = _scene(ON[name], seed=1)
    pos = [0.05, 0.05, 0.15, 0.05, 0.07, 0.1, 0.03, 0.05, 0.06]
    s1["particles"] = [{"material": "rock", "placement": "explicit", "positions_m": pos, "diameters_m": [0.01] * 3, "velocity_m_s": [0.0, 0.0, -0.3]}]
    s2 = copy.deepcopy(s1)
    s2["seed"] = 2
    assert not _bitwise_equal(_run(s1), _run(s2))


def test_wall_drag_without_a_pipe_wall_is_a_scene_error_naming_the_key():
    s = _scene({"wall_drag": True})
    s["dem"]["walls"] = s["dem"]["walls"][:1]
    with pytest.raises(SceneError, match="wall_drag"):
        Simulation(s)


def test_a_sieve_gradation_gives_rock_manual_sphere_diameters_within_the_limits():
    s = _scene()
    s["particles"][0]["diameter"] = {"kind": "gradation", "sieve_min_m": 0.008, "sieve_max_m": 0.012}
    d = np.asarray(Simulation(s).particles().column("diameter"))
    f = 0.84 / (np.pi / 6) ** (1 / 3)
    assert f == pytest.approx(1.0422, abs=1e-4)
    assert (d >= 0.008 * f - 1e-15).all() and (d <= 0.012 * f + 1e-15).all()
    assert len(np.unique(d)) == len(d)
    s["particles"][0]["diameter"] = {"kind": "gradation", "sieve_min_m": 0.008, "sieve_max_m": 0.012, "sieve_to_sphere": 1.0, "spread": "uniform"}
    d1 = np.asarray(Simulation(s).particles().column("diameter"))
    assert (d1 >= 0.008).all() and (d1 <= 0.012).all()
    with pytest.raises(SceneError, match="sieve_min_m"):
        Scene({**s, "particles": [{**s["particles"][0], "diameter": {"kind": "gradation", "sieve_min_m": 0.012, "sieve_max_m": 0.008}}]})


def test_momentum_stays_balanced_with_every_model_on():
    """The lifts and the shedding force are interaction forces: their reaction goes to the fluid with
    drag and added mass, so the coupled step's momentum balance stays at round-off."""
    forces = {k: True for k in OFF} | {"dispersion_background_k_m2_s2": 0.01}
    sim = Simulation(_scene(forces))
    for _ in range(12):
        sim.step()
        assert sim.last_report["momentum_imbalance"] < 1e-12


def _resting(n=4, d=0.01):
    """Rocks lying at rest on the floor of a box of still water, Saffman lift on: the
    pressure-gradient/viscous force and the added mass vanish, so does the lift."""
    box = {"lower_m": [0, 0, 0], "upper_m": [0.1, 0.1, 0.1]}
    pos = [c for i in range(n) for c in (0.02 + 0.02 * i, 0.05, 0.5 * d)]
    return {
        "name": "resting",
        "materials": [{"name": "rock"}],
        "particles": [{"material": "rock", "placement": "explicit", "positions_m": pos, "diameters_m": [d] * n}],
        "fluid": {"grid": {**box, "cells": [10, 10, 10]}},
        "dem": {"walls": [{"shape": "box", **box}]},
        "forces": {"saffman": True},
        "time": {"dt_s": 2e-3},
    }


def test_auto_off_switches_off_the_negligible_terms_keeps_drag_and_the_lift_and_runs_the_pruned_scene():
    from ifprs.info import BUDGET_FRACTION, probe_budget, prune

    sc = _resting()
    budget = probe_budget(sc, 0.05)
    assert all(budget[t]["p99_share"] < BUDGET_FRACTION for t in ("pressure_viscous", "added_mass", "drag", "lateral"))
    assert not budget["buoyancy"]["negligible"]
    pruned, notes = prune(sc, 0.05, budget=budget)
    f, given = pruned.to_dict()["forces"], Scene(sc).to_dict()["forces"]
    assert f["fluid_stress"] == "off" and f["added_mass"] is False
    assert f["buoyancy"] is True and f["drag"] == given["drag"] and f["saffman"] is True  # drag and the lift stay
    assert {k: v for k, v in f.items() if k not in ("fluid_stress", "added_mass")} == {k: v for k, v in given.items() if k not in ("fluid_stress", "added_mass")}
    assert [n.split(" (")[0] for n in notes] == ["switched off the pressure viscous force", "switched off the added mass force", "kept the lateral force"]
    assert "forces.saffman" not in notes[2] and "saffman" in notes[2] and "-0.17 and -0.26" in notes[2]  # says why
    # the pre-step without a budget takes the same probe itself
    again, again_notes = ifprs.prune(sc, 0.05)
    assert again.hash() == pruned.hash() and again_notes == notes
    sim = Simulation(again)
    a, b = Simulation(pruned), sim
    for s in (a, b):
        s.step(10)
    assert all(np.asarray(a.particles().column(c)).tobytes() == np.asarray(b.particles().column(c)).tobytes() for c in "xyzuvw")


def test_auto_off_keeps_a_negligible_saffman_lift_in_the_pipe_and_says_why():
    from ifprs.info import prune

    # Saffman lift on rocks in a laminar pipe: 99th percentile 0.06 % of the largest force when written
    sc = _scene({"saffman": True}, turbulence="laminar")
    pruned, notes = prune(sc, 0.03)
    assert pruned.to_dict()["forces"]["saffman"] is True
    assert len(notes) == 1 and notes[0].startswith("kept the lateral force (saffman)")


def test_auto_off_of_a_scene_whose_lift_matters_switches_nothing_off():
    from ifprs.info import prune

    # a shape lift of coefficient up to 0.3 (the default) is 15 % of the largest force here
    sc = _scene({"shape": True, "shape_lift_max": 0.3}, turbulence="laminar")
    pruned, notes = prune(sc, 0.03)
    assert notes == [] and pruned.hash() == Scene(sc).hash()


def test_auto_off_refuses_a_probe_that_is_not_a_positive_time():
    from ifprs.info import prune

    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(SceneError, match="auto_off"):
            prune(_scene(), bad)


def test_cli_run_auto_off_saves_the_pruned_scene_and_says_what_it_switched_off(tmp_path, capsys):
    import json

    from ifprs.cli import main as cli_main

    f = tmp_path / "s.toml"
    Scene(_resting()).save(f)
    assert cli_main(["run", str(f), "--out", str(tmp_path / "o"), "--quiet", "--threads", "1", "--until", "0.01", "--auto-off", "0.05"]) == 0
    assert "auto-off: switched off the added mass force (forces.added_mass = false)" in capsys.readouterr().out
    assert Scene.load(tmp_path / "o" / "scene.toml")["forces"]["added_mass"] is False
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert len(summary["auto_off"]) == 3 and summary["scene_hash"] == Scene.load(tmp_path / "o" / "scene.toml").hash()
