"""The DEM from Python: build a scene, step it, read particles back as Arrow."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import ifprs
from ifprs import SceneError, Simulation

COLUMNS = ["id", "x", "y", "z", "u", "v", "w", "omega_x", "omega_y", "omega_z", "diameter", "density"]
BOX = {"shape": "box", "lower_m": [0.0, 0.0, 0.0], "upper_m": [0.2, 0.2, 0.6]}


def box_scene(n: int, d_min: float, d_max: float, seed: int = 1, density: float = 2650.0) -> dict:
    return {
        "seed": seed,
        "materials": [{"name": "rock", "density_kg_m3": density, "youngs_modulus_pa": 6e7, "restitution": 0.5}],
        "particles": [
            {
                "material": "rock",
                "count": n,
                "region": {"shape": "box", "lower_m": [0.0, 0.0, 0.05], "upper_m": [0.2, 0.2, 0.55]},
                "diameter": {"kind": "uniform", "min_m": d_min, "max_m": d_max} if d_max > d_min else {"kind": "constant", "diameter_m": d_min},
            }
        ],
        "dem": {"walls": [BOX]},
        "time": {"dt_s": 1e-3},
    }


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    n=st.integers(min_value=1, max_value=120),
    d_min=st.floats(min_value=0.006, max_value=0.014),
    spread=st.floats(min_value=1.0, max_value=1.5),
    steps=st.integers(min_value=1, max_value=40),
    seed=st.integers(min_value=0, max_value=2**32),
)
def test_stepped_particles_come_back_as_an_arrow_table_inside_the_walls(n, d_min, spread, steps, seed):
    sim = Simulation(box_scene(n, d_min, d_min * spread, seed), threads=1)
    sim.step(steps)
    t = sim.particles()
    assert isinstance(t, pa.Table)
    assert t.column_names[: len(COLUMNS)] == COLUMNS
    assert t.num_rows == n
    assert t.schema.field("id").type == pa.uint64()
    assert all(t.schema.field(c).type == pa.float64() for c in COLUMNS[1:])
    assert t.schema.field("x").metadata[b"unit"] == b"m"
    assert t.schema.field("u").metadata[b"unit"] == b"m/s"
    ids = t.column("id").to_numpy()
    assert len(np.unique(ids)) == n
    x, y, z = (t.column(c).to_numpy() for c in "xyz")
    d = t.column("diameter").to_numpy()
    r = 0.5 * d
    # inside the box within 1% of a radius (soft contact overlap)
    tol = 0.01 * r
    assert np.all(x - r >= -tol) and np.all(x + r <= 0.2 + tol)
    assert np.all(y - r >= -tol) and np.all(y + r <= 0.2 + tol)
    assert np.all(z - r >= -tol)
    assert np.all(np.isfinite(t.column("w").to_numpy()))
    assert np.all((d >= d_min * (1 - 1e-12)) & (d <= d_min * spread * (1 + 1e-12)))
    md = t.schema.metadata
    assert int(md[b"step"]) == steps
    assert float(md[b"time_s"]) == pytest.approx(steps * 1e-3)
    assert md[b"scene_hash"].decode() == sim.scene.hash()


def test_snapshot_shares_engine_memory_and_survives_later_steps():
    sim = Simulation(box_scene(50, 0.01, 0.01), threads=1)
    sim.step(2)
    t = sim.particles()
    for name in ("x", "z", "diameter", "id"):
        buf_addr = t.column(name).chunk(0).buffers()[1].address
        assert buf_addr == sim._engine.particle_column_address(name), name
    z_before = t.column("z").to_numpy().copy()
    sim.step(50)  # the engine copies on write: the old snapshot keeps its values
    assert np.array_equal(t.column("z").to_numpy(), z_before)
    assert not np.array_equal(sim.particles().column("z").to_numpy(), z_before)


def test_same_seed_gives_the_same_run_and_thread_count_does_not_matter():
    a = Simulation(box_scene(80, 0.008, 0.012, seed=3), threads=1)
    b = Simulation(box_scene(80, 0.008, 0.012, seed=3), threads=2)
    a.step(60)
    b.step(60)
    for c in ("x", "y", "z", "u", "v", "w", "omega_x"):
        assert np.array_equal(a.particles().column(c).to_numpy(), b.particles().column(c).to_numpy()), c


@pytest.mark.parametrize(
    "change, fragment",
    [
        ({"particles": [{"material": "rock", "placement": "explicit", "positions_m": [0.1, 0.1, 0.1], "diameters_m": [0.0]}]}, "diameters_m[0]"),
        ({"materials": [{"name": "rock", "density_kg_m3": -1.0}]}, "density_kg_m3"),
        ({"materials": [{"name": "rock", "youngs_modulus_pa": 0.0}]}, "youngs_modulus_pa"),
        ({"materials": [{"name": "rock", "normal_stiffness_n_m": -3.0}]}, "normal_stiffness_n_m"),
        ({"particles": [{"material": "rock", "placement": "explicit", "positions_m": [0.1, 0.1, 0.1, 0.105, 0.1, 0.1], "diameters_m": [0.014, 0.014]}]}, "overlap"),
        ({"particles": [{"material": "rock", "placement": "explicit", "positions_m": [0.5, 0.1, 0.1], "diameters_m": [0.014]}]}, "outside wall 0"),
    ],
)
def test_bad_input_raises_a_scene_error_naming_the_problem(change, fragment):
    scene = {"materials": [{"name": "rock"}], "dem": {"walls": [BOX]}}
    scene.update(change)
    with pytest.raises(SceneError, match=None) as info:
        Simulation(scene).step(1)
    assert fragment in str(info.value)


def test_a_fixed_dem_step_above_the_collision_resolution_is_refused():
    scene = box_scene(5, 0.014, 0.014)
    scene["dem"]["dt_s"] = 1e-3
    sim = Simulation(scene)
    with pytest.raises(SceneError, match=r"dt_fixed = 0\.001 s is larger than the collision resolution allows"):
        sim.step(1)
    assert sim.step_count == 0 and sim.time == 0.0


def test_overfull_random_placement_reports_how_many_fit():
    with pytest.raises(SceneError, match=r"particles\[0\]: could only place"):
        Simulation(box_scene(20000, 0.014, 0.014))
