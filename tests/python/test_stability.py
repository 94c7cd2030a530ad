"""The stability boundaries of docs/stability.md: the guards fire just outside and stay quiet just inside,
and the boundaries still describe the engine (the map must be rerun when the DEM changes)."""

from __future__ import annotations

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
