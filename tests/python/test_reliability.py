"""What ifprs promises a careless or hostile user (issue 19's probe, one case per item).

Item 1: outputs, callbacks and ``until`` never perturb the steps: two runs that differ
only in their output schedule are bit-identical at every common step, and
``run(until=T/2); checkpoint(); restore(); run(until=T)`` is bit for bit the
uninterrupted ``run(until=T)``. Item 11: progress off a terminal is a plain line every
few seconds of wall time.
"""

from __future__ import annotations

import hashlib
import io
import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ifprs import Simulation
from ifprs.progress import Progress

BOX_M = [0.1, 0.1, 0.15]
ROCK_D_M = 0.01


def rocks_in_water(n: int = 20, seed: int = 3, dt_s: float = 2e-3, fluid: bool = True, every_s: float = 0.05) -> dict:
    """The probe's scene: ``n`` rocks of 10 mm in a 0.1 x 0.1 x 0.15 m box of water on 10 mm cells."""
    scene = {
        "seed": seed,
        "materials": [{"name": "rock", "youngs_modulus_pa": 6e7, "restitution": 0.5}],
        "particles": [
            {
                "material": "rock",
                "count": n,
                "region": {"shape": "box", "lower_m": [0.01, 0.01, 0.03], "upper_m": [0.09, 0.09, 0.14]},
                "diameter": {"kind": "constant", "diameter_m": ROCK_D_M},
                "velocity_m_s": [0.05, 0.0, -0.2],
            }
        ],
        "dem": {"walls": [{"shape": "box", "lower_m": [0, 0, 0], "upper_m": BOX_M}], "collision_resolution_steps": 12},
        "time": {"dt_s": dt_s, "end_s": 1.0},
        "output": {"every_s": every_s},
    }
    if fluid:
        scene["fluid"] = {"grid": {"lower_m": [0, 0, 0], "upper_m": BOX_M, "spacing_m": 0.01}}
    return scene


def state_hash(sim: Simulation) -> str:
    """SHA-256 of every particle column (and every fluid field), bit for bit."""
    h = hashlib.sha256()
    tables = [sim.particles()] + ([sim.fields()] if sim.scene.to_dict().get("fluid") else [])
    for t in tables:
        for name in t.column_names:
            h.update(name.encode())
            h.update(np.ascontiguousarray(t.column(name).to_numpy()).tobytes())
    return h.hexdigest()


def states_on_schedule(scene: dict, every_s: float, until_s: float) -> tuple[dict[int, str], list[float]]:
    """Runs ``scene`` to ``until_s`` with a callback every ``every_s`` simulated seconds;
    the state hash at each step the callback saw, and the times it saw."""
    sim = Simulation(scene, threads=1)
    seen: dict[int, str] = {}
    times: list[float] = []

    def record(s: Simulation) -> None:
        seen[s.step_count] = state_hash(s)
        times.append(s.time)

    sim.run(until=until_s, progress=False, callbacks=[record], every=every_s)
    seen[sim.step_count] = state_hash(sim)
    return seen, times


def assert_equal_at_common_steps(a: dict[int, str], b: dict[int, str]) -> None:
    common = sorted(set(a) & set(b))
    assert len(common) >= 2, (sorted(a), sorted(b))
    for step in common:
        assert a[step] == b[step], f"states differ at step {step}"


def test_the_output_schedule_never_changes_the_trajectory():
    """every 0.02 s against every 0.05 s (the probe: 5.7 mm apart after 1 s before the fix):
    bit-identical at every common step, and the two runs end on the same step."""
    scene = rocks_in_water()
    a, ta = states_on_schedule(scene, 0.02, 0.3)
    b, tb = states_on_schedule(scene, 0.05, 0.3)
    assert_equal_at_common_steps(a, b)
    assert max(a) == max(b)
    # outputs fire at the first step boundary at or after each multiple, at the step's actual time
    dt = scene["time"]["dt_s"]
    for times, every in ((ta, 0.02), (tb, 0.05)):
        for k, t in enumerate(times[:-1], start=1):
            assert k * every - 1e-9 <= t < k * every + dt + 1e-9, (k, t)


