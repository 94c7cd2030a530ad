"""Writers and long runs: Parquet series safe against SIGKILL, VTK readable by
a real reader, Ctrl-C leaves a consistent state, the CLI writes its output."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

import ifprs
from ifprs import ParquetWriter, Simulation, VTKWriter, read_series


def _small_scene(n=40):
    return ifprs.scenes.pipe_pour(n_particles=n, length_m=0.4, end_s=0.2).to_dict()


def test_parquet_series_has_one_snapshot_per_interval_with_time_and_step(tmp_path):
    sim = Simulation(_small_scene())
    sim.run(until=0.1, progress=False, writers=[ParquetWriter(tmp_path / "run")])
    t = read_series(tmp_path / "run")
    times = np.unique(t.column("time_s").to_numpy())
    np.testing.assert_allclose(times, np.arange(0.0, 0.1001, 0.05), atol=1e-12)
    assert t.num_rows == 40 * len(times)
    assert t.schema.field("time_s").metadata[b"unit"] == b"s"


def test_a_step_based_callback_fires_on_every_nth_step_however_fast_the_steps_are():
    # a cheap DEM-only scene runs many steps per wall-time slice of `run`: the callback
    # must still see steps 5, 10, 15, ... (and nothing in between)
    sc = _small_scene()
    sc["fluid"] = None
    sim = Simulation(sc)
    seen = []
    sim.run(until=0.1, progress=False, callbacks=[lambda s: seen.append(s.step_count)], every=5)
    assert sim.step_count >= 50
    assert seen == list(range(5, sim.step_count + 1, 5))


def test_a_run_killed_with_sigkill_leaves_every_completed_snapshot_readable(tmp_path):
    out = tmp_path / "killed"
    script = textwrap.dedent(
        f"""
        import ifprs, sys
        from ifprs import Simulation, ParquetWriter
        sc = ifprs.scenes.pipe_pour(n_particles=200, length_m=0.8, end_s=100.0).to_dict()
        sc["output"]["every_s"] = 0.005
        sim = Simulation(sc)
        w = ParquetWriter({str(out)!r})
        def flag(s):
            if w.count >= 3:
                print("READY", flush=True)
        sim.run(until=100.0, progress=False, writers=[w], callbacks=[flag], every=0.005)
        """
    )
    p = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    line = p.stdout.readline()
    assert "READY" in line
    time.sleep(0.3)  # let it get into the middle of further writes
    p.send_signal(signal.SIGKILL)
    p.wait()
    p.stdout.close()
    files = sorted((out / "particles").glob("part-*.parquet"))
    assert len(files) >= 3
    for f in files:
        assert pq.read_table(f).num_rows == 200  # every completed file is whole
    t = read_series(out)  # and the dataset reader ignores partial temporaries
    assert t.num_rows == 200 * len(files)


def test_vtk_output_opens_with_meshio_with_the_right_counts(tmp_path):
    meshio = pytest.importorskip("meshio")
    sim = Simulation(_small_scene(n=25))
    w = VTKWriter(tmp_path / "vtk")
    sim.run(until=0.05, progress=False, writers=[w])
    sim.close()
    m = meshio.read(tmp_path / "vtk" / "particles_000001.vtu")
    assert m.points.shape == (25, 3)
    assert sum(len(c.data) for c in m.cells) == 25
    assert m.point_data["velocity"].shape == (25, 3)
    pvd = (tmp_path / "vtk" / "particles.pvd").read_text()
    assert pvd.count("<DataSet") == 2


def test_vtk_fields_are_hexahedral_cells_of_the_fluid(tmp_path):
    meshio = pytest.importorskip("meshio")
    sim = Simulation(ifprs.scenes.settling_sphere(dx=0.03, width_m=0.3, height_m=0.6, end_s=0.01))
    w = VTKWriter(tmp_path / "vtk", fields=True)
    sim.run(until=0.002, progress=False, writers=[w])
    m = meshio.read(tmp_path / "vtk" / "fields_000000.vtu")
    assert m.cells[0].type == "hexahedron"
    assert len(m.cells[0].data) == 10 * 10 * 20
    assert "p" in m.cell_data and "alpha_c" in m.cell_data


def test_ctrl_c_stops_a_run_between_steps_with_a_consistent_state(tmp_path):
    script = textwrap.dedent(
        """
        import faulthandler, ifprs, json, signal, sys
        from ifprs import Simulation
        # a hang prints every thread's stack to stderr and exits, for the assertion message
        faulthandler.dump_traceback_later(45, exit=True)
        # Ctrl-C as in a terminal: a SIGINT disposition of "ignore" inherited from the
        # test runner's process tree (seen in the full suite) would make Python ignore it
        print("inherited SIGINT handler:", signal.getsignal(signal.SIGINT), file=sys.stderr)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        sim = Simulation(ifprs.scenes.pipe_pour(n_particles=300, end_s=1000.0).to_dict())
        print("START", flush=True)
        try:
            sim.run(until=1000.0, progress=False)
        except KeyboardInterrupt:
            t = sim.particles()
            md = t.schema.metadata
            print(json.dumps({"time": sim.time, "steps": sim.step_count, "md_step": int(md[b"step"]), "rows": t.num_rows}), flush=True)
            sim.step(2)  # and the simulation continues normally
            print(json.dumps({"after": sim.step_count}), flush=True)
        """
    )
    p = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert "START" in p.stdout.readline()
        time.sleep(1.5)
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 0, err
    lines = [json.loads(l) for l in out.strip().splitlines()]
    state, after = lines[0], lines[1]
    assert state["steps"] > 0 and state["md_step"] == state["steps"] and state["rows"] == 300
    assert state["time"] == pytest.approx(state["steps"] * 1e-3, rel=1e-9)
    assert after["after"] == state["steps"] + 2


def test_cli_run_writes_scene_summary_parquet_and_vtk(tmp_path):
    scene = ifprs.Scene(_small_scene())
    path = scene.save(tmp_path / "scene.toml")
    r = subprocess.run([sys.executable, "-m", "ifprs.cli", "run", str(path), "--out", str(tmp_path / "o"), "--quiet", "--until", "0.05"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["simulated_s"] == pytest.approx(0.05) and s["particles"] == 40
    assert (tmp_path / "o" / "vtk" / "particles.pvd").exists()
    assert ifprs.Scene.load(tmp_path / "o" / "scene.toml").hash() == scene.hash()


def test_cli_reports_scene_errors_without_a_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[[materials]]\nname = "rock"\ndensity_kg_m3 = -3.0\n')
    r = subprocess.run([sys.executable, "-m", "ifprs.cli", "info", str(bad)], capture_output=True, text=True)
    assert r.returncode == 2
    assert "SceneError" in r.stderr and "materials[0].density_kg_m3" in r.stderr and "Traceback" not in r.stderr


def test_landing_on_an_exact_time_takes_no_step_shorter_than_half_the_nominal_step():
    """A time to end on exactly (``run(exact=True)``) just past one full step (here by 1e-5 of a step) is reached in two
    equal steps, not in a full step and a sliver: a sliver step makes the fluid's pressure
    gradient and material acceleration of order rho du / dt, which the next step's
    particle forces read (a kick of ~10 m/s to every rock of the IFP runs)."""
    sim = Simulation(ifprs.scenes.settling_sphere(dx=0.03, width_m=0.3, height_m=0.6, end_s=1.0))
    eng = sim._engine
    eng.advance(1, math.inf, 1e9)
    dt = eng.last_report()["dt_s"]
    until = eng.time + dt * (1.0 + 1e-5)
    dts = []
    while eng.time < until - 1e-15:
        eng.advance(1, until, 1e9, until)
        dts.append(eng.last_report()["dt_s"])
    assert eng.time == until
    assert len(dts) == 2 and min(dts) >= 0.5 * dt * (1.0 - 1e-9), dts


def test_the_scenes_output_table_is_honoured_alike_by_simulation_run_the_cli_and_a_sweep(tmp_path):
    from ifprs.cli import main as cli_main
    from ifprs.sweep import check_sweep, run_sweep

    d = _small_scene(n=12)
    d["output"].update(every_s=0.02, formats=["parquet", "vtk"], forces=False)
    scene = ifprs.Scene(d)
    scene.save(tmp_path / "s.toml")
    Simulation(scene, threads=1).run(until=0.06, progress=False, out=tmp_path / "py")
    assert cli_main(["run", str(tmp_path / "s.toml"), "--out", str(tmp_path / "cli"), "--until", "0.06", "--quiet", "--threads", "1"]) == 0
    spec = check_sweep({"name": "o", "scene": str(tmp_path / "s.toml"), "output": str(tmp_path / "sw"), "until_s": 0.06, "fixed": {}})
    run_sweep(spec, n_workers=1)
    (case,) = [p for p in (tmp_path / "sw").iterdir() if p.is_dir()]

    def files(root):  # what [output] asks for (ifprs run adds its summary.json and pictures/)
        rel = (str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())
        return sorted(f for f in rel if f != "summary.json" and not f.startswith("pictures/"))

    want = files(tmp_path / "py")
    assert "scene.toml" in want and any(f.startswith("vtk/") for f in want)
    assert len([f for f in want if f.startswith("parquet/particles/")]) == 4  # t = 0, 0.02, 0.04, 0.06
    assert any(f.startswith("checkpoint/") for f in want)  # a run directory keeps its last checkpoint
    # ... except a sweep's case (a sweep resumes by case and keeps none unless it says checkpoints = true)
    assert files(tmp_path / "cli") == want and files(case) == [f for f in want if not f.startswith("checkpoint/")]
    a, b, c = (read_series(p) for p in (tmp_path / "py", tmp_path / "cli", case))
    assert a.equals(b) and a.equals(c)
