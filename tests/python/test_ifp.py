"""The inclined-fall-pipe preset against the thesis's set-up (table 5.6, figures 5.7-5.8)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ifprs import Simulation, scenes
from ifprs.errors import SceneError
from ifprs.cli import main as cli_main
from ifprs.info import scene_info

# Thesis table 5.6 and section 5.3 (pipe of 120 mm inner diameter, 2.88 m long).
TABLE_5_6 = {
    "fluid.density_kg_m3": 998.2,
    "fluid.kinematic_viscosity_m2_s": 1.0035e-6,
    "materials[0].density_kg_m3": 2650.0,
    "particles[0].diameter.diameter_m": 0.014,
    "coupling.gamma": 1.0,
    "materials[0].cd_factor": 3.0,
    "time.dt_s": 2e-3,
    "fluid.grid.refine[0].spacing_m": 0.0075,
    "fluid.grid.spacing_m": 0.030,
    "dem.walls[0].radius_m": 0.06,
    "particles[0].count": 550,
}


@pytest.fixture(scope="module")
def info():
    return scene_info(scenes.inclined_fall_pipe(angle_deg=60))


def test_preset_resolves_to_the_parameters_of_thesis_table_5_6(info):
    p = info["parameters"]
    for key, want in TABLE_5_6.items():
        assert p[key] == pytest.approx(want, rel=1e-12), key
    assert p["dem.walls[0].end_m"][2] - p["dem.walls[0].start_m"][2] == pytest.approx(2.88)
    assert p["dem.walls[0].cap_end"] and not p["dem.walls[0].cap_start"]  # closed top, open mouth
    # pipe cells 7.5 mm (graded faces may shave a little), tank cells at most 30 mm
    assert 0.0070 < info["min_spacing_m"] <= 0.0075
    # the pipe is 16 cells across and the 14 mm rock at gamma 1 is above the kernel threshold
    assert info["gamma_dp_over_dx_min"] > info["gamma_ratio_threshold"]
    assert not info["warnings"]


def test_angle_is_set_by_rotating_gravity_and_the_grid_stays_the_same():
    a, b = (scene_info(scenes.inclined_fall_pipe(angle_deg=x)) for x in (30.0, 90.0))
    assert a["grid_shape"] == b["grid_shape"] and a["fluid_cells"] == b["fluid_cells"]
    for ang, inf in ((30.0, a), (90.0, b)):
        g = inf["parameters"]["gravity_m_s2"]
        assert math.hypot(*g) == pytest.approx(9.81)
        # the pipe axis is +z: the downward component along it is g sin(angle)
        assert -g[2] == pytest.approx(9.81 * math.sin(math.radians(ang)), abs=1e-12)


@pytest.mark.parametrize("n, conc", [(275, 0.0125), (550, 0.025)])
def test_275_and_550_particles_are_the_thesis_volume_concentrations(n, conc):
    """The thesis's 1.25 % and 2.5 % are rounded: 275 and 550 rocks of 14 mm fill 1.21 % and 2.43 %
    of the pipe; `concentration=` gives the exact count (283 and 567)."""
    sc = scenes.inclined_fall_pipe(concentration=conc)
    pipe = sc["dem"]["walls"][0]
    v_pipe = math.pi * pipe["radius_m"] ** 2 * (pipe["end_m"][2] - pipe["start_m"][2])
    v_p = math.pi / 6 * sc["particles"][0]["diameter"]["diameter_m"] ** 3
    assert n * v_p / v_pipe == pytest.approx(conc, rel=0.03)
    assert sc["particles"][0]["count"] == round(conc * v_pipe / v_p)


def test_ifprs_info_prints_the_resolved_parameters(tmp_path, capsys):
    f = tmp_path / "ifp.toml"
    f.write_text(scenes.inclined_fall_pipe().to_toml())
    assert cli_main(["info", str(f)]) == 0
    out = capsys.readouterr().out
    for key in ("fluid.kinematic_viscosity_m2_s", "particles[0].diameter.diameter_m", "coupling.gamma", "materials[0].cd_factor", "time.dt_s", "dem_substeps_per_step", "predicted_memory_mb"):
        assert key in out, key
    assert "1.0035e-06 m^2/s" in out


@pytest.mark.slow
def test_random_placement_clusters_and_lattice_placement_stays_even_in_a_reduced_pipe():
    """Thesis figures 5.13-5.14 and 7.1.1 on a reduced scene (1.44 m pipe at 60 deg, 2.5 % of
    14 mm rocks, 15 mm cells), by the occupied-extent index of dispersion of the axial density:
    at the start both placements are sub-Poisson (< 1; the lattice far below); after 1.1 s the
    randomly placed rocks have formed clusters (index >= 1.5, at least twice the lattice's).
    The full-resolution comparison is `scripts/placement_clusters.py` (docs/results.md)."""
    tr, dr = _placement_series("random")
    tl, dl = _placement_series("lattice")
    early, late = tr <= 1.0 + 1e-9, tr > 1.05
    assert dr[early].mean() < 1.0 and dl[early].mean() < 0.5 * dr[early].mean(), (dr, dl)
    assert dr[late].mean() >= 1.5, dr
    assert dr[late].mean() >= 2.0 * dl[late].mean(), (dr, dl)


def _placement_series(placement):
    import numpy as np

    from ifprs import Simulation, analysis

    L = 1.44
    n = int(round(0.025 * math.pi * 0.06**2 * L / (math.pi / 6 * 0.014**3)))
    scene = scenes.inclined_fall_pipe(angle_deg=60, n_particles=n, placement=placement, pipe_length_m=L, dx_pipe=0.015, dx_tank=0.045, tank_width_m=0.27, tank_below_m=0.27, tank_above_m=0.09)
    sim = Simulation(scene)
    geom = analysis.PipeGeometry.of(scene)
    t, di = [], []
    while sim.time < 1.6 - 1e-9:
        sim.step(50)
        t.append(sim.time)
        di.append(analysis.occupied_dispersion_index(sim.particles(), geom))
    return np.array(t), np.array(di)


def test_default_scene_is_the_thesis_pipe_on_a_coarse_grid():
    sc = scenes.default_scene()
    assert sc["name"].startswith("ifp_60deg")
    assert sc["particles"][0]["count"] == 550
    assert sc["fluid"]["grid"]["refine"][0]["spacing_m"] == 0.015
    assert sc["dem"]["walls"][0]["radius_m"] == 0.06 and sc["dem"]["walls"][0]["end_m"][2] == 2.88
    assert sc["output"]["fields"] and sc["output"]["fields_slice"] == "y0"
    g = sc["gravity_m_s2"]
    assert math.degrees(math.atan2(-g[2], -g[0])) == pytest.approx(60.0)


def test_ifprs_run_of_a_pipe_scene_writes_its_summary_and_pictures(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    import json

    d = scenes.inclined_fall_pipe(angle_deg=60, n_particles=40, pipe_length_m=0.6, dx_pipe=0.02, dx_tank=0.04, tank_width_m=0.24, tank_below_m=0.16, tank_above_m=0.08, end_s=0.1).to_dict()
    d["output"].update(fields=True, fields_slice="y0", every_s=0.02)
    from ifprs.scene import Scene

    f = tmp_path / "pipe.toml"
    Scene(d).save(f)
    assert cli_main(["run", str(f), "--out", str(tmp_path / "o"), "--quiet", "--threads", "1"]) == 0
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    p = s["pipe"]
    for k in ("mean_speed_m_s", "production_kg_s", "clusters", "flow_class", "dispersion_index"):
        assert k in p
    pics = sorted(x.name for x in (tmp_path / "o" / "pictures").glob("*.png"))
    assert "speed_bands.png" in pics and any(x.endswith("_speed.png") for x in pics) and any(x.endswith("_id.png") for x in pics)
    out = capsys.readouterr().out
    assert "pipe:" in out and "picture:" in out
    # the fluid snapshot is the mid-plane slice only
    import pyarrow.parquet as pq

    fields = pq.read_table(next((tmp_path / "o" / "parquet" / "fields").glob("*.parquet")))
    assert len(set(fields.column("y").to_pylist())) == 1


def test_several_rock_sizes_share_the_rock_volume_equally_and_a_gradation_fills_the_same_volume():
    pipe_vol = math.pi * 0.06**2 * 2.88
    sc = scenes.inclined_fall_pipe(concentration=0.025, sizes_m=[0.010, 0.014, 0.018], dx_pipe=0.015)
    groups = sc["particles"]
    assert [g["diameter"]["diameter_m"] for g in groups] == [0.010, 0.014, 0.018]
    for g in groups:  # a third of 2.5 % of the pipe each, to the nearest rock
        v = math.pi / 6 * g["diameter"]["diameter_m"] ** 3
        assert abs(g["count"] * v - 0.025 * pipe_vol / 3) <= 0.5 * v
    assert [g["count"] for g in groups] == [518, 189, 89]
    # a uniform 10-18 mm gradation: the count from its mean volume pi/6 (b^4 - a^4) / (4 (b - a))
    sc = scenes.inclined_fall_pipe(concentration=0.025, diameter={"kind": "uniform", "min_m": 0.010, "max_m": 0.018}, dx_pipe=0.015)
    (g,) = sc["particles"]
    mean_v = math.pi / 6 * (0.018**4 - 0.010**4) / (4 * 0.008)
    assert g["count"] == round(0.025 * pipe_vol / mean_v)
    # fed: the production split equally among the sizes
    fed = scenes.inclined_fall_pipe(production_kg_s=0.3, sizes_m=[0.010, 0.018], dx_pipe=0.015)
    assert [i["mass_rate_kg_s"] for i in fed["insertion"]] == pytest.approx([0.15, 0.15])
    # the analysis's nominal size is the middle of all groups' range
    from ifprs import analysis as an

    assert an.PipeGeometry.of(scenes.inclined_fall_pipe(concentration=0.025, sizes_m=[0.010, 0.014, 0.018], dx_pipe=0.015)).rock_diameter_m == pytest.approx(0.014)
    # the rocks are placed without overlap across the groups, and the scene runs
    sim = Simulation(scenes.inclined_fall_pipe(concentration=0.01, sizes_m=[0.010, 0.018], dx_pipe=0.015), threads=2)
    p = sim.particles()
    xyz = np.c_[p.column("x").to_numpy(), p.column("y").to_numpy(), p.column("z").to_numpy()]
    r = 0.5 * p.column("diameter").to_numpy()
    assert sorted(set(np.round(2 * r, 6))) == [0.010, 0.018]
    gap = np.linalg.norm(xyz[:, None, :] - xyz[None, :, :], axis=-1) - (r[:, None] + r[None, :])
    np.fill_diagonal(gap, np.inf)
    assert gap.min() >= -1e-12
    sim.step(2)
    with pytest.raises(SceneError, match="sizes_m"):
        scenes.inclined_fall_pipe(sizes_m=[0.01, 0.2])
    with pytest.raises(SceneError, match="placement"):
        scenes.inclined_fall_pipe(sizes_m=[0.01, 0.014], placement="lattice")