def test_an_until_restart_continues_bit_for_bit(tmp_path):
    """run(until=T/2); checkpoint; restore; run(until=T) is the uninterrupted run(until=T),
    with T/2 not a multiple of the step."""
    scene = rocks_in_water()
    straight = Simulation(scene, threads=1).run(until=0.2, progress=False)
    first = Simulation(scene, threads=1).run(until=0.1013, progress=False)
    assert first.time >= 0.1013
    resumed = Simulation.restore(first.checkpoint(tmp_path / "half.ifprs-checkpoint"), threads=1)
    resumed.run(until=0.2, progress=False)
    assert resumed.step_count == straight.step_count and resumed.time == straight.time
    assert state_hash(resumed) == state_hash(straight)


def test_run_in_pieces_takes_the_steps_of_one_run():
    """Stopping at arbitrary times (here 0.0371, 0.05, 0.0999) does not change the steps."""
    scene = rocks_in_water(n=8)
    one = Simulation(scene, threads=1).run(until=0.12, progress=False)
    pieces = Simulation(scene, threads=1)
    for t in (0.0371, 0.05, 0.0999, 0.12):
        pieces.run(until=t, progress=False)
    assert pieces.step_count == one.step_count
    assert state_hash(pieces) == state_hash(one)


def test_exact_runs_end_on_the_asked_time_without_a_sliver_step():
    """exact=True lands on ``until`` (the last steps at least half a step long)."""
    sim = Simulation(rocks_in_water(n=4), threads=1)
    sim.run(until=0.0371, progress=False, exact=True)
    assert sim.time == 0.0371
    assert sim.last_report["dt_s"] >= 0.5 * 2e-3 * (1 - 1e-9)
    plain = Simulation(rocks_in_water(n=4), threads=1).run(until=0.0371, progress=False)
    assert plain.time > 0.0371 and plain.time - 0.0371 < 2e-3


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    n=st.integers(min_value=1, max_value=12),
    seed=st.integers(min_value=0, max_value=2**31),
    dt_s=st.sampled_from([5e-4, 1e-3, 2e-3]),
    fluid=st.booleans(),
    every=st.lists(st.floats(min_value=0.003, max_value=0.05, allow_nan=False), min_size=2, max_size=2),
)
def test_any_output_schedule_leaves_the_state_at_common_steps_bit_identical(n, seed, dt_s, fluid, every):
    scene = rocks_in_water(n=n, seed=seed, dt_s=dt_s, fluid=fluid)
    a, _ = states_on_schedule(scene, every[0], 0.06)
    b, _ = states_on_schedule(scene, every[1], 0.06)
    common = set(a) & set(b)
    assert max(a) == max(b) and max(a) in common
    for step in common:
        assert a[step] == b[step], f"states differ at step {step}"


def test_landing_on_each_output_time_would_change_the_state():
    """The comparison above can fail: shortening steps to land on every output time (the
    engine's behaviour before the fix, still available as ``land_at``) changes the state."""
    scene = rocks_in_water(n=8)
    free = Simulation(scene, threads=1).run(until=0.1, progress=False)
    landed = Simulation(scene, threads=1)
    for k in range(1, 8):
        t = k * 0.0137
        landed._engine.advance(2**62, t, math.inf, t)
    landed.run(until=0.1, progress=False)
    assert state_hash(landed) != state_hash(free)


# Item 11: progress in a log -------------------------------------------------------------
class _Log(io.StringIO):
    def isatty(self) -> bool:
        return False


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_off_a_terminal_writes_plain_lines_every_few_seconds():
    """Off a terminal no carriage returns: one line at the start, then one per
    ``log_interval_s`` of wall time however often the run redraws, and one at the end
    (the 2 s demo put ~1,000 carriage-return updates into a log file before)."""
    log = _Log()
    bar = Progress(0.0, 1.0, stream=log, log_interval_s=3600.0)
    for k in range(1000):
        bar.update(k / 1000, k)
    bar.close(1.0, 1000)
    text = log.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert len(lines) == 2 and "0.0%" in lines[0] and "100.0%" in lines[1], lines


def test_progress_in_a_terminal_redraws_one_bar():
    term = _Terminal()
    bar = Progress(0.0, 1.0, stream=term, min_interval_s=0.0)
    for k in range(5):
        bar.update(k / 5, k)
    bar.close(1.0, 5)
    text = term.getvalue()
    assert text.count("\r") == 6 and text.count("\n") == 1
