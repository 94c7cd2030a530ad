"""Parameter sweeps through Dask (``ifprs sweep sweep.toml [--scheduler ADDRESS]``).

A sweep file names a preset (or a scene file), fixed arguments, a grid of
values whose Cartesian product is run, and extra single cases:

.. code-block:: toml

    name = "ifp-study"
    preset = "inclined_fall_pipe"     # a function of ifprs.scenes, or give scene = "file.toml"
    output = "runs/ifp-study"
    until_s = 5.0

    [fixed]
    seed = 1

    [grid]
    angle_deg = [30, 45, 60, 75, 90]
    n_particles = [275, 550]
    cd_factor = [1.0, 3.0]

    [[extra]]
    angle_deg = 90
    n_particles = 550
    cd_factor = 2.0

Every case runs as one Dask task: on a local cluster by default (one worker
per core, one engine thread per worker), or on the cluster whose scheduler
address is given, so the same command scales to many machines. Each task
writes its particle snapshots to ``output/<case>/`` (Parquet) and returns a
summary row (parameters, wall time, cost per simulated second, and for pipe
scenes the steady mean speed, production, cluster statistics and flow
class). Rows are collected into ``output/summary.parquet``. A failing case
does not stop the others: its row carries ``status = "failed"`` and the
error, and the command reports it with its scene.
"""

from __future__ import annotations

import itertools
import json
import math
import time
import tomllib
import traceback
from pathlib import Path
from typing import Any, Callable, Optional

import pyarrow as pa
import pyarrow.parquet as pq

from .errors import SceneError

ALLOWED_KEYS = {"name", "preset", "scene", "output", "until_s", "fixed", "grid", "extra", "snapshot_every_s", "threads_per_case"}


