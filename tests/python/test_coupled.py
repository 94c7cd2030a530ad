"""The coupled engine: quick physics checks that run in the default suite.

The full verification cases (finer grids, all parameters) run with
``ifprs verify`` or ``pytest -m slow``; see docs/verification.md.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import ifprs
from ifprs import Simulation, StabilityError, SceneError
from ifprs.verify import cases


def test_single_rock_settles_at_the_ode_terminal_velocity_on_a_coarse_grid():
    t, w = cases.settle(0.02, end_s=0.5)
    u, err, hist = cases.settling_metrics(t, w)
    assert abs(err) < 0.02, f"terminal velocity {u} m/s, error {100 * err:.2f}%"
    assert hist < 0.02, f"history deviates by {100 * hist:.2f}% of u_t"


def _suspension(n=30, seed=4, gravity=(0.0, 0.0, -9.81), box=(0.1, 0.1, 0.2), cells=(10, 10, 20)):
    return {
        "seed": seed,
        "gravity_m_s2": list(gravity),
        "materials": [{"name": "rock"}],
        "particles": [{"material": "rock", "count": n, "region": {"shape": "box", "lower_m": [0, 0, 0], "upper_m": list(box)}, "diameter": {"kind": "uniform", "min_m": 0.008, "max_m": 0.012}}],
        "fluid": {"grid": {"lower_m": [0, 0, 0], "upper_m": list(box), "cells": list(cells)}},
        "dem": {"walls": [{"shape": "box", "lower_m": [0, 0, 0], "upper_m": list(box)}]},
        "time": {"dt_s": 2e-3},
    }


def test_every_step_balances_momentum_and_conserves_particle_volume():
    sim = Simulation(_suspension())
    for _ in range(40):
        sim.step()
        r = sim.last_report
        assert r["momentum_imbalance"] < 1e-12
        assert abs(r["volume_on_grid_m3"] - r["volume_of_particles_m3"]) <= 1e-12 * r["volume_of_particles_m3"]
        assert r["continuity_residual"] < 1e-6
    assert np.linalg.norm(r["momentum_to_fluid_n_s"]) > 0  # the particles did push the fluid


def test_a_neutrally_buoyant_particle_in_still_water_stays_at_rest():
    r = cases.zero_forcing(quick=True)
    assert r.passed, r.rows


def test_results_are_invariant_under_rotating_gravity_with_the_scene():
    """Settling along -z in a (0.1, 0.1, 0.2) box equals settling along -x in the box rotated onto x."""
    a = Simulation({**_suspension(n=1), "particles": [{"material": "rock", "placement": "explicit", "positions_m": [0.05, 0.05, 0.15], "diameters_m": [0.01]}]})
    b_scene = _suspension(n=1, gravity=(-9.81, 0.0, 0.0), box=(0.2, 0.1, 0.1), cells=(20, 10, 10))
    b_scene["particles"] = [{"material": "rock", "placement": "explicit", "positions_m": [0.15, 0.05, 0.05], "diameters_m": [0.01]}]
    b = Simulation(b_scene)
    a.step(60)
    b.step(60)
    wa = a.particles().column("w").to_numpy()[0]
    ub = b.particles().column("u").to_numpy()[0]
    assert wa < -0.1
    assert abs(wa - ub) <= 1e-6 * abs(wa), (wa, ub)


def test_strict_mode_refuses_a_kernel_narrower_than_the_threshold():
    sc = ifprs.scenes.settling_sphere(dx=0.01, gamma=0.3).to_dict()
    sc["coupling"]["strict"] = True
    with pytest.raises(SceneError, match=r"gamma d_p / dx = 0\.3.* below the threshold"):
        Simulation(sc)


def test_gamma_and_cd_factor_outside_their_range_are_scene_errors():
    for key, val, frag in (("gamma", 0.0, "coupling.gamma"), ("gamma", 50.0, "coupling.gamma")):
        sc = ifprs.scenes.settling_sphere().to_dict()
        sc["coupling"][key] = val
        with pytest.raises(SceneError, match=frag):
            Simulation(sc)
    sc = ifprs.scenes.settling_sphere().to_dict()
    sc["materials"][0]["cd_factor"] = 0.0
    with pytest.raises(SceneError, match="cd_factor"):
        Simulation(sc)


def test_a_kernel_wider_than_the_domain_is_refused():
    sc = ifprs.scenes.settling_sphere(width_m=0.05, height_m=0.3, dx=0.005, gamma=1.0, d_p=0.01).to_dict()
    with pytest.raises(SceneError, match="wider than the domain"):
        Simulation(sc)


def test_continuity_term_stays_stable_in_a_dense_bed_and_a_production_fed_sliding_layer():
    """Quick version (10^3 steps) of the continuity_stability case; the full 10^4-step case runs in `ifprs verify`.
    The sliding-layer scene starts empty and is fed by insertion, so it also covers coupled steps whose
    particles all appeared during the previous DEM advance."""
    r = cases.continuity_stability(quick=True)
    assert r.passed, r.rows


def _still_box_with_a_rock_inserted_and_one_removed():
    """A closed box of still water without gravity: one rock at rest sits in a removal box from the start and
    one rock is inserted at rest during the first steps (2.1e-3 kg at 0.5 kg/s: the first at about 4 ms)."""
    sc = _suspension(n=1, gravity=(0.0, 0.0, 0.0))
    sc["particles"] = [{"material": "rock", "placement": "explicit", "positions_m": [0.05, 0.05, 0.05], "diameters_m": [0.012]}]
    sc["insertion"] = [{"material": "rock", "region": {"shape": "box", "lower_m": [0.03, 0.03, 0.13], "upper_m": [0.07, 0.07, 0.17]},
                        "mass_rate_kg_s": 0.5, "diameter": {"kind": "constant", "diameter_m": 0.012}, "end_s": 0.006}]
    sc["removal"] = [{"region": {"shape": "box", "lower_m": [0.02, 0.02, 0.02], "upper_m": [0.08, 0.08, 0.08]}}]
    return sc


def test_inserting_and_removing_rocks_in_a_closed_box_does_not_stir_the_water():
    """A rock that appears or vanishes within one step is no volume source for the fluid (docs/verification.md,
    'Pressure pulses at insertion and removal'). Before, the closed box's projection turned its V_p / dt into a
    radial flow of order 0.1 m/s and pressure pulses of kPa; now the water, and the rocks in it, stay at rest."""
    sim = Simulation(_still_box_with_a_rock_inserted_and_one_removed())
    counts = []
    for _ in range(10):
        sim.step()
        counts.append(sim.particles().num_rows)
        assert sim.last_report["continuity_residual"] < 1e-6
    assert counts[0] == 0 and counts[-1] >= 1, counts  # the removal and an insertion did happen
    f = sim.fields()
    speed = np.sqrt(sum(f.column(c).to_numpy() ** 2 for c in ("u", "v", "w")))
    assert speed.max() < 1e-9, speed.max()
    assert np.abs(sim.particles().column("w").to_numpy()).max() < 1e-9


@pytest.mark.slow
def test_continuity_term_stays_stable_over_ten_thousand_steps():
    r = cases.continuity_stability(quick=False)
    assert r.passed, r.rows


def test_the_coupled_ifp_run_does_not_depend_on_the_thread_count():
    """Issue 7: threads are a pure speed choice. Every reduction of the engine is a
    per-slab partial combined in slab order, so one and two threads give the same
    rocks and the same water, bit for bit, on a reduced pipe with contacts."""
    from ifprs import scenes

    # 67k fluid cells: every fluid loop splits into rayon tasks (more than 16k points)
    sc = scenes.inclined_fall_pipe(angle_deg=60.0, concentration=0.025, pipe_length_m=0.72, dx_pipe=0.0075, seed=4)
    runs = []
    for threads in (1, 2):
        sim = Simulation(sc, threads=threads)
        sim.step(40)
        runs.append((sim.particles(), sim.fields(), sim.last_report))
    (p1, f1, r1), (p2, f2, r2) = runs
    assert r1["contacts"] > 0
    for c in ("x", "y", "z", "u", "v", "w", "omega_x", "omega_y", "omega_z"):
        assert np.array_equal(p1.column(c).to_numpy(), p2.column(c).to_numpy()), c
    for c in f1.schema.names:
        assert np.array_equal(f1.column(c).to_numpy(zero_copy_only=False), f2.column(c).to_numpy(zero_copy_only=False)), c


def test_phase_timers_cover_fluid_coupling_and_dem_and_grow_with_the_steps():
    from ifprs import scenes

    sim = Simulation(scenes.settling_sphere(dx=0.03, end_s=0.1))
    sim.step(2)
    a = sim.phase_times()
    sim.step(3)
    b = sim.phase_times()
    assert {"fluid.poisson solve", "coupling.spread", "coupling.sample + forces", "dem.pair contacts"} <= set(b)
    assert all(b[k] >= a[k] for k in a) and b["fluid.poisson solve"] > a["fluid.poisson solve"]
    assert "fluid.total" not in b


def test_the_force_budget_of_a_rock_at_terminal_velocity_is_drag_against_submerged_weight():
    """At terminal velocity the drag carries the submerged weight: buoyancy over drag is
    rho_f / (rho_p - rho_f) (0.604 for 2650 kg/m^3 rock in water), the added mass has
    died away, and a term switched off is exactly zero."""
    from ifprs import scenes
    from ifprs.info import force_budget

    sc = scenes.settling_sphere(dx=0.03, end_s=0.6).to_dict()
    sc["forces"]["fluid_stress"] = "off"
    sim = Simulation(sc)
    sim.run(until=0.6, progress=False)
    b = force_budget(sim.particles(forces=True))
    assert b["drag"]["max_share"] == 1.0
    assert b["buoyancy"]["max_share"] == pytest.approx(998.2 / (2650.0 - 998.2), rel=0.02)
    assert b["added_mass"]["negligible"] and b["lateral"]["max_share"] == 0.0
    assert b["pressure_viscous"]["max_share"] == 0.0


def test_info_probe_names_a_negligible_force_and_refuses_a_negative_probe(tmp_path):
    from ifprs import scenes
    from ifprs.info import budget_notes, scene_info

    sc = scenes.settling_sphere(dx=0.03, end_s=0.6)
    budget = {"added_mass": {"median_share": 0.001, "p99_share": 0.002, "max_share": 0.003, "negligible": True, "samples": 10}}
    notes = budget_notes(budget, sc, 0.5)
    assert len(notes) == 1 and "forces.added_mass = false" in notes[0] and "0.30%" in notes[0]
    with pytest.raises(SceneError, match="probe_s"):
        scene_info(sc, probe_s=-1.0)


def test_the_force_budget_of_snapshots_without_force_columns_is_a_clear_error():
    from ifprs import scenes
    from ifprs.info import force_budget

    sim = Simulation(scenes.settling_sphere(dx=0.03, end_s=0.1))
    sim.step(1)
    with pytest.raises(SceneError, match="forces=True"):
        force_budget(sim.particles())
