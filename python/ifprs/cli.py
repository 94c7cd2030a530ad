"""The ``ifprs`` command line.

- ``ifprs run [SCENE.toml] --out DIR`` runs a scene (the default scene without
  a file) and writes the resolved scene, a Parquet time series, ParaView files,
  its last checkpoint and a summary; ``--resume`` continues the run in DIR from
  that checkpoint.
- ``ifprs info SCENE.toml`` prints the resolved parameters, cell and particle
  counts, predicted DEM sub-steps and memory, and warnings.
- ``ifprs verify [CASE ...]`` runs verification cases and prints their tables.
- ``ifprs sweep SWEEP.toml [--scheduler ADDRESS]`` runs a parameter sweep
  through Dask and collects the results in one Parquet dataset.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import time
from pathlib import Path
from typing import Optional, Sequence

from . import analysis as an
from . import plots, scenes, verify
from .errors import IfprsError, OutputError
from .info import format_info, prune, scene_info
from .plots import plot_run
from .scene import Scene
from .simulation import MAX_THREADS, Simulation
from .sweep import load_sweep, run_sweep


def _load(path: Optional[str]):

    return scenes.default_scene() if path is None else Scene.load(path)


def _threads(text: str) -> int:
    """argparse type of ``--threads``: a whole number from 1 to MAX_THREADS."""

    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number of threads (1 to {MAX_THREADS})") from None
    if not 1 <= n <= MAX_THREADS:
        raise argparse.ArgumentTypeError(f"{n}: the number of worker threads must be from 1 to {MAX_THREADS}")
    return n


def _positive_seconds(text: str) -> float:
    """argparse type of ``--until``: a finite time > 0 s (a run starts at t = 0)."""
    try:
        t = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a time in seconds") from None
    if not (math.isfinite(t) and t > 0.0):
        raise argparse.ArgumentTypeError(f"{text}: the end time must be a finite number of seconds > 0 (the run starts at t = 0)")
    return t


def output_directory(path: str, option: str = "--out") -> Path:
    """Creates the output directory ``path`` (parents too), or raises an
    :class:`~ifprs.errors.OutputError` naming ``option`` and why it cannot be one: it is a
    file, lies under a file, or cannot be created or written."""

    out = Path(path)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{option} {path}: is a file, not a directory (choose another path)")
    for parent in out.parents:
        if parent.exists():
            if not parent.is_dir():
                raise OutputError(f"{option} {path}: {parent} is a file, so no directory can be made under it")
            break
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"{option} {path}: cannot create the directory: {e.strerror or e}") from e
    if not os.access(out, os.W_OK | os.X_OK):
        raise OutputError(f"{option} {path}: the directory is not writable")
    return out


# what `ifprs run` writes into --out (and --overwrite deletes)
RUN_OUTPUTS = ("scene.toml", "summary.json", "parquet", "vtk", "pictures", "checkpoint")


def _earlier_run(out: Path, overwrite: bool) -> None:
    """Refuses an --out that holds another run's output, or (--overwrite) deletes that output."""

    present = [name for name in RUN_OUTPUTS if (out / name).exists()]
    if not present:
        return
    if not overwrite:
        raise OutputError(
            f"--out {out}: holds the output of an earlier run ({', '.join(present)}); writing into it would mix two runs. "
            "Choose another directory, pass --overwrite to replace it, or --resume to continue it from its last checkpoint"
        )
    for name in present:
        p = out / name
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        else:
            p.unlink()


def _without_end(scene) -> dict:
    d = scene.to_dict()
    d["time"] = {k: v for k, v in d["time"].items() if k != "end_s"}
    return d


def _resumed(args: argparse.Namespace, out: Path) -> tuple[Simulation, float]:
    """The simulation ``--resume`` continues (from --out's last checkpoint) and its end time."""

    if args.overwrite:
        raise OutputError("--resume and --overwrite: choose one (--resume continues the run in --out, --overwrite replaces it)")
    if args.auto_off:
        raise OutputError("--resume and --auto-off: a resumed run keeps the scene it started with (the pruned one, if it was started with --auto-off)")
    sim = Simulation.resume(out, threads=args.threads)
    end_s = sim.scene["time"]["end_s"]
    if args.scene is not None:
        given = Scene.load(args.scene)
        a, b = _without_end(given), _without_end(sim.scene)
        if a != b:
            keys = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
            raise OutputError(
                f"--resume: {args.scene} is not the scene of the run in {out} (they differ in {', '.join(keys)}; only time.end_s may change): "
                f"give that run's scene ({out}/scene.toml), or none"
            )
        end_s = given["time"]["end_s"]
    threads = sim._resumed_from[1].get("threads")
    if threads is not None and threads != sim._engine.threads:
        print(f"resume: the run used {threads} threads, this one {sim._engine.threads}: the results differ from an uninterrupted run by floating-point reduction order (pass --threads {threads} for the same bits)", file=sys.stderr)
    print(f"resume: continuing {out} from step {sim.step_count} (t = {sim.time:.6g} s)")
    return sim, end_s


