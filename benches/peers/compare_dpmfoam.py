#!/usr/bin/env python3
"""Side-by-side CFD-DEM benchmark: ifprs vs OpenFOAM v1912 DPMFoam.

One invocation runs, one after the other, on the thesis's inclined fall pipe
(TU Delft 2024, bigGaussDPMFoam; 60 degrees, 275 rocks of 14 mm, 7.5 mm cells,
fluid dt 2e-3 s):

1. ifprs builds ``ifprs.scenes.inclined_fall_pipe(angle_deg=60,
   n_particles=275, cd_factor=1.0)`` (``threads=1``); its random, non-
   overlapping particle positions are written as DPMFoam's manual-injection
   file (``dpmfoam/constant/kinematicCloudPositions``), so both engines start
   from the same particles;
2. DPMFoam (Debian package ``openfoam``) runs the case in ``dpmfoam/``
   (copied to ``--workdir``; blockMesh, checkMesh, writeCellVolumes, then
   DPMFoam serially for ``--steps`` steps);
3. ifprs runs the same number of steps with the same dt.

Wall time per step is taken from timestamps of each step's end (DPMFoam: the
"ExecutionTime" line of its log, read as it is written; ifprs:
``sim.last_report['wall_s']``), excluding the first step (start-up, injection)
and, for DPMFoam, the last one (it writes the fields).  CPU time per step comes
from DPMFoam's ExecutionTime and ifprs's process time.  Cost per cell-step =
wall s per step / cells; for ifprs both its fluid cells and its whole grid
are given, the ratio uses fluid cells (DPMFoam's cells are all fluid).

Results after the steps: mean and max particle speed, mean axial (z)
particle velocity, and the particle volume fraction: DPMFoam's alpha.water
(clamped at 1 - alphaMax), the unclamped alpha_p of each cell (volume of the
particles whose centre is in the cell / cell volume) and ifprs's max_alpha_p.

Writes ``benches/peers/results/dpmfoam_compare_<date>.json``.

Run under ``nice`` on a shared machine::

    nice -n 10 .venv/bin/python benches/peers/compare_dpmfoam.py --steps 50
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import platform
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
CASE = HERE / "dpmfoam"
RESULTS = HERE / "results"
DT = 2e-3
D_P = 0.014
V_P = math.pi / 6 * D_P**3

BASHRC_CANDIDATES = [
    os.environ.get("FOAM_BASHRC", ""),
    "/usr/share/openfoam/etc/bashrc",
    "/usr/lib/openfoam/openfoam1912/etc/bashrc",
    "/opt/openfoam1912/etc/bashrc",
]


def log(msg: str) -> None:
    print(f"[compare_dpmfoam {time.strftime('%H:%M:%S')}] {msg}", flush=True)


def loadavg() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


# ------------------------------------------------------------------ OpenFOAM


def foam_env() -> tuple[dict, str]:
    """Environment of an OpenFOAM shell (sourced bashrc), or exit with a clear
    message if OpenFOAM / DPMFoam is not installed."""
    bashrc = next((p for p in BASHRC_CANDIDATES if p and Path(p).is_file()), None)
    if bashrc is None:
        sys.exit(
            "compare_dpmfoam: OpenFOAM is not installed (no etc/bashrc in "
            + ", ".join(p for p in BASHRC_CANDIDATES if p)
            + "). Install it with `apt-get install -y openfoam` (Debian, v1912) "
            "or set FOAM_BASHRC to your OpenFOAM etc/bashrc."
        )
    out = subprocess.run(
        ["bash", "-c", f"source '{bashrc}' >/dev/null 2>&1; env -0"],
        capture_output=True, check=True,
    ).stdout
    env = dict(kv.split("=", 1) for kv in out.decode().split("\0") if "=" in kv)
    missing = [t for t in ("blockMesh", "checkMesh", "postProcess", "DPMFoam") if shutil.which(t, path=env.get("PATH")) is None]
    if missing:
        sys.exit(f"compare_dpmfoam: OpenFOAM environment from {bashrc} lacks {', '.join(missing)} on PATH; "
                 "is the full `openfoam` package installed?")
    return env, env.get("WM_PROJECT_VERSION", "?")


def nice_run(cmd: list[str], cwd: Path, env: dict, logname: str) -> str:
    with open(cwd / logname, "w") as f:
        r = subprocess.run(["nice", "-n", "10", *cmd], cwd=cwd, env=env, stdout=f, stderr=subprocess.STDOUT)
    text = (cwd / logname).read_text()
    if r.returncode != 0:
        sys.exit(f"compare_dpmfoam: {' '.join(cmd)} failed (rc {r.returncode}); last lines of {cwd / logname}:\n"
                 + "\n".join(text.splitlines()[-30:]))
    return text


def foam_list(path: Path) -> list[str]:
    """The entries of an ascii OpenFOAM list file (one per line), header skipped."""
    lines = path.read_text().splitlines()
    for i, line in enumerate(lines):
        s = line.strip()
        if s.isdigit() and i + 1 < len(lines) and lines[i + 1].strip() == "(":
            n = int(s)
            return [l.strip() for l in lines[i + 2 : i + 2 + n]]
    return []


def foam_field(path: Path) -> list[str]:
    """The internalField entries of an ascii volField (uniform -> one entry)."""
    text = path.read_text()
    m = re.search(r"internalField\s+uniform\s+([^;]+);", text)
    if m:
        return [m.group(1).strip()]
    m = re.search(r"internalField\s+nonuniform\s+List<\w+>\s*\n?\s*(\d+)\s*\n?\(", text)
    n = int(m.group(1))
    body = text[m.end():].splitlines()
    return [l.strip() for l in body if l.strip()][:n]


def vec(s: str) -> tuple[float, float, float]:
    x, y, z = s.strip("()").split()[:3]
    return float(x), float(y), float(z)


def write_positions(path: Path, xyz: list[tuple[float, float, float]]) -> None:
    with open(path, "w") as f:
        f.write("/* written by benches/peers/compare_dpmfoam.py from ifprs.scenes.inclined_fall_pipe(\n"
                "   angle_deg=60, n_particles=275, cd_factor=1.0): the same particles as ifprs */\n")
        f.write("FoamFile\n{\n    version     2.0;\n    format      ascii;\n    class       vectorField;\n"
                "    object      kinematicCloudPositions;\n}\n\n")
        f.write(f"{len(xyz)}\n(\n")
        for x, y, z in xyz:
            f.write(f"({x:.9g} {y:.9g} {z:.9g})\n")
        f.write(")\n")


def run_dpmfoam(steps: int, workdir: Path, env: dict) -> dict:
    if workdir.exists():
        shutil.rmtree(workdir)
    shutil.copytree(CASE, workdir, ignore=shutil.ignore_patterns("README.md"))
    end = steps * DT
    cd = workdir / "system" / "controlDict"
    s = cd.read_text()
    s = re.sub(r"^endTime\s+[^;]+;", f"endTime         {end:.6g};", s, flags=re.M)
    s = re.sub(r"^writeInterval\s+[^;]+;", f"writeInterval   {steps};", s, count=1, flags=re.M)
    cd.write_text(s)

    log("DPMFoam: blockMesh, checkMesh, writeCellVolumes")
    nice_run(["blockMesh"], workdir, env, "log.blockMesh")
    cm = nice_run(["checkMesh"], workdir, env, "log.checkMesh")
    cells = int(re.search(r"^\s*cells:\s+(\d+)", cm, re.M).group(1))
    mesh_ok = "Mesh OK" in cm
    nice_run(["postProcess", "-func", "writeCellVolumes", "-time", "0"], workdir, env, "log.writeCellVolumes")
    vol = [float(v) for v in foam_field(workdir / "0" / "V")]
    if len(vol) == 1:
        vol = vol * cells
    # writeCellVolumes leaves 0/V behind: harmless for DPMFoam, but keep 0/ clean
    (workdir / "0" / "V").unlink()

    log(f"DPMFoam: {cells} cells, {steps} steps of {DT} s (serial, nice 10)")
    la0 = loadavg()
    stamps, exec_t, clock_t = [], [], []
    alpha_min, u_max = [], []
    parcels = None
    t_start = time.perf_counter()
    logf = open(workdir / "log.DPMFoam", "w")
    proc = subprocess.Popen(["nice", "-n", "10", "DPMFoam"], cwd=workdir, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1)
    for line in proc.stdout:
        logf.write(line)
        m = re.match(r"ExecutionTime = ([0-9.eE+-]+) s\s+ClockTime = ([0-9.eE+-]+) s", line)
        if m:
            stamps.append(time.perf_counter())
            exec_t.append(float(m.group(1)))
            clock_t.append(float(m.group(2)))
            continue
        m = re.search(r"min\(alpha\.water\) = ([0-9.eE+-]+)", line)
        if m:
            alpha_min.append(float(m.group(1)))
        m = re.search(r"max\(mag\(U\.water\)\) = ([0-9.eE+-]+)", line)
        if m:
            u_max.append(float(m.group(1)))
        m = re.search(r"Current number of parcels\s+= (\d+)", line)
        if m:
            parcels = int(m.group(1))
    rc = proc.wait()
    t_total = time.perf_counter() - t_start
    logf.close()
    la1 = loadavg()
    if rc != 0 or len(stamps) < 3:
        tail = "\n".join((workdir / "log.DPMFoam").read_text().splitlines()[-40:])
        sys.exit(f"compare_dpmfoam: DPMFoam failed (rc {rc}, {len(stamps)} steps done); last lines of "
                 f"{workdir / 'log.DPMFoam'}:\n{tail}")
    n = len(stamps)
    # steps 2 .. n-1: drop start-up + first step (injection) and the last (field write)
    timed = n - 2
    wall = (stamps[-2] - stamps[0]) / timed
    cpu = (exec_t[-2] - exec_t[0]) / timed

    # lagrangian output of the last time
    tdir = workdir / f"{end:.6g}"
    lag = tdir / "lagrangian" / "kinematicCloud"
    pos = foam_list(lag / "positions")
    xyz = [vec(p[: p.index(")") + 1]) for p in pos]
    celli = [int(p[p.index(")") + 1 :].split()[0]) for p in pos]
    uvw = [vec(u) for u in foam_list(lag / "U")]
    occ: dict[int, int] = {}
    for c in celli:
        occ[c] = occ.get(c, 0) + 1
    alpha_p_raw = {c: k * V_P / vol[c] for c, k in occ.items()}
    alpha_w = [float(a) for a in foam_field(tdir / "alpha.water")]
    uw = [vec(u) for u in foam_field(tdir / "U.water")]
    return {
        "cells": cells,
        "mesh_ok": mesh_ok,
        "cell_volume_m3": {"min": min(vol), "max": max(vol), "pipe_mean": statistics_mean(vol[-220 * 384:])},
        "steps_run": n,
        "steps_timed": timed,
        "wall_s_total_process": round(t_total, 3),
        "wall_s_first_step_incl_startup": round(stamps[0] - t_start, 3),
        "wall_s_per_step": wall,
        "cpu_s_per_step": cpu,
        "clock_time_s_total_log": clock_t[-1],
        "execution_time_s_total_log": exec_t[-1],
        "loadavg_before": la0,
        "loadavg_after": la1,
        "results": {
            "time_s": end,
            "parcels": parcels,
            "n_particles_read": len(uvw),
            **particle_stats(uvw, [p[2] for p in xyz]),
            "min_alpha_water_field_last": min(alpha_w),
            "min_alpha_water_over_steps": min(alpha_min) if alpha_min else None,
            "max_alpha_p_clamped_last": 1.0 - min(alpha_w),
            "max_alpha_p_unclamped_last": max(alpha_p_raw.values()),
            "cells_with_alpha_p_unclamped_gt_1": sum(1 for a in alpha_p_raw.values() if a > 1.0),
            "cells_holding_particles": len(occ),
            "max_particles_per_cell": max(occ.values()),
            "alpha_p_one_particle_in_mean_pipe_cell": V_P / statistics_mean(vol[-220 * 384:]),
            "max_fluid_speed_m_s_last": max(math.sqrt(u[0] ** 2 + u[1] ** 2 + u[2] ** 2) for u in uw),
            "max_fluid_speed_m_s_over_steps": max(u_max) if u_max else None,
        },
        "workdir": str(workdir),
    }


def statistics_mean(xs) -> float:
    return sum(xs) / len(xs)


def particle_stats(uvw, z) -> dict:
    sp = [math.sqrt(u * u + v * v + w * w) for u, v, w in uvw]
    return {
        "mean_speed_m_s": statistics_mean(sp),
        "max_speed_m_s": max(sp),
        "mean_axial_velocity_m_s": statistics_mean([w for _, _, w in uvw]),
        "mean_x_velocity_m_s": statistics_mean([u for u, _, _ in uvw]),
        "mean_z_m": statistics_mean(z),
        "min_z_m": min(z),
    }


# ------------------------------------------------------------------ ifprs


def run_ifprs(sim, steps: int) -> dict:
    info = sim.info()
    log(f"ifprs: {info['fluid_cells']} fluid cells ({info['cells']} grid cells), {steps} steps, threads=1")
    la0 = loadavg()
    walls, cpus, dts, alpha_max, reports = [], [], [], [], []
    t_start = time.perf_counter()
    for _ in range(steps):
        c0 = time.process_time()
        sim.step()
        cpus.append(time.process_time() - c0)
        r = sim.last_report
        walls.append(r["wall_s"])
        dts.append(r["dt_s"])
        alpha_max.append(r.get("max_alpha_p"))
        reports.append(r)
    t_total = time.perf_counter() - t_start
    la1 = loadavg()
    t = sim.particles().to_pydict()
    uvw = list(zip(t["u"], t["v"], t["w"]))
    timed = walls[1:]
    last = reports[-1]
    return {
        "cells": info["cells"],
        "fluid_cells": info["fluid_cells"],
        "cut_cells": info.get("cut_cells"),
        "grid_shape": info.get("grid_shape"),
        "min_spacing_m": info.get("min_spacing_m"),
        "dem_substeps_per_step": last.get("dem_substeps"),
        "steps_run": steps,
        "steps_timed": len(timed),
        "wall_s_total_steps": round(t_total, 3),
        "wall_s_first_step": walls[0],
        "wall_s_per_step": statistics_mean(timed),
        "wall_s_per_step_median": sorted(timed)[len(timed) // 2],
        "cpu_s_per_step": statistics_mean(cpus[1:]),
        "dt_s_min": min(dts),
        "dt_s_max": max(dts),
        "loadavg_before": la0,
        "loadavg_after": la1,
        "results": {
            "time_s": sum(dts),
            "n_particles": len(uvw),
            **particle_stats(uvw, t["z"]),
            "max_alpha_p_last": alpha_max[-1],
            "max_alpha_p_over_steps": max(a for a in alpha_max if a is not None),
            "clamped_cells_last": last.get("clamped_cells"),
            "min_alpha_f_at_particles_last": min(t["alpha_f"]),
            "contacts_last": last.get("contacts"),
            "time_split_last_step_s": {k: last.get(k) for k in ("time_momentum_s", "time_pressure_s", "time_coupling_s")},
        },
    }


# ------------------------------------------------------------------ main


def machine() -> dict:
    cpu = "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"nproc": os.cpu_count(), "cpu": cpu, "platform": platform.platform(), "python": platform.python_version()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=50, help="fluid steps for each engine (>= 4; default 50)")
    ap.add_argument("--workdir", type=Path, default=Path("/tmp/ifprs_dpmfoam_run"),
                    help="where the DPMFoam case is copied and run (deleted first)")
    ap.add_argument("--out", type=Path, default=None, help="JSON output (default results/dpmfoam_compare_<date>.json)")
    args = ap.parse_args()
    if args.steps < 4:
        sys.exit("compare_dpmfoam: --steps must be >= 4")

    env, foam_version = foam_env()  # fails early and clearly without OpenFOAM
    import ifprs

    la_start = loadavg()
    log(f"load average {la_start}; building the ifprs scene")
    scene = ifprs.scenes.inclined_fall_pipe(angle_deg=60, n_particles=275, cd_factor=1.0, tank_above_m=0.12)
    sim = ifprs.Simulation(scene, threads=1)
    t0 = sim.particles().to_pydict()
    xyz = list(zip(t0["x"], t0["y"], t0["z"]))
    assert all(abs(d - D_P) < 1e-12 for d in t0["diameter"])
    write_positions(CASE / "constant" / "kinematicCloudPositions", xyz)

    dpm = run_dpmfoam(args.steps, args.workdir, env)
    log(f"DPMFoam: {dpm['wall_s_per_step']:.4f} s/step wall, {dpm['cpu_s_per_step']:.4f} s/step CPU")
    ifp = run_ifprs(sim, args.steps)
    log(f"ifprs:   {ifp['wall_s_per_step']:.4f} s/step wall, {ifp['cpu_s_per_step']:.4f} s/step CPU")
    la_end = loadavg()

    cost_dpm = dpm["wall_s_per_step"] / dpm["cells"]
    cost_ifp_fluid = ifp["wall_s_per_step"] / ifp["fluid_cells"]
    cost_ifp_grid = ifp["wall_s_per_step"] / ifp["cells"]
    out = {
        "benchmark": "inclined fall pipe, 60 deg, 275 x 14 mm rocks: ifprs vs OpenFOAM DPMFoam",
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "machine": {**machine(), "loadavg_start": la_start, "loadavg_end": la_end, "niceness": os.nice(0)},
        "steps": args.steps,
        "dt_s": DT,
        "timing_note": "wall s/step over steps 2..N (ifprs) and 2..N-1 (DPMFoam: the last step writes fields); "
                       "cost per cell-step = wall s per step / cells; ifprs's ratio uses fluid cells",
        "dpmfoam": {"version": f"OpenFOAM {foam_version} (Debian openfoam 1912)", **dpm,
                    "cost_s_per_cell_step": cost_dpm},
        "ifprs": {"version": getattr(ifprs, "__version__", "?"), "threads": 1, **ifp,
                  "cost_s_per_fluid_cell_step": cost_ifp_fluid,
                  "cost_s_per_grid_cell_step": cost_ifp_grid},
        "ratio": {
            "wall_per_step_ifprs_over_dpmfoam": ifp["wall_s_per_step"] / dpm["wall_s_per_step"],
            "cost_per_cell_step_ifprs_fluid_over_dpmfoam": cost_ifp_fluid / cost_dpm,
            "cost_per_cell_step_ifprs_grid_over_dpmfoam": cost_ifp_grid / cost_dpm,
            "cpu_per_step_ifprs_over_dpmfoam": ifp["cpu_s_per_step"] / dpm["cpu_s_per_step"],
        },
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = args.out or RESULTS / f"dpmfoam_compare_{_dt.date.today().isoformat()}.json"
    path.write_text(json.dumps(out, indent=2) + "\n")
    log(f"wrote {path}")
    print(json.dumps({k: out[k] for k in ("steps", "ratio")}, indent=2))
    for name in ("dpmfoam", "ifprs"):
        e = out[name]
        print(name, "cells", e["cells"], "s/step", round(e["wall_s_per_step"], 4),
              "results", json.dumps(e["results"], default=str))


if __name__ == "__main__":
    main()
