"""What ifprs promises a careless or hostile user (issue 19's probe, one case per item).

Item 1: outputs, callbacks and ``until`` never perturb the steps: two runs that differ
only in their output schedule are bit-identical at every common step, and
``run(until=T/2); checkpoint(); restore(); run(until=T)`` is bit for bit the
uninterrupted ``run(until=T)``. Item 4: a rerun into an output directory is refused unless ``--overwrite`` (writers:
``mode``). Item 6: careless input (paths, thread counts, numpy values, sets and strings) is an ifprs
error naming the key, never a traceback. Item 7: stability errors name the scene key to
change and a value that passes. Item 11: progress off a terminal is a plain line
every few seconds of wall time.
"""

from __future__ import annotations

import hashlib
import json
import io
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ifprs import ParquetWriter, Scene, Simulation, VTKWriter, cli, info, read_series, read_vtu
from ifprs import writers as writers_module
from ifprs.errors import OutputError, SceneError, StabilityError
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


# Item 6: ifprs errors instead of tracebacks --------------------------------------------
def explicit_rocks(positions, **group) -> dict:
    scene = rocks_in_water(fluid=False)
    scene["particles"] = [{"material": "rock", "placement": "explicit", "positions_m": positions, **group}]
    return scene


def test_info_checks_explicit_rocks_without_diameters_with_the_largest_size_they_can_draw():
    """``diameters_m`` omitted: the sizes come from the group's distribution (IndexError
    in info.overlap_warnings before); two 10 mm rocks 6 mm apart overlap by 40 %."""
    apart = explicit_rocks([0.05, 0.05, 0.05, 0.056, 0.05, 0.05], diameter={"kind": "constant", "diameter_m": 0.01})
    warnings = info.overlap_warnings(Scene(apart))
    assert len(warnings) == 1 and "overlap" in warnings[0]
    clear = explicit_rocks([0.03, 0.05, 0.05, 0.07, 0.05, 0.05], diameter={"kind": "uniform", "min_m": 0.008, "max_m": 0.012})
    assert info.overlap_warnings(Scene(clear)) == []
    assert info.largest_diameter(Scene(clear)["particles"][0]["diameter"]) == 0.012


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ifprs.cli", *args], capture_output=True, text=True)


