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
