"""Sweeps: a local Dask cluster of two workers, one case failing on purpose."""

from __future__ import annotations

import json
import subprocess
import sys

import pyarrow.parquet as pq
import pytest

pytest.importorskip("dask.distributed")

from ifprs.errors import SceneError
from ifprs.sweep import cases, check_sweep, run_sweep, select_cases


def test_grid_and_extras_expand_to_the_cartesian_product_plus_extras():
    spec = check_sweep({"preset": "pipe_pour", "grid": {"angle_deg": [30, 60], "n_particles": [10, 20]}, "extra": [{"angle_deg": 90}], "fixed": {"end_s": 0.1}})
    cs = cases(spec)
    assert len(cs) == 5 and all(c["end_s"] == 0.1 for c in cs)
    assert cs[-1]["angle_deg"] == 90


def test_a_bad_sweep_file_names_the_key():
    with pytest.raises(SceneError, match="unknown key 'grids'"):
        check_sweep({"preset": "pipe_pour", "grids": {}})
    with pytest.raises(SceneError, match="not a preset"):
        check_sweep({"preset": "no_such_preset"})


def test_two_worker_sweep_keeps_good_results_and_reports_the_failed_case(tmp_path):
    spec = check_sweep(
        {
            "name": "tiny",
            "preset": "pipe_pour",
            "output": str(tmp_path / "out"),
            "until_s": 0.02,
            "fixed": {"length_m": 0.3, "end_s": 0.02},
            "grid": {"n_particles": [5, 8]},
            # 10^5 particles do not fit in a 0.3 m pipe: placement fails with a SceneError
            "extra": [{"n_particles": 100000}],
        }
    )
    table = run_sweep(spec, n_workers=2)
    rows = {json.loads(r["params"])["n_particles"]: r for r in table.to_pylist()}
    assert rows[5]["status"] == "ok" and rows[8]["status"] == "ok"
    assert rows[100000]["status"] == "failed" and "could only place" in rows[100000]["error"]
    assert rows[5]["simulated_s"] == pytest.approx(0.02)
    t = pq.read_table(tmp_path / "out" / "summary.parquet")
    assert t.num_rows == 3
    assert (tmp_path / "out" / rows[8]["case"] / "parquet" / "particles").is_dir()
    # a sweep resumes by case: no case keeps a checkpoint unless the sweep says so
    assert not (tmp_path / "out" / rows[8]["case"] / "checkpoint").exists()


def test_a_sweep_with_checkpoints_keeps_each_cases_last_checkpoint(tmp_path):
    from ifprs import Simulation

    spec = check_sweep({"name": "ck", "preset": "pipe_pour", "output": str(tmp_path / "out"), "until_s": 0.01, "checkpoints": True, "fixed": {"length_m": 0.3, "end_s": 0.01}, "grid": {"n_particles": [5]}})
    (row,) = run_sweep(spec, n_workers=1).to_pylist()
    sim = Simulation.resume(tmp_path / "out" / row["case"], threads=1)
    assert row["status"] == "ok" and sim.step_count == row["steps"]


def test_resumed_sweep_reruns_only_the_failed_and_missing_cases(tmp_path):
    spec = check_sweep(
        {
            "name": "resume",
            "preset": "pipe_pour",
            "output": str(tmp_path / "out"),
            "until_s": 0.01,
            "fixed": {"length_m": 0.3, "end_s": 0.01},
            "grid": {"n_particles": [5, 100000]},
        }
    )
    first = {json.loads(r["params"])["n_particles"]: r for r in run_sweep(spec, n_workers=1).to_pylist()}
    assert first[5]["status"] == "ok" and first[100000]["status"] == "failed"
    # a third case added later; the finished one must not run again
    spec["grid"]["n_particles"].append(6)
    second = {json.loads(r["params"])["n_particles"]: r for r in run_sweep(spec, n_workers=1, resume=True).to_pylist()}
    assert set(second) == {5, 6, 100000}
    assert second[5]["wall_s"] == first[5]["wall_s"]  # the row kept, not a new run
    assert second[6]["status"] == "ok" and second[100000]["status"] == "failed"
    assert pq.read_table(tmp_path / "out" / "summary.parquet").num_rows == 3


def test_cli_sweep_exits_non_zero_and_names_the_failed_scene(tmp_path):
    f = tmp_path / "sweep.toml"
    f.write_text(
        f'name = "cli"\npreset = "pipe_pour"\noutput = "{tmp_path / "o"}"\nuntil_s = 0.01\n[fixed]\nlength_m = 0.3\n[grid]\nn_particles = [4, 100000]\n'
    )
    r = subprocess.run([sys.executable, "-m", "ifprs.cli", "sweep", str(f), "--workers", "2"], capture_output=True, text=True)
    assert r.returncode == 1
    assert "n_particles=100000" in r.stderr and "could only place" in r.stderr
    assert "2 cases, 1 failed" in r.stdout


