"""The lab pipe scaled to the field by Froude similarity (issue 20, lab to field):
scenes.field_fall_pipe. Without water the scaled DEM is the lab's to round-off (gravity, densities
and the Hertz contacts are similar when lengths scale by s, times by sqrt(s) and the Young's
modulus by s); with water only the Reynolds number differs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ifprs import Simulation, scenes
from ifprs.errors import SceneError


def test_every_length_time_speed_and_stiffness_scales_as_froude_similarity_asks():
    s = 8.0
    lab = scenes.inclined_fall_pipe(angle_deg=45.0, production_kg_s=0.32, dx_pipe=0.015)
    fld = scenes.field_fall_pipe(s, angle_deg=45.0, production_kg_s=0.32, dx_pipe=0.015)
    assert fld["gravity_m_s2"] == lab["gravity_m_s2"]
    (pl,) = [w for w in lab["dem"]["walls"] if w["shape"] == "pipe"]
    (pf,) = [w for w in fld["dem"]["walls"] if w["shape"] == "pipe"]
    assert pf["radius_m"] == pytest.approx(s * pl["radius_m"]) and pf["end_m"][2] == pytest.approx(s * pl["end_m"][2])
    assert fld["insertion"][0]["diameter"]["diameter_m"] == pytest.approx(s * 0.014)
    assert fld["insertion"][0]["mass_rate_kg_s"] == pytest.approx(0.32 * s**2.5)
    zl, zf = (sc["insertion"][0]["region"] for sc in (lab, fld))
    assert [zf["start_m"][2], zf["end_m"][2]] == pytest.approx([s * zl["start_m"][2], s * zl["end_m"][2]])
    assert fld["fluid"]["grid"]["refine"][0]["spacing_m"] == pytest.approx(s * 0.015)
    assert fld["time"]["dt_s"] == pytest.approx(math.sqrt(s) * lab["time"]["dt_s"])
    assert fld["output"]["every_s"] == pytest.approx(math.sqrt(s) * lab["output"]["every_s"])
    assert fld["materials"][0]["youngs_modulus_pa"] == pytest.approx(s * lab["materials"][0]["youngs_modulus_pa"])
    assert fld["materials"][0]["density_kg_m3"] == lab["materials"][0]["density_kg_m3"]
    assert fld["fluid"]["kinematic_viscosity_m2_s"] == lab["fluid"]["kinematic_viscosity_m2_s"]
    # scale 1 is the lab scene itself
    assert scenes.field_fall_pipe(1.0, dx_pipe=0.015).to_dict()["fluid"] == scenes.inclined_fall_pipe(dx_pipe=0.015).to_dict()["fluid"]


def _dry(scene, n: int = 40) -> dict:
    d = scene.to_dict()
    d["fluid"] = None
    d["particles"][0]["count"] = n
    d["output"] = {**d["output"], "formats": []}
    return d


def test_without_water_the_scaled_pipe_is_the_lab_pipe_to_round_off():
    # 40 rocks placed at random falling and colliding in the dry pipe for 0.4 lab seconds: positions
    # over s and velocities over sqrt(s) equal the lab's within 1e-9 of the pipe's radius and of the
    # fastest rock's speed (chaotic collisions amplify round-off, so not to the last bit)
    s = 8.0
    got = []
    for sc, k in ((scenes.inclined_fall_pipe(dx_pipe=0.015), 1.0), (scenes.field_fall_pipe(s, dx_pipe=0.015), s)):
        sim = Simulation(_dry(sc), threads=1)
        sim.run(until=0.4 * math.sqrt(k), progress=False)
        p = sim.particles()
        xyz = np.c_[p.column("x").to_numpy(), p.column("y").to_numpy(), p.column("z").to_numpy()] / k
        vel = np.c_[p.column("u").to_numpy(), p.column("v").to_numpy(), p.column("w").to_numpy()] / math.sqrt(k)
        got.append((xyz, vel, sim.step_count))
    (x0, v0, n0), (x1, v1, n1) = got
    assert n0 == n1
    assert np.abs(v0).max() > 1.0  # they did fall and collide
    assert np.abs(x1 - x0).max() < 1e-9 * 0.06
    assert np.abs(v1 - v0).max() < 1e-9 * np.abs(v0).max()


def test_the_field_preset_refuses_a_bad_scale_or_an_unknown_argument():
    with pytest.raises(SceneError, match="scale"):
        scenes.field_fall_pipe(0.0)
    with pytest.raises(SceneError, match="pipe_lenght_m"):
        scenes.field_fall_pipe(8.0, pipe_lenght_m=3.0)
