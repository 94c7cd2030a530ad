"""The stability boundaries of docs/stability.md: the guards fire just outside and stay quiet just inside,
and the boundaries still describe the engine (the map must be rerun when the DEM changes)."""

from __future__ import annotations

import math

import pytest

from ifprs import stability
from ifprs.info import scene_info
from ifprs.scene import Scene


def _warnings(steps: int, e: float = 0.5, model: str = "hertz") -> list[str]:
    return [w for w in scene_info(Scene(stability.pair_scene(e, steps, model)))["warnings"] if "collision_resolution_steps" in w]


@pytest.mark.parametrize("e,model", [(0.5, "hertz"), (0.1, "hertz"), (0.2, "linear")])
def test_info_warns_below_the_collision_steps_boundary_and_not_at_it(e, model):
    need = stability.min_collision_steps(e, model)
    assert need is not None and need > 4
    below = _warnings(need - 1, e, model)
    assert len(below) == 1 and f"at least {need}" in below[0] and f"e = {e:g}" in below[0]
    assert _warnings(need, e, model) == []


def test_the_collision_steps_boundary_is_what_the_engine_does_at_e_one_half():
    """At the boundary the worst restitution error over the initial gaps is below 1 %; at the mapped step count
    just below it, it is not (the boundary in ifprs/data/stability.json came from these measurements)."""
    need = stability.min_collision_steps(0.5, "hertz")
    assert abs(stability.worst_pair_error(0.5, need, "hertz")) < stability.RESTITUTION_TOLERANCE
    below = max(n for n in (4, 5, 6, 7, 8, 10, 12, 14, 16, 20, 25, 30, 40) if n < need)
    assert abs(stability.worst_pair_error(0.5, below, "hertz")) >= stability.RESTITUTION_TOLERANCE


def test_the_default_collision_resolution_is_accurate_for_hertz_contacts_down_to_e_005():
    for e in (0.05, 0.1, 0.5, 0.9):
        assert stability.min_collision_steps(e, "hertz") <= 20


def test_the_viscous_number_guard_stops_the_suspension_just_past_its_limit_and_not_before():
    """The fluid-side drag map (docs/stability.md) ends where the explicit viscous term's limit does: the
    suspension's viscous number is 48 dt (nu = 1e-4 m^2/s, 5 mm cells), so dt = 20.5 ms runs and 21.5 ms is
    stopped before the step with a message naming the number, the limit and the cell."""
    from ifprs import Simulation, StabilityError

    ok = Simulation(stability.suspension_scene(0.0205, "explicit"))
    ok.step(2)
    assert ok.last_report["drag_number"] > 1.0  # past the point where `auto` would switch to semi-implicit
    bad = Simulation(stability.suspension_scene(0.0215, "explicit"))
    with pytest.raises(StabilityError, match=r"viscous number 1\.03\d* in cell .* exceeds the stability limit 1"):
        bad.step()
    assert bad.step_count == 0


@pytest.mark.parametrize("f,e,E", [(1e-3, 0.5, 6e7), (3e-3, 0.9, 6e7), (1e-3, 0.3, 6e9)])
def test_rocks_placed_overlapping_part_at_sqrt_e_times_the_hertz_release_speed(f, e, E):
    """Independent reference: the Hertz energy (8/15) E* sqrt(R*) delta^(5/2) as kinetic energy of the reduced
    mass; the damped unloading keeps the fraction e of it (measured within 0.5 % over 1e-4 to 1e-2 of d)."""
    v = stability.overlap_release(f, e=e, youngs_modulus_pa=E)
    assert v == pytest.approx(stability.release_speed(f, e, youngs_modulus_pa=E), rel=0.01)


def _overlap_warnings(f: float, E: float = 6e7) -> list[str]:
    sc = stability.pair_scene(0.5, 20, "hertz", 0.0, 0.0, 0.014, E)
    half = 0.5 * 0.014 * (1.0 - f)
    for k, z in enumerate((0.1 - half, 0.1 + half)):
        sc["particles"][k]["positions_m"] = [0.1, 0.1, z]
    return [w for w in scene_info(Scene(sc))["warnings"] if "overlap" in w]


def test_info_warns_about_an_explicit_overlap_just_past_the_release_speed_limit_and_not_before():
    # the overlap at which two 14 mm rocks (E 60 MPa, e 0.5) would part at exactly the limit
    lo, hi = 1e-5, 1e-2
    for _ in range(60):
        mid = (lo * hi) ** 0.5
        lo, hi = (mid, hi) if stability.release_speed(mid, 0.5) < stability.RELEASE_SPEED_LIMIT else (lo, mid)
    assert _overlap_warnings(0.98 * lo) == []
    w = _overlap_warnings(1.02 * hi)
    assert len(w) == 1 and "particles 0 and 1" in w[0] and "m/s" in w[0]
    # a stiffer rock throws the same overlap apart ten times faster: the warning comes sooner
    assert len(_overlap_warnings(0.98 * lo, E=6e9)) == 1