def test_only_filters_select_by_value_and_exclude_with_not_equal():
    spec = check_sweep({"preset": "inclined_fall_pipe", "grid": {"angle_deg": [60.0, 75.0], "cd_factor": [1.0, 3.0]}, "extra": [{"angle_deg": 75.0, "cd_factor": 3.0, "gamma": 3.0}]})
    todo = cases(spec)
    sel = select_cases(todo, ["angle_deg=75", "cd_factor=3"])
    assert sel == [{"angle_deg": 75.0, "cd_factor": 3.0}, {"angle_deg": 75.0, "cd_factor": 3.0, "gamma": 3.0}]
    assert select_cases(todo, ["angle_deg=75", "cd_factor=3", "gamma!=3"]) == [{"angle_deg": 75.0, "cd_factor": 3.0}]
    with pytest.raises(SceneError, match="no case sets 'dx'"):
        select_cases(todo, ["dx=1"])
    with pytest.raises(SceneError, match="KEY=VALUE"):
        select_cases(todo, ["angle_deg"])


def test_preset_sweep_dotted_keys_set_scene_values_and_plain_keys_stay_preset_arguments():
    from ifprs import scenes
    from ifprs.sweep import build_scene

    spec = check_sweep({"preset": "inclined_fall_pipe", "fixed": {"n_particles": 10}})
    plain = build_scene(spec, {"n_particles": 10})
    assert plain.hash() == scenes.inclined_fall_pipe(n_particles=10).hash()  # no dotted key: the preset's scene as is
    tuned = build_scene(spec, {"n_particles": 10, "fluid.pressure_tolerance": 1e-4})
    assert tuned["fluid"]["pressure_tolerance"] == 1e-4
    d = plain.to_dict()
    d["fluid"]["pressure_tolerance"] = 1e-4
    assert tuned.to_dict() == d  # only that value changed
    with pytest.raises(SceneError, match="pressure_tolerance"):
        build_scene(spec, {"n_particles": 10, "fluid.pressure_tolerance": -1.0})


def test_a_label_names_the_case_never_reaches_the_scene_and_duplicate_names_are_refused():
    from ifprs import scenes
    from ifprs.sweep import build_scene, case_name

    spec = check_sweep({"preset": "inclined_fall_pipe", "fixed": {"n_particles": 10}, "extra": [{"label": "75-magnus", "angle_deg": 75.0, "forces.magnus": True}, {"angle_deg": 90.0}]})
    a, b = cases(spec)
    assert case_name(a) == "75-magnus" and case_name(b) == "angle_deg=90,n_particles=10"
    scene = build_scene(spec, a)
    d = scenes.inclined_fall_pipe(n_particles=10, angle_deg=75.0).to_dict()
    d["forces"]["magnus"] = True
    assert scene.to_dict() == d  # the label set nothing in the scene
    assert select_cases(cases(spec), ["label=75-magnus"]) == [a]
    with pytest.raises(SceneError, match="two cases have the name 'same'"):
        cases(check_sweep({"preset": "pipe_pour", "extra": [{"label": "same", "angle_deg": 30}, {"label": "same", "angle_deg": 60}]}))
    with pytest.raises(SceneError, match="two cases have the name"):
        cases(check_sweep({"preset": "pipe_pour", "grid": {"angle_deg": [30, 30]}}))
    with pytest.raises(SceneError, match="cannot name a case"):
        case_name({"label": " "})


def test_a_pinned_value_reaches_every_cases_scene_but_not_its_name_and_a_case_value_wins():
    from ifprs import scenes
    from ifprs.sweep import build_scene, case_name

    spec = check_sweep({"preset": "inclined_fall_pipe", "pinned": {"tank_above_m": 0.12}, "fixed": {"n_particles": 10}, "extra": [{"angle_deg": 75.0}, {"angle_deg": 90.0, "tank_above_m": 0.24}]})
    a, b = cases(spec)
    assert case_name(a) == "angle_deg=75,n_particles=10"  # the pinned key is not in the name
    assert build_scene(spec, a).hash() == scenes.inclined_fall_pipe(n_particles=10, angle_deg=75.0, tank_above_m=0.12).hash()
    assert build_scene(spec, a).hash() != scenes.inclined_fall_pipe(n_particles=10, angle_deg=75.0).hash()  # the preset's default is another tank
    assert build_scene(spec, b).hash() == scenes.inclined_fall_pipe(n_particles=10, angle_deg=90.0, tank_above_m=0.24).hash()
    with pytest.raises(SceneError, match="'tank_above_m' is both pinned and fixed"):
        check_sweep({"preset": "inclined_fall_pipe", "pinned": {"tank_above_m": 0.12}, "fixed": {"tank_above_m": 0.36}})
    with pytest.raises(SceneError, match="sweep.pinned must be a table"):
        check_sweep({"preset": "inclined_fall_pipe", "pinned": 0.12})