def cmd_run(args: argparse.Namespace) -> int:

    out = output_directory(args.out)
    notes: list[str] = []
    resumed_from = None
    if args.resume:
        sim, end_s = _resumed(args, out)
        resumed_from = {"step": sim.step_count, "time_s": sim.time}
    else:
        scene = _load(args.scene)
        _earlier_run(out, args.overwrite)
        if args.auto_off:
            scene, notes = prune(scene, args.auto_off, threads=args.threads)
            for note in notes:
                print(f"auto-off: {note}")
        sim = Simulation(scene, threads=args.threads)
        end_s = sim.scene["time"]["end_s"]
    scene = sim.scene  # the scene that runs (pruned by --auto-off)
    until = end_s if args.until is None else args.until
    t0 = time.perf_counter()
    interrupted = False
    try:
        # the scene's [output] table says what is written (scene.toml, parquet/, vtk/)
        sim.run(until=until, progress=not args.quiet, out=out)
    except KeyboardInterrupt:
        # Ctrl-C stops between two steps: the snapshots so far are whole; say so in the summary
        interrupted = True
    finally:
        sim.close()
    wall = time.perf_counter() - t0
    summary = {
        "scene": scene["name"],
        "scene_hash": scene.hash(),
        "auto_off": notes,
        "simulated_s": sim.time,
        "steps": sim.step_count,
        "wall_s": wall,
        "wall_s_per_simulated_s": wall / max(sim.time, 1e-300),
        "particles": sim.particles().num_rows,
        "last_step": sim.last_report,
        "insertion": sim.insertion_report(),
        "interrupted": interrupted,
        "stopped": sim.stopped,
        "resumed_from": resumed_from,
    }
    summary["warnings"] = [r["warning"] for r in summary["insertion"] if r["warning"]]
    if interrupted:
        (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
        print(f"wrote {out}/summary.json (interrupted at t = {sim.time:.4g} s)", file=sys.stderr)
        raise KeyboardInterrupt
    pictures = _pipe_outputs(scene, out, summary) if "parquet" in scene["output"]["formats"] else []
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    print(f"wrote {out}/: scene.toml, summary.json" + "".join(f", {p.name}/" for p in out.iterdir() if p.is_dir()))
    print(f"simulated {sim.time:.3g} s in {wall:.3g} s wall ({summary['wall_s_per_simulated_s']:.3g} s per simulated s)")
    if "pipe" in summary:
        ps = summary["pipe"]
        if math.isnan(ps["mean_speed_m_s"]):
            print("pipe: no steady window detected in this run (too short, or the test section never filled)")
        else:
            print(
                f"pipe: steady window {ps['t_steady_start_s']:.2f}-{ps['t_steady_end_s']:.2f} s, mean speed {ps['mean_speed_m_s']:.3f} m/s, "
                f"production {ps['production_kg_s']:.3f} kg/s, {ps['n_test_section']:.0f} particles in the test section"
            )
        print(f"pipe: {ps['clusters']:.1f} clusters of 3 or more on average, flow classes {ps['flow_class']}, dispersion index {ps['dispersion_index']:.2f}")
    for p in pictures:
        print(f"picture: {p}")
    for w in summary["warnings"]:
        print(f"warning: {w}", file=sys.stderr)
    if sim.stopped is not None:
        print(f"stopped at t = {sim.time:.4g} s: {sim.stopped}", file=sys.stderr)
    return 0


def _pipe_outputs(scene, out: Path, summary: dict) -> list[Path]:
    """For an inclined-fall-pipe scene: its measurements into ``summary['pipe']``
    and the snapshot and speed-band pictures under ``out/pictures`` (when
    matplotlib is installed). Returns the pictures written."""

    if not an.has_pipe(scene) or not (out / "parquet").is_dir():
        return []
    summary["pipe"] = an.pipe_summary(scene, out / "parquet")
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        print("pictures: skipped (matplotlib is not installed: pip install 'ifprs[plot]')")
        return []

    return plot_run(out)


def cmd_info(args: argparse.Namespace) -> int:

    scene = _load(args.scene)
    info = scene_info(scene, threads=args.threads, probe_s=args.probe_s)
    if args.json:
        print(json.dumps(info, indent=2, default=float))
    else:
        print(format_info(info))
    return 0


def cmd_verify(args: argparse.Namespace) -> int:

    return verify.main(args.cases, quick=args.quick, write_docs=args.write_docs, list_only=args.list, accept_into=args.accept)


def cmd_sweep(args: argparse.Namespace) -> int:

    spec = load_sweep(args.sweep)
    if args.out:
        spec["output"] = args.out

    def report(r):
        tag = "ok    " if r["status"] == "ok" else "FAILED"
        extra = f"{r.get('wall_s', 0):.1f} s" if r["status"] == "ok" else r["error"]
        print(f"[{tag}] {r['case']}: {extra}", flush=True)

    table = run_sweep(spec, scheduler=args.scheduler, n_workers=args.workers, progress=report, resume=args.resume, only=args.only)
    failed = [r for r in table.to_pylist() if r["status"] != "ok"]
    print(f"wrote {spec['output']}/summary.parquet ({table.num_rows} cases, {len(failed)} failed)")
    for r in failed:
        print(f"  failed: {r['case']} (scene parameters {r['params']}): {r['error']}", file=sys.stderr)
    return 1 if failed else 0


def cmd_plot(args: argparse.Namespace) -> int:

    d = Path(args.directory)
    if (d / "summary.parquet").exists():
        import pyarrow.parquet as pq

        t = pq.read_table(d / "summary.parquet")
        out = Path(args.out) if args.out else d / "pictures"
        out.mkdir(parents=True, exist_ok=True)
        paths = [plots.velocity_over_production(t, out / "velocity_over_production.png"), plots.velocity_over_angle(t, out / "velocity_over_angle.png")]
    else:
        paths = plots.plot_run(d, args.out, times=args.times or ())
    for p in paths:
        print(f"wrote {p}")
    return 0


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(prog="ifprs", description="ifprs: semi-resolved CFD-DEM for rocks in inclined fall pipes")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a scene and write its output")
    r.add_argument("scene", nargs="?", help="scene TOML file (default: the built-in default scene)")
    r.add_argument("--out", default="out", help="output directory (default: out)")
    r.add_argument("--until", type=_positive_seconds, default=None, help="simulated end time [s] (default: time.end_s of the scene)")
    r.add_argument("--threads", type=_threads, default=None, help="worker threads (default: all cores)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--overwrite", action="store_true", help="replace the output of an earlier run in --out (else such a directory is refused)")
    r.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint (after Ctrl-C, a kill, or to run it further with --until); SCENE may be left out")
    r.add_argument("--auto-off", type=float, default=0.0, metavar="PROBE_S",
                   help="first probe the scene this many simulated seconds and switch off the fluid-force terms below 1%% of each particle's largest (ifprs.info.prune)")
    r.set_defaults(fn=cmd_run)
    i = sub.add_parser("info", help="resolved parameters, counts, cost and warnings of a scene")
    i.add_argument("scene", nargs="?", help="scene TOML file (default: the built-in default scene)")
    i.add_argument("--threads", type=_threads, default=None, help="worker threads (default: all cores)")
    i.add_argument("--json", action="store_true", help="machine-readable output")
    i.add_argument("--probe-s", type=float, default=0.0, help="also run the scene this many simulated seconds and report its force budget")
    i.set_defaults(fn=cmd_info)
    v = sub.add_parser("verify", help="run verification cases and print their tables")
    v.add_argument("cases", nargs="*", help="case names (default: all); see `ifprs verify --list`")
    v.add_argument("--list", action="store_true", help="list the cases with their one-line descriptions and exit")
    v.add_argument("--quick", action="store_true", help="coarse, fast variants")
    v.add_argument(
        "--accept",
        nargs="?",
        const="python/ifprs/verify/data",
        default=None,
        metavar="DATA_DIR",
        help="make the results the cases' golden outputs (DATA_DIR/<case>/golden-*.json and scenes-*/; default python/ifprs/verify/data under the working directory, i.e. run it from a checkout's root)",
    )
    v.add_argument(
        "--write-docs",
        nargs="?",
        const="docs/verification.md",
        default=None,
        metavar="PATH",
        help="write the tables into PATH (default: docs/verification.md under the working directory, i.e. run it from a checkout's root)",
    )
    v.set_defaults(fn=cmd_verify)
    w = sub.add_parser("sweep", help="run a parameter sweep through Dask")
    w.add_argument("sweep", help="sweep TOML file")
    w.add_argument("--scheduler", default=None, help="address of a Dask scheduler (default: a local cluster)")
    w.add_argument("--workers", type=int, default=None, help="local cluster workers (default: one per core)")
    w.add_argument("--out", default=None, help="output directory (default: the sweep file's 'output')")
    w.add_argument("--resume", action="store_true", help="skip the cases that already have an 'ok' row in OUTPUT/summary.parquet")
    w.add_argument("--only", action="append", default=[], metavar="KEY=VALUE", help="run only the cases with this parameter value, or without it with KEY!=VALUE (repeatable; rows of other cases already in the summary are kept)")
    w.set_defaults(fn=cmd_sweep)
    pl = sub.add_parser("plot", help="PNG pictures of a run directory (snapshots, speed bands) or a sweep (velocity over production/angle)")
    pl.add_argument("directory", help="output directory of `ifprs run` or `ifprs sweep`")
    pl.add_argument("--out", default=None, help="where to write the PNGs (default: DIRECTORY/pictures)")
    pl.add_argument("--times", type=float, nargs="*", help="snapshot times [s] to draw (default: middle and end)")
    pl.set_defaults(fn=cmd_plot)
    args = p.parse_args(argv)
    try:
        return args.fn(args)
    except IfprsError as e:
        print(f"ifprs: error: {type(e).__name__}: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("\nifprs: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
