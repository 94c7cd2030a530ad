"""An inflow face in a scene (issue 20: water pumped into the top of the pipe):
fluid.grid.boundaries.<face> = "inflow" with fluid.grid.inflow_m_s.<face>. The
fluid crate verifies the mass balance to round-off (crates/fvm/tests/inflow.rs);
here: the same plug flow through the scene and the engine, a rock carried up by
it, and the refusals with the key named."""

from __future__ import annotations

import numpy as np
import pytest

from ifprs import Simulation
from ifprs.errors import SceneError

U = 0.15  # m/s, upwards


def plug_scene(rock: bool = False) -> dict:
    sides = {f: "free_slip" for f in ("x_lo", "x_hi", "y_lo", "y_hi")}
    sc = {
        "materials": [{"name": "rock", "density_kg_m3": 1010.0}],
        "fluid": {
            "grid": {
                "lower_m": [0.0, 0.0, 0.0],
                "upper_m": [0.1, 0.1, 0.3],
                "cells": [8, 8, 24],
                "boundaries": {**sides, "z_lo": "inflow", "z_hi": "open"},
                "inflow_m_s": {"z_lo": [0.0, 0.0, U]},
            }
        },
        "time": {"dt_s": 2e-3},
    }
    if rock:
        # a light rock (1010 kg/m^3: it settles at about 0.05 m/s in still water) in an upward stream of 0.15 m/s
        sc["particles"] = [{"material": "rock", "placement": "explicit", "positions_m": [0.05, 0.05, 0.1], "diameters_m": [0.01]}]
    return sc


def test_water_let_in_at_the_bottom_of_a_free_slip_box_rises_as_a_uniform_plug():
    sim = Simulation(plug_scene(), threads=1)
    sim.step(20)
    w = sim.fields().column("w").to_numpy()
    assert np.allclose(w, U, rtol=0, atol=1e-9 * U), (w.min(), w.max())


def test_a_light_rock_is_carried_up_by_the_inflow():
    sim = Simulation(plug_scene(rock=True), threads=1)
    sim.run(until=0.5, progress=False)
    z = sim.particles().column("z").to_numpy()[0]
    w = sim.particles().column("w").to_numpy()[0]
    assert z > 0.1 + 0.02 and w > 0.05, (z, w)  # it rose with the stream, slower than the water


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (lambda g: g["inflow_m_s"].clear(), r"fluid\.grid\.inflow_m_s\.z_lo"),
        (lambda g: g["inflow_m_s"].update(x_lo=[0.1, 0.0, 0.0]), r"fluid\.grid\.inflow_m_s\.x_lo"),
        (lambda g: g["boundaries"].update(z_hi="no_slip"), r"fluid\.grid\.boundaries"),
    ],
)
def test_an_inflow_without_its_velocity_or_without_an_open_face_is_refused(edit, key):
    sc = plug_scene()
    edit(sc["fluid"]["grid"])
    with pytest.raises(SceneError, match=key):
        Simulation(sc, threads=1)


def test_the_fall_pipe_preset_with_water_pumped_into_its_top_carries_it_down_the_whole_pipe():
    from ifprs import scenes

    sc = scenes.inclined_fall_pipe(n_particles=0, dx_pipe=0.015, dx_tank=0.03, top_inflow_m_s=0.1).replace(particles=[])
    assert sc["fluid"]["grid"]["boundaries"]["z_hi"] == "inflow" and sc["fluid"]["grid"]["boundaries"]["x_hi"] == "open"
    sim = Simulation(sc, threads=2)
    sim.step(3)
    f = sim.fields()
    x, y, z, w, ff = (f.column(c).to_numpy() for c in ("x", "y", "z", "w", "fluid_fraction"))
    # the volume rate down the pipe (cell-centred velocities over a cross-section) is the same at every height
    # above the tank: none of the water leaks away before it (a section inside the tank, below 0.36 m, would
    # also count the tank's return flow around the pipe wall)
    top = sc["fluid"]["geometry"][1]["upper_m"][2]
    assert top == pytest.approx(0.36)
    q = [float((w * ff)[(np.abs(z - h) < 0.008) & (np.hypot(x, y) < 0.07)].sum() * 0.015**2) for h in (2.8, 2.0, 1.0, top + 0.09)]
    assert q[0] < -0.9 * 0.1 * np.pi * 0.06**2, q
    assert np.allclose(q, q[0], rtol=1e-6, atol=0), q
    with pytest.raises(SceneError, match="top_inflow_m_s"):
        scenes.inclined_fall_pipe(top_inflow_m_s=-1.0)