def load_sweep(path: str | Path) -> dict:
    """Reads and checks a sweep file."""
    p = Path(path)
    try:
        spec = tomllib.loads(p.read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise SceneError(f"sweep file {p}: {e}") from e
    return check_sweep(spec, base=p.parent)


def check_sweep(spec: dict, base: Path = Path(".")) -> dict:
    unknown = sorted(set(spec) - ALLOWED_KEYS)
    if unknown:
        raise SceneError(f"unknown key '{unknown[0]}' in the sweep file; allowed keys: {', '.join(sorted(ALLOWED_KEYS))}")
    if ("preset" in spec) == ("scene" in spec):
        raise SceneError("sweep: give exactly one of 'preset' (a function of ifprs.scenes) or 'scene' (a scene file)")
    if "preset" in spec:
        from . import scenes

        if not callable(getattr(scenes, spec["preset"], None)) or spec["preset"].startswith("_"):
            raise SceneError(f"sweep.preset = {spec['preset']!r} is not a preset of ifprs.scenes")
    out = dict(spec)
    out.setdefault("name", "sweep")
    out.setdefault("output", f"runs/{out['name']}")
    out.setdefault("fixed", {})
    out.setdefault("grid", {})
    out.setdefault("extra", [])
    out.setdefault("snapshot_every_s", 0.05)
    out.setdefault("threads_per_case", 1)
    for k, v in out["grid"].items():
        if not isinstance(v, list) or not v:
            raise SceneError(f"sweep.grid.{k} must be a non-empty list of values")
    if "until_s" in out and not (isinstance(out["until_s"], (int, float)) and out["until_s"] > 0):
        raise SceneError(f"sweep.until_s = {out['until_s']!r} must be a positive time in seconds")
    if "scene" in out:
        out["scene"] = str((base / out["scene"]).resolve())
    return out


def cases(spec: dict) -> list[dict]:
    """The parameter sets of a sweep: the grid's Cartesian product, then the extras."""
    keys = list(spec["grid"])
    combos = [dict(zip(keys, vals)) for vals in itertools.product(*(spec["grid"][k] for k in keys))] if keys else []
    out = [{**spec["fixed"], **c} for c in combos] + [{**spec["fixed"], **e} for e in spec["extra"]]
    if not out:
        out = [dict(spec["fixed"])]
    return out


def case_name(params: dict) -> str:
    parts = []
    for k, v in sorted(params.items()):
        parts.append(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}")
    return ",".join(parts).replace("/", "_") or "case"


def build_scene(spec: dict, params: dict):
    """The scene of one case."""
    from . import scenes
    from .scene import Scene

    if "preset" in spec:
        return getattr(scenes, spec["preset"])(**params)
    scene = Scene.load(spec["scene"]).to_dict()
    for k, v in params.items():  # dotted keys address nested tables: "coupling.gamma"
        d = scene
        *head, last = k.split(".")
        for h in head:
            d = d.setdefault(h, {})
        d[last] = v
    return Scene(scene)


def run_case(spec: dict, params: dict) -> dict:
    """Runs one case (in a Dask worker); never raises: failures become a row."""
    from .simulation import Simulation
    from .writers import ParquetWriter

    name = case_name(params)
    row: dict[str, Any] = {"case": name, "params": json.dumps(params, sort_keys=True), "status": "ok", "error": ""}
    t0 = time.perf_counter()
    try:
        scene = build_scene(spec, params)
        row["scene_hash"] = scene.hash()
        until = float(spec.get("until_s", scene["time"]["end_s"]))
        out = Path(spec["output"]) / name
        sim = Simulation(scene, threads=spec.get("threads_per_case", 1))
        writer = ParquetWriter(out)
        sim.run(until=until, progress=False, writers=[writer], every=None)
        sim.close()
        wall = time.perf_counter() - t0
        row.update(simulated_s=sim.time, steps=sim.step_count, wall_s=wall, wall_s_per_simulated_s=wall / max(sim.time, 1e-300))
        if "preset" in spec and spec["preset"] == "inclined_fall_pipe":
            row.update(_pipe_summary(scene, out))
    except Exception as e:  # noqa: BLE001 - a sweep reports every failure and goes on
        row.update(status="failed", error=f"{type(e).__name__}: {e}", traceback=traceback.format_exc(), wall_s=time.perf_counter() - t0)
    return row


def _pipe_summary(scene, out: Path) -> dict:
    from . import analysis as an
    from .writers import read_series

    run = read_series(out)
    m = scene["materials"][0]
    d_p = scene["insertion"][0]["diameter"]["diameter_m"] if scene["insertion"] else scene["particles"][0]["diameter"]["diameter_m"]
    series = an.time_series(run)
    ss = an.steady_state(run, d_p=d_p, rho_p=m["density_kg_m3"], series=series)
    window = (ss.t_start_s, ss.t_end_s) if ss.t_start_s is not None and ss.t_end_s is not None and ss.t_end_s > ss.t_start_s else None
    fc = an.classify(run, t_window=window)
    cl = an.cluster_series(run)
    sel = [c for c in cl if window is None or window[0] <= c.time_s <= window[1]] or cl
    mean = lambda xs: float(sum(xs) / len(xs)) if xs else math.nan  # noqa: E731
    return {
        "t_steady_start_s": ss.t_start_s if ss.t_start_s is not None else math.nan,
        "t_steady_end_s": ss.t_end_s if ss.t_end_s is not None else math.nan,
        "mean_speed_m_s": ss.mean_speed_m_s,
        "production_kg_s": ss.production_kg_s,
        "n_test_section": ss.n_mean,
        "flow_class": fc.classes,
        "off_wall_fraction": fc.off_wall_fraction,
        "lateral_std_m": fc.lateral_std_m,
        "dispersion_index": fc.dispersion_index,
        "clusters": mean([c.n_clusters for c in sel]),
        "cluster_size": mean([c.mean_size for c in sel]),
        "cluster_length_m": mean([c.mean_length_m for c in sel]),
        "cluster_gap_m": mean([c.mean_gap_m for c in sel if not math.isnan(c.mean_gap_m)]),
    }


def run_sweep(spec: dict, scheduler: Optional[str] = None, n_workers: Optional[int] = None, progress: Callable[[dict], None] = lambda r: None) -> pa.Table:
    """Runs every case on a Dask cluster and writes ``output/summary.parquet``."""
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError as e:  # pragma: no cover
        raise SceneError("sweeps need dask.distributed: pip install 'dask[distributed]'") from e
    out = Path(spec["output"])
    out.mkdir(parents=True, exist_ok=True)
    (out / "sweep.json").write_text(json.dumps(spec, indent=2, default=str))
    todo = cases(spec)
    cluster = None
    if scheduler is None:
        import os

        cluster = LocalCluster(n_workers=n_workers or max(1, (os.cpu_count() or 1) // max(1, spec.get("threads_per_case", 1))), threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    rows = []
    try:
        futures = [client.submit(run_case, spec, p, key=f"ifprs-{i}-{case_name(p)}", pure=False) for i, p in enumerate(todo)]
        for f in as_completed(futures):
            r = f.result()
            rows.append(r)
            progress(r)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    rows.sort(key=lambda r: r["case"])
    cols = sorted({k for r in rows for k in r})
    table = pa.table({c: [r.get(c) for r in rows] for c in cols})
    pq.write_table(table, out / "summary.parquet")
    return table


__all__ = ["load_sweep", "check_sweep", "cases", "run_case", "run_sweep", "build_scene"]