@pytest.mark.parametrize("where", ["is a file", "under a file"])
def test_an_output_path_that_cannot_be_a_directory_is_an_output_error(tmp_path, where):
    afile = tmp_path / "taken"
    afile.write_text("not a directory")
    scene = tmp_path / "s.toml"
    Scene(rocks_in_water(n=2, fluid=False)).save(scene)
    out = afile if where == "is a file" else afile / "run"
    r = _cli("run", str(scene), "--out", str(out), "--quiet", "--until", "0.002")
    assert r.returncode == 2, r.stderr
    assert "OutputError" in r.stderr and "--out" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_an_unwritable_output_directory_is_an_output_error(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    with pytest.raises(OutputError, match="--out"):
        cli.output_directory(str(locked / "run"))


@pytest.mark.parametrize("value", ["-1", "0", "two"])
def test_a_thread_count_below_one_is_refused_naming_the_option(value):
    r = _cli("info", "--threads", value)
    assert r.returncode == 2 and "--threads" in r.stderr and "Traceback" not in r.stderr, r.stderr
    with pytest.raises(SceneError, match="threads"):
        Simulation(rocks_in_water(n=1, fluid=False), threads=int(value) if value != "two" else value)


def test_numpy_thread_counts_are_accepted():
    assert Simulation(rocks_in_water(n=1, fluid=False), threads=np.int64(1))._engine.threads == 1


@pytest.mark.parametrize("where", ["missing directory", "directory"])
def test_a_checkpoint_path_that_cannot_be_written_is_an_output_error_and_leaves_no_temporary(tmp_path, where):
    sim = Simulation(rocks_in_water(n=2, fluid=False), threads=1)
    path = tmp_path / "nowhere" / "run.ckpt" if where == "missing directory" else tmp_path
    with pytest.raises(OutputError, match="checkpoint"):
        sim.checkpoint(path)
    assert sorted(p.name for p in tmp_path.rglob("*")) == []


def test_numpy_arrays_and_scalars_are_accepted_where_numbers_and_lists_are():
    flat = [0.03, 0.05, 0.05, 0.07, 0.05, 0.05]
    as_list = Scene(explicit_rocks(flat, diameters_m=[0.01, 0.012]))
    as_numpy = Scene(explicit_rocks(np.array(flat).reshape(2, 3), diameters_m=np.array([0.01, 0.012], np.float32).astype(np.float64)))
    assert as_numpy["particles"][0]["positions_m"] == as_list["particles"][0]["positions_m"]
    scene = rocks_in_water(n=1, fluid=False)
    scene["particles"][0]["count"] = np.int64(3)
    scene["particles"][0]["diameter"] = {"kind": "constant", "diameter_m": np.float32(0.01)}
    scene["seed"] = np.uint32(9)
    s = Scene(scene)
    assert s["particles"][0]["count"] == 3 and type(s["particles"][0]["count"]) is int
    assert s["particles"][0]["diameter"]["diameter_m"] == pytest.approx(0.01) and s["seed"] == 9


@pytest.mark.parametrize(
    "key, value",
    [("gravity_m_s2", {0.0, -9.81, 1.0}), ("positions_m", "0.05, 0.05, 0.05"), ("gravity_m_s2", (g for g in (0.0, 0.0, -9.81)))],
)
def test_sets_strings_and_generators_are_not_lists(key, value):
    """A set has no order (gravity came out in arbitrary order), a string was read
    character by character: both are SceneErrors naming the key."""
    scene = explicit_rocks([0.05, 0.05, 0.05], diameters_m=[0.01])
    if key == "positions_m":
        scene["particles"][0]["positions_m"] = value
    else:
        scene[key] = value
    with pytest.raises(SceneError, match=key):
        Scene(scene)


# Item 4: runs never mix in one output directory ------------------------------------------
def test_a_rerun_into_an_output_directory_is_refused_unless_overwrite(tmp_path):
    """Runs of 20 and 7 rocks into one --out read back as 27 rows per step before."""
    big, small = tmp_path / "big.toml", tmp_path / "small.toml"
    Scene(rocks_in_water(n=20, fluid=False)).save(big)
    Scene(rocks_in_water(n=7, fluid=False)).save(small)
    out = tmp_path / "out"
    assert _cli("run", str(big), "--out", str(out), "--quiet", "--until", "0.004").returncode == 0
    again = _cli("run", str(small), "--out", str(out), "--quiet", "--until", "0.004")
    assert again.returncode == 2 and "OutputError" in again.stderr and "--overwrite" in again.stderr, again.stderr
    assert read_series(out / "parquet").column("id").to_numpy().size % 20 == 0  # untouched
    assert _cli("run", str(small), "--out", str(out), "--quiet", "--until", "0.004", "--overwrite").returncode == 0
    t = read_series(out / "parquet")
    steps = t.column("step").to_numpy()
    assert all((steps == s).sum() == 7 for s in np.unique(steps))


def test_writers_refuse_a_directory_with_snapshots_unless_told_what_to_do(tmp_path):
    scene = rocks_in_water(n=3, fluid=False)
    Simulation(scene, threads=1).run(until=0.004, progress=False, writers=[ParquetWriter(tmp_path / "p")])
    before = len(list((tmp_path / "p" / "particles").glob("part-*.parquet")))
    with pytest.raises(OutputError, match="earlier run"):
        ParquetWriter(tmp_path / "p")
    with pytest.raises(OutputError, match="mode"):
        ParquetWriter(tmp_path / "p", mode="replace")
    appended = ParquetWriter(tmp_path / "p", mode="append")
    assert appended.count == before
    fresh = ParquetWriter(tmp_path / "p", mode="overwrite")
    assert fresh.count == 0 and not list((tmp_path / "p" / "particles").glob("part-*.parquet"))


def _series_of(out: Path) -> dict:
    """Every Parquet column of a run directory and its VTK series (times and files)."""
    t = read_series(out / "parquet")
    pvd = (out / "vtk" / "particles.pvd").read_text()
    return {"columns": {c: t.column(c).to_numpy().tobytes() for c in t.column_names}, "pvd": re.findall(r'timestep="([^"]+)".*?file="([^"]+)"', pvd)}


def _resumable(tmp_path: Path, **output) -> Path:
    scene = rocks_in_water(n=7, every_s=0.002)
    scene["output"].update(formats=["parquet", "vtk"], **output)
    path = tmp_path / "scene.toml"
    Scene(scene).save(path)
    return path


def test_resume_continues_the_series_of_a_run_bit_for_bit(tmp_path):
    """`ifprs run --until 0.01` then `--resume --until 0.02` into the same --out gives the
    Parquet and VTK series of one run to 0.02 (before, --resume did not exist and a rerun
    into --out was refused or mixed two runs)."""
    scene = _resumable(tmp_path)
    whole, pieces = tmp_path / "whole", tmp_path / "pieces"
    assert _cli("run", str(scene), "--out", str(whole), "--quiet", "--threads", "1", "--until", "0.02").returncode == 0
    assert _cli("run", str(scene), "--out", str(pieces), "--quiet", "--threads", "1", "--until", "0.01").returncode == 0
    r = _cli("run", "--out", str(pieces), "--quiet", "--threads", "1", "--until", "0.02", "--resume")
    assert r.returncode == 0, r.stderr
    assert json.loads((pieces / "summary.json").read_text())["resumed_from"]["time_s"] == pytest.approx(0.01)
    assert _series_of(pieces) == _series_of(whole)
    assert len(list((pieces / "checkpoint").glob("step-*"))) == 2  # the last pair only


def test_a_run_that_died_after_its_checkpoint_resumes_to_the_uninterrupted_series(tmp_path):
    """A run that died at t = 0.013 s after its periodic checkpoint at 0.012 s: resuming drops
    the snapshots written after the checkpoint and continues the series bit for bit."""
    scene = Scene.load(_resumable(tmp_path, checkpoint_every_s=0.006))
    Simulation(scene, threads=1).run(until=0.02, progress=False, out=tmp_path / "whole")

    def die(sim):
        if sim.time > 0.013:
            raise RuntimeError("the machine went down")

    with pytest.raises(RuntimeError):
        Simulation(scene, threads=1).run(until=0.02, progress=False, out=tmp_path / "died", callbacks=[die])
    (died,) = [json.loads(f.read_text()) for f in (tmp_path / "died" / "checkpoint").glob("*.json")]
    assert died["time_s"] == pytest.approx(0.012) and read_series(tmp_path / "died").column("time_s").to_numpy().max() > 0.0135
    sim = Simulation.resume(tmp_path / "died", threads=1)
    sim.run(until=0.02, progress=False, out=tmp_path / "died")
    assert _series_of(tmp_path / "died") == _series_of(tmp_path / "whole")


def test_resume_refuses_another_scene_and_a_directory_without_checkpoint(tmp_path):
    scene = _resumable(tmp_path)
    out = tmp_path / "o"
    assert _cli("run", str(scene), "--out", str(out), "--quiet", "--until", "0.004").returncode == 0
    other = tmp_path / "other.toml"
    Scene(rocks_in_water(n=5)).save(other)
    r = _cli("run", str(other), "--out", str(out), "--quiet", "--resume")
    assert r.returncode == 2 and "not the scene of the run" in r.stderr and "particles" in r.stderr, r.stderr
    r = _cli("run", str(scene), "--out", str(tmp_path / "empty"), "--quiet", "--resume")
    assert r.returncode == 2 and "no checkpoint" in r.stderr, r.stderr
    r = _cli("run", str(scene), "--out", str(out), "--quiet", "--resume", "--overwrite")
    assert r.returncode == 2 and "choose one" in r.stderr, r.stderr


# Item 5: silent oddities -----------------------------------------------------------------
def test_an_end_time_of_zero_is_refused_naming_the_key():
    scene = rocks_in_water(n=1, fluid=False)
    scene["time"]["end_s"] = 0.0
    with pytest.raises(SceneError, match=r"time\.end_s"):
        Scene(scene)


def test_an_until_in_the_past_is_refused():
    sim = Simulation(rocks_in_water(n=1, fluid=False), threads=1).run(until=0.01, progress=False)
    with pytest.raises(SceneError, match="already at"):
        sim.run(until=0.005, progress=False)
    sim.run(until=0.01, progress=False)  # where it already stands: nothing to do, no error
    r = _cli("run", "--until", "-1", "--out", "never")
    assert r.returncode == 2 and "--until" in r.stderr and "Traceback" not in r.stderr


def test_info_warns_about_gravity_far_above_earths_and_a_flood_of_snapshots():
    scene = rocks_in_water(n=1, fluid=False)
    scene["gravity_m_s2"] = [0.0, 0.0, -1e6]
    scene["output"]["every_s"] = 1e-7
    warnings = info.oddity_warnings(Scene(scene))
    assert any("gravity_m_s2" in w and "g" in w for w in warnings), warnings
    assert any("output.every_s" in w and "snapshots" in w for w in warnings), warnings
    assert info.oddity_warnings(Scene(rocks_in_water(n=1, fluid=False))) == []


# Item 7: remedies that name the scene key and a value that passes ------------------------
def test_the_courant_error_names_the_scene_keys_and_a_step_that_passes():
    scene = rocks_in_water(n=1)
    scene["time"].update(adaptive=False, dt_s=0.5)
    scene["particles"][0]["velocity_m_s"] = [0.0, 0.0, -3.0]
    sim = Simulation(scene, threads=1)
    with pytest.raises(StabilityError) as e:
        sim.step(5)
    text = str(e.value)
    assert "time.adaptive" in text and "time.dt_s" in text and "stable_dt" not in text, text
    # the Courant number is dt times a rate of the state: the suggested step brings it to the limit
    courant = float(re.search(r"Courant number ([0-9.]+)", text).group(1))
    dt = float(re.search(r"\(dt = ([0-9.eE+-]+) s\)", text).group(1))
    dt_ok = float(re.search(r"time\.dt_s to at most ([0-9.eE+-]+) s", text).group(1))
    assert 0.99 * dt / courant <= dt_ok <= dt / courant * (1 + 1e-4), (dt_ok, dt, courant)
    # the same as attributes: the key that remedies it, the number and its limit
    assert e.value.key == "time.dt_s"
    assert e.value.value == pytest.approx(courant, rel=1e-3) and e.value.value > e.value.limit


def test_a_one_cell_grid_says_how_many_cells_it_needs():
    scene = rocks_in_water(n=1)
    scene["fluid"]["grid"] = {"lower_m": [0, 0, 0], "upper_m": BOX_M, "cells": [1, 1, 1]}
    with pytest.raises(SceneError) as e:
        Simulation(scene, threads=1)
    assert "fluid.grid" in str(e.value) and "at least 2 cells" in str(e.value) and "sign convention" not in str(e.value)


# Issue 17: the vector paths picked at run time give the same bits as the baseline build --
_HASH_SCRIPT = """
import hashlib, numpy as np, ifprs
from ifprs import scenes
sim = ifprs.Simulation(scenes.inclined_fall_pipe(angle_deg=60, n_particles=60, dx_pipe=0.015), threads=1)
sim.step(4)
h = hashlib.sha256()
for t in (sim.particles(), sim.fields()):
    for name in t.column_names:
        h.update(np.ascontiguousarray(t.column(name).to_numpy()).tobytes())
print(sim._engine.info()["simd"], h.hexdigest())
"""


def test_the_avx2_paths_and_the_baseline_build_give_the_same_bits():
    """The wheel targets baseline x86-64 and picks AVX2 row kernels at run time; both
    perform the same IEEE operations in the same order, so the state after a few steps of
    the pipe (single-precision V-cycle included) is the same bit for bit."""
    runs = {}
    for label, extra in (("detected", {}), ("baseline", {"IFPRS_NO_AVX2": "1"})):
        env = {k: v for k, v in os.environ.items() if k != "IFPRS_NO_AVX2"}
        env.update(extra)
        r = subprocess.run([sys.executable, "-c", _HASH_SCRIPT], capture_output=True, text=True, env=env)
        assert r.returncode == 0, r.stderr
        runs[label] = r.stdout.split()
    assert runs["baseline"][0] == "baseline", runs
    if runs["detected"][0] != "avx2":
        pytest.skip("this CPU has no AVX2: only the baseline path runs here")
    assert runs["detected"][1] == runs["baseline"][1]


# Item 9 (in part): VTK output honours output.forces ---------------------------------------
def test_vtk_particle_files_carry_the_force_columns_when_asked(tmp_path):
    meshio = pytest.importorskip("meshio")
    sim = Simulation(rocks_in_water(n=3), threads=1)
    sim.run(until=0.004, progress=False, writers=[VTKWriter(tmp_path / "with", forces=True), VTKWriter(tmp_path / "without")])
    forces = {c for c in sim.particles(forces=True).column_names} - {c for c in sim.particles().column_names}
    assert forces, "the coupled scene has force columns"
    with_f = meshio.read(sorted((tmp_path / "with").glob("particles_*.vtu"))[-1])
    without = meshio.read(sorted((tmp_path / "without").glob("particles_*.vtu"))[-1])
    assert forces <= set(with_f.point_data) and not forces & set(without.point_data)


def test_a_snapshot_without_particles_reads_back_with_its_columns(tmp_path):
    """meshio.read raised on the zero-particle .vtu (IndexError in its cell reader, meshio
    issue #1412); read_vtu returns zero points and every column, typed as in a full file."""
    meshio = pytest.importorskip("meshio")
    scene = _one_rock_leaving_through_x_hi()
    scene["output"] = {"every_s": 0.005}
    sim = Simulation(scene, threads=1)
    sim.run(until=0.04, progress=False, writers=[VTKWriter(tmp_path / "v")])
    files = sorted((tmp_path / "v").glob("particles_*.vtu"))
    full, empty = read_vtu(files[0]), read_vtu(files[-1])
    assert sim.particles().num_rows == 0 and full.points.shape == (1, 3)
    assert empty.points.shape == (0, 3) and not empty.cells
    assert set(empty.point_data) == set(full.point_data)
    for k, v in full.point_data.items():
        assert empty.point_data[k].dtype == v.dtype and empty.point_data[k].shape[1:] == v.shape[1:], k
    assert len(meshio.read(files[0]).points) == 1  # a file with particles still goes through meshio


# Item 2: a grid too large for the memory is a SceneError, and info's estimate is right -----
@pytest.mark.parametrize("grid", [{"spacing_m": 5e-5}, {"cells": [100000, 100000, 100000]}])
def test_a_grid_too_large_for_the_memory_is_a_scene_error_not_an_abort(grid, tmp_path):
    """Spacing 5e-5 m in a 1 m box (8e12 cells) or [1e5]^3 cells aborted the interpreter
    (SIGABRT on a failed allocation, from ifprs info too)."""
    scene = rocks_in_water(n=1)
    scene["fluid"]["grid"] = {"lower_m": [0, 0, 0], "upper_m": [1.0, 1.0, 1.0], **grid}
    path = tmp_path / "huge.toml"
    Scene(scene).save(path)
    for cmd in ("info", "run"):
        r = _cli(cmd, str(path), *(["--out", str(tmp_path / "o"), "--quiet"] if cmd == "run" else []))
        assert r.returncode == 2, (cmd, r.returncode, r.stderr[-500:])
        assert "SceneError" in r.stderr and "fluid.grid" in r.stderr and "GB" in r.stderr and "available" in r.stderr, r.stderr


# peak = VmHWM of /proc/self/status (reset by exec; getrusage's ru_maxrss is not, so a child of a
# large pytest process would report the parent's high-water mark)
_MEMORY_SCRIPT = """
import sys, json, ifprs, ifprs.info
def status_mb(key):
    for line in open("/proc/self/status"):
        if line.startswith(key):
            return int(line.split()[1]) / 1024
scene = json.loads(sys.argv[1])
base = status_mb("VmRSS")
sim = ifprs.Simulation(scene, threads=1)
sim.step(2)
peak = status_mb("VmHWM")
print(peak - base, ifprs.info.scene_info(ifprs.Scene(scene), threads=1)["predicted_memory_mb"])
"""


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="needs Linux /proc")
def test_the_memory_that_info_predicts_is_within_20_percent_of_the_peak():
    """The issue's probe: info said 144 MB where ~340 MB were used (2.4x too low)."""
    scene = rocks_in_water(n=50)
    scene["fluid"]["grid"] = {"lower_m": [0, 0, 0], "upper_m": [0.64, 0.64, 0.64], "spacing_m": 0.01}
    r = subprocess.run([sys.executable, "-c", _MEMORY_SCRIPT, json.dumps(scene)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    used, predicted = map(float, r.stdout.split())
    assert abs(predicted - used) <= 0.2 * used, (predicted, used)


# Item 5 (rest): insertion that falls short says so; a region that holds no rock is refused --
def pouring(rate_kg_s: float, region_upper=(0.09, 0.09, 0.14)) -> dict:
    scene = rocks_in_water(n=1, fluid=False)
    scene["insertion"] = [{
        "material": "rock",
        "region": {"shape": "box", "lower_m": [0.01, 0.01, 0.10], "upper_m": list(region_upper)},
        "mass_rate_kg_s": rate_kg_s,
        "diameter": {"kind": "constant", "diameter_m": ROCK_D_M},
        "velocity_m_s": [0.0, 0.0, -0.5],
    }]
    return scene


def test_an_insertion_that_cannot_keep_its_rate_is_reported_in_the_summary(tmp_path):
    """1e4 kg/s into a small box delivered 0.02 % of the mass without a word before."""
    path = tmp_path / "flood.toml"
    Scene(pouring(1e4)).save(path)
    r = _cli("run", str(path), "--out", str(tmp_path / "o"), "--quiet", "--until", "0.02")
    assert r.returncode == 0, r.stderr
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert len(summary["warnings"]) == 1 and "insertion[0]" in summary["warnings"][0], summary["warnings"]
    assert summary["insertion"][0]["delivered_kg"] < 0.01 * summary["insertion"][0]["expected_kg"]
    assert "warning: insertion[0]" in r.stderr


def test_an_insertion_that_keeps_its_rate_reports_no_shortfall():
    sim = Simulation(pouring(0.05), threads=1).run(until=0.2, progress=False)
    (rep,) = sim.insertion_report()
    assert rep["warning"] is None, rep
    assert rep["delivered_kg"] == pytest.approx(rep["expected_kg"], abs=2 * 2650 * math.pi / 6 * ROCK_D_M**3)


def test_an_insertion_region_smaller_than_a_rock_is_refused():
    with pytest.raises(SceneError, match=r"insertion\[0\]\.region"):
        Scene(pouring(0.05, region_upper=(0.09, 0.09, 0.105)))


# Item 3: particles outside the fluid grid are never coupled to its edge cells -------------
def test_a_particle_that_starts_outside_the_fluid_grid_is_a_scene_error():
    """A rock at (0.5, 0.5, 0.5) outside a 0.1 m grid got the clamped cell's alpha_f 0.476 and
    u_f 0.024 m/s before and drifted sideways."""
    scene = explicit_rocks([0.5, 0.5, 0.5], diameters_m=[0.01])
    scene["dem"]["walls"] = []
    scene["fluid"] = {"grid": {"lower_m": [0, 0, 0], "upper_m": [0.1, 0.1, 0.1], "spacing_m": 0.01}}
    with pytest.raises(SceneError, match="outside fluid.grid"):
        Simulation(scene, threads=1)


def test_a_particle_that_starts_inside_a_pipe_wall_is_a_scene_error():
    scene = explicit_rocks([0.05, 0.05, 0.05], diameters_m=[0.01])
    scene["dem"]["walls"] = []
    scene["fluid"] = {
        "grid": {"lower_m": [0, 0, 0], "upper_m": [0.1, 0.1, 0.1], "spacing_m": 0.01},
        # a pipe of radius 0.02 m along x near y = z = 0.02: the rock at its centre line's far side is in solid
        "geometry": [{"shape": "cylinder", "start_m": [0.0, 0.025, 0.025], "end_m": [0.1, 0.025, 0.025], "radius_m": 0.02}],
    }
    with pytest.raises(SceneError, match="holds no fluid"):
        Simulation(scene, threads=1)


def test_a_particle_that_leaves_the_fluid_grid_is_removed_and_counted():
    sim = Simulation(_one_rock_leaving_through_x_hi(), threads=1)
    removed = 0
    for _ in range(40):
        sim.step(1)
        removed += sim.last_report["removed"]
        if sim.particles().num_rows == 0:
            break
    assert sim.particles().num_rows == 0 and removed == 1


def _one_rock_leaving_through_x_hi(**fluid):
    scene = explicit_rocks([0.09, 0.05, 0.075], diameters_m=[0.01], velocity_m_s=[1.0, 0.0, 0.0])
    scene["dem"]["walls"] = []
    scene["gravity_m_s2"] = [0.0, 0.0, 0.0]
    scene["fluid"] = {"grid": {"lower_m": [0, 0, 0], "upper_m": BOX_M, "spacing_m": 0.01}, **fluid}
    return scene


def test_a_particle_leaving_the_fluid_grid_stops_the_run_where_the_scene_says_so(tmp_path):
    """fluid.particles_leaving = "stop": the run ends at the step boundary after the rock
    crossed x = 0.1 m, says which rock left through which face, and takes no further step
    (before, the rock sampled the clamped edge cell and the run went on)."""
    sim = Simulation(_one_rock_leaving_through_x_hi(particles_leaving="stop"), threads=1)
    sim.run(until=0.05, progress=False)
    assert sim.stopped is not None and "id 0" in sim.stopped and "x_hi" in sim.stopped, sim.stopped
    assert sim.time < 0.05
    x = sim.particles().column("x").to_numpy()
    assert x.size == 1 and x[0] > 0.1  # left during the last step, kept for the user to see
    steps = sim.step_count
    sim.run(until=0.05, progress=False)
    sim.step(3)
    assert sim.step_count == steps  # a stopped run takes no more steps
    path = tmp_path / "stop.toml"
    Scene(_one_rock_leaving_through_x_hi(particles_leaving="stop")).save(path)
    r = _cli("run", str(path), "--out", str(tmp_path / "o"), "--quiet", "--until", "0.05")
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert r.returncode == 0 and "x_hi" in summary["stopped"] and "stopped at t" in r.stderr, r.stderr


def test_the_leaving_choice_is_refused_naming_its_values():
    with pytest.raises(SceneError, match=r"fluid\.particles_leaving"):
        Scene(_one_rock_leaving_through_x_hi(particles_leaving="bounce"))


# Item 8: interrupts and kills leave whole snapshots, a summary and no temporaries ----------
def test_ctrl_c_on_the_cli_writes_the_summary_marked_interrupted_and_no_temporaries(tmp_path):
    scene = rocks_in_water(n=20, fluid=False)
    scene["output"]["every_s"] = 0.002
    path = tmp_path / "long.toml"
    Scene(scene).save(path)
    out = tmp_path / "o"
    # a test runner started in the background (`cmd &` in a script) ignores SIGINT, and a child
    # that starts with SIGINT ignored gets no KeyboardInterrupt: give the CLI the default, as a
    # terminal does
    p = subprocess.Popen([sys.executable, "-m", "ifprs.cli", "run", str(path), "--out", str(out), "--quiet", "--until", "1000"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.time() + 60
        while time.time() < deadline and len(list((out / "parquet" / "particles").glob("part-*.parquet"))) < 3:
            time.sleep(0.05)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 130, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and 0 < summary["simulated_s"] < 1000
    assert not list(out.rglob("*.tmp"))
    assert read_series(out / "parquet").num_rows % 20 == 0


def test_an_interrupt_inside_a_writer_leaves_no_temporary_and_no_half_snapshot(tmp_path, monkeypatch):
    sim = Simulation(rocks_in_water(n=3), threads=1)
    w = ParquetWriter(tmp_path / "p", fields=True)
    w.write(sim)
    real = writers_module.pq.write_table
    calls = {"n": 0}

    def interrupted_second(table, where, *a, **k):
        calls["n"] += 1
        if calls["n"] == 2:  # halfway through the second file of the second snapshot
            Path(where).write_bytes(b"half a parquet file")
            raise KeyboardInterrupt
        return real(table, where, *a, **k)

    monkeypatch.setattr(writers_module.pq, "write_table", interrupted_second)
    sim.step(1)
    with pytest.raises(KeyboardInterrupt):
        w.write(sim)
    assert not list((tmp_path / "p").rglob("*.tmp"))
    assert len(list((tmp_path / "p" / "particles").glob("*.parquet"))) == len(list((tmp_path / "p" / "fields").glob("*.parquet"))) == 1


def test_a_writer_cleans_up_after_a_killed_run_on_start(tmp_path):
    sim = Simulation(rocks_in_water(n=3), threads=1)
    w = ParquetWriter(tmp_path / "p", fields=True)
    w.write(sim)
    # what a SIGKILL can leave: a temporary, and a field part whose particle part was not renamed yet
    (tmp_path / "p" / "particles" / ".part-000001.parquet.tmp").write_bytes(b"partial")
    (tmp_path / "p" / "fields" / "part-000001.parquet").write_bytes((tmp_path / "p" / "fields" / "part-000000.parquet").read_bytes())
    again = ParquetWriter(tmp_path / "p", fields=True, mode="append")
    assert again.count == 1
    assert not list((tmp_path / "p").rglob("*.tmp"))
    assert sorted(f.name for f in (tmp_path / "p" / "fields").glob("*.parquet")) == ["part-000000.parquet"]


def test_a_graded_grid_is_judged_by_its_cells_not_by_its_finest_spacing():
    """A 1 m box of 50 mm cells refined to 0.5 mm in a 2 mm box: the finest spacing
    everywhere would be 8e9 cells, the graded grid has a few tens of thousands."""
    scene = rocks_in_water(n=1)
    scene["fluid"]["grid"] = {
        "lower_m": [0, 0, 0], "upper_m": [1.0, 1.0, 1.0], "spacing_m": 0.05,
        "refine": [{"lower_m": [0.049, 0.049, 0.049], "upper_m": [0.051, 0.051, 0.051], "spacing_m": 0.0005}],
    }
    sim = Simulation(scene, threads=1)
    assert sim._engine.info()["cells"] < 10**6


def test_an_interrupt_between_writing_and_renaming_a_snapshot_leaves_no_temporary(tmp_path, monkeypatch):
    # Ctrl-C can land after a temporary is complete and before it is renamed into place (the CI
    # run of the Ctrl-C test above once found one left that way): the writers remove it then too
    from ifprs import writers

    real_replace = os.replace

    def interrupted_replace(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(writers.os, "replace", interrupted_replace)
    with pytest.raises(KeyboardInterrupt):
        writers._atomic_write(tmp_path / "a.json", lambda p: p.write_text("{}"))
    with pytest.raises(KeyboardInterrupt):
        writers._atomic_write_all([(tmp_path / f"b{k}.parquet", lambda p: p.write_bytes(b"x")) for k in range(3)])
    calls = []

    def second_rename_interrupted(src, dst):
        calls.append(dst)
        if len(calls) == 2:
            raise KeyboardInterrupt
        real_replace(src, dst)

    monkeypatch.setattr(writers.os, "replace", second_rename_interrupted)
    with pytest.raises(KeyboardInterrupt):
        writers._atomic_write_all([(tmp_path / f"c{k}.parquet", lambda p: p.write_bytes(b"x")) for k in range(3)])
    assert not list(tmp_path.rglob("*.tmp")), sorted(p.name for p in tmp_path.iterdir())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c0.parquet"]  # the one renamed before the interrupt