def _one_rock_in_one_cell(alpha_p: float, kernel: str = "centroid") -> dict:
    """One rock at the centre of the middle 10 mm cell of a 50 mm box of water, its
    volume ``alpha_p`` times the cell's: with the centroid kernel that is the cell's
    spread particle fraction exactly."""
    dx = 0.01
    d = dx * (6.0 * alpha_p / math.pi) ** (1.0 / 3.0)
    box = {"lower_m": [0.0, 0.0, 0.0], "upper_m": [0.05, 0.05, 0.05]}
    return {
        "name": f"one_rock_alpha{alpha_p:g}",
        "materials": [{"name": "rock", "density_kg_m3": 2650.0, "youngs_modulus_pa": 6e7, "restitution": 0.5}],
        "particles": [{"material": "rock", "placement": "explicit", "positions_m": [0.025, 0.025, 0.025], "diameters_m": [d]}],
        "fluid": {"density_kg_m3": 998.2, "kinematic_viscosity_m2_s": 1.0034e-6, "grid": {**box, "spacing_m": dx}},
        "dem": {"walls": [{"shape": "box", **box}]},
        "coupling": {"kernel": kernel},
        "time": {"dt_s": 1e-3},
    }


def test_the_packing_guard_stops_before_a_cell_needs_clamping_and_not_just_below():
    from ifprs import Simulation
    from ifprs.errors import StabilityError

    limit = 1.0 - 1e-3  # 1 - alpha_min, the engine's floor of alpha_c (crates/fvm FluidParams)
    inside = Simulation(_one_rock_in_one_cell(limit - 1e-4))
    inside.step(2)
    assert inside.last_report["max_alpha_p"] == pytest.approx(limit - 1e-4, rel=1e-9)
    assert inside.last_report["clamped_cells"] == 0
    with pytest.raises(StabilityError, match=r"alpha_c approaching packing: the spread particle fraction alpha_p = 0\.999") as e:
        Simulation(_one_rock_in_one_cell(limit + 1e-4))  # the first spreading, before the run
    msg = str(e.value)
    assert "alpha_min = 0.001" in msg and "centroid kernel" in msg and "gaussian_polynomial" in msg  # limit, value, remedy
    assert "(0.0250, 0.0250, 0.0250) m" in msg  # the cell


def test_the_packing_guard_stops_a_settling_bed_mid_run_and_keeps_the_last_good_step():
    from ifprs import Simulation
    from ifprs.errors import StabilityError

    # the packing map's bed with the centroid kernel at d_p / dx = 0.75: a cell clamps as the rocks crowd
    sim = Simulation(stability.bed_scene(0.75, "centroid"))
    with pytest.raises(StabilityError, match="alpha_c approaching packing") as e:
        for _ in range(400):
            before = (sim.step_count, sim.time, sim.particles())
            sim.step()
    assert 0 < before[0] == sim.step_count and sim.time == before[1]
    assert sim.particles().equals(before[2])  # the failing step changed nothing
    assert "d_p / dx = 0.750" in str(e.value)


def test_info_warns_where_the_packing_map_found_the_kernel_unstable_and_not_inside_its_boundary():
    bounds = stability.boundaries().get("packing_max_d_over_dx")
    assert bounds, "run scripts/stability_map.py --only packing"
    mapped = stability.boundaries()["packing_mapped_max_d_over_dx"]
    assert any(b is not None and b < mapped for b in bounds.values())  # some kernel has a boundary to pin
    for kernel, bound in bounds.items():
        if bound is None or bound >= mapped:
            continue  # no stable ratio to be inside of, or stable at every mapped ratio
        # the rock at d_p / dx just below and just above the boundary (one rock: no overlap warnings)
        for ratio, warns in ((0.99 * bound, False), (1.01 * bound, True)):
            sc = _one_rock_in_one_cell(math.pi / 6.0 * ratio**3, kernel)
            sc["fluid"]["grid"]["upper_m"] = sc["dem"]["walls"][0]["upper_m"] = [0.12, 0.12, 0.12]
            sc["particles"][0]["positions_m"] = [0.06, 0.06, 0.06]
            w = [x for x in scene_info(sc)["warnings"] if "packed-bed map" in x]
            assert bool(w) == warns, (kernel, ratio, w)
            if warns:
                assert f"d_p / dx = {1.01 * bound:.3g}" in w[0] and "docs/stability.md" in w[0]
