#!/usr/bin/env python3
"""Side-by-side DEM benchmark: ifprs vs LIGGGHTS 3.8 (issue 2, "Must show").

Runs, in one go, for each scene / size / core count:

* LIGGGHTS (Debian package ``liggghts``): 1 process, and ``mpirun -np 2``;
* ifprs through ``target/release/dem_peer`` (built once with
  ``cargo build --release -p ifprs-benches --bin dem_peer``), 1 and 2 threads;

and writes

* a JSON file of raw results to ``benches/peers/results/``
  (``liggghts_<date>.json``, ``ifprs_<date>.json`` or ``compare_<date>.json``
  depending on ``--only``; ``_quick`` is appended for ``--quick``), and
* the Markdown section "DEM vs LIGGGHTS" of ``docs/benchmarks.md`` (only that
  section is replaced; the file is created if missing).

Scenes (same for both engines; LIGGGHTS decks in ``liggghts/``):

bed   N monodisperse 14 mm spheres, 2650 kg/m^3, Hertz + tangential history,
      E 6e7 Pa, nu 0.25, e 0.5, mu 0.5, no rolling friction, dt 5e-5 s, in an
      open-top box about 10 layers deep; settled first (not timed), then
      ``--steps`` steps timed.  Throughput = N * steps / wall time of the
      timed run (LIGGGHTS: its own "Loop time" line).
pipe  550 spheres of the same material in a closed 120 mm x 2.88 m pipe tilted
      60 degrees, 1.0 s simulated; analytic walls and a 20,880-triangle STL.

Every measurement is repeated ``--repeats`` times (default 3) and the median
is reported; the 1/5/15-minute load averages are recorded before each run,
since the machine may be shared.

Only the Python 3.11 standard library and numpy (for the STL) are used.

Examples::

    .venv/bin/python benches/peers/compare_liggghts.py                 # everything
    .venv/bin/python benches/peers/compare_liggghts.py --quick         # bed 1e3, 1e4
    .venv/bin/python benches/peers/compare_liggghts.py --only liggghts
    .venv/bin/python benches/peers/compare_liggghts.py --only ifprs    # reuses latest LIGGGHTS json
"""

from __future__ import annotations

import argparse
import datetime as _dt
import hashlib
import json
import os
import platform
import re
import resource
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

from ifprs.studies import docs as docs_section

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent
DECKS = HERE / "liggghts"
RESULTS = HERE / "results"
DOCS = REPO / "docs" / "benchmarks.md"
SECTION = "DEM vs LIGGGHTS"

# Numbers quoted in issue 2 for LIGGGHTS 3.8 on "this kind of machine".
REFERENCE = {
    "bed_1core_pps": "5.2-7.3e6",
    "bed_2core_pps": "1.0-1.2e7",
    "pipe_analytic_wall_s": 1.8,
    "pipe_mesh_wall_s": 25.0,
}

# Neighbour skins (m) used for LIGGGHTS, chosen from a small sweep on this
# machine (see benches/peers/README.md): 0.1 d for the quiet settled bed (the
# sweep 0.05-0.2 d showed no difference beyond noise); for the fast pipe flow
# 0.5 d with analytic walls and 0.75 d with the mesh, whose triangle
# neighbour lists make every rebuild expensive.
BED_SKIN = 0.0014
PIPE_SKIN = {"analytic": 0.007, "mesh": 0.0105}

LOOP_RE = re.compile(
    r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms"
)


# --------------------------------------------------------------------------- utils


def log(msg: str) -> None:
    print(f"[compare_liggghts {time.strftime('%H:%M:%S')}] {msg}", flush=True)


def speed_probe() -> float:
    """Seconds for a fixed pure-Python loop (about 0.1 s on an idle core).
    The machine is a shared VM whose speed drifts by up to ~2x over minutes
    without any visible load or steal inside it; this probe, taken right
    before every run, shows which runs met a slow phase."""
    t0 = time.perf_counter()
    acc = 0
    for i in range(1_000_000):
        acc += i * i
    return round(time.perf_counter() - t0, 4)


_PROBE_ARRAYS = None


def memory_probe() -> float | None:
    """Seconds for a fixed random gather of 4e6 doubles from a 64 MB array
    (numpy), i.e. a probe of the cache/memory side, which the DEM loops lean
    on and which a noisy neighbour on the host slows without showing as load."""
    global _PROBE_ARRAYS
    try:
        import numpy as np
    except ImportError:
        return None
    if _PROBE_ARRAYS is None:
        rng = np.random.default_rng(1)
        a = rng.random(8_000_000)
        _PROBE_ARRAYS = (a, rng.integers(0, len(a), 4_000_000))
    a, idx = _PROBE_ARRAYS
    best = None
    for _ in range(2):
        t0 = time.perf_counter()
        a[idx].sum()
        dt = time.perf_counter() - t0
        best = dt if best is None else min(best, dt)
    return round(best, 4)


def cpu_steal_jiffies() -> int | None:
    try:
        f = Path("/proc/stat").read_text().splitlines()[0].split()
        return int(f[8])
    except (OSError, IndexError, ValueError):
        return None


def _busy_s() -> float | None:
    """CPU seconds spent busy by the whole machine so far (/proc/stat)."""
    try:
        f = [int(x) for x in Path("/proc/stat").read_text().splitlines()[0].split()[1:]]
        return (sum(f[:8]) - f[3] - f[4]) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


def _children_cpu_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


class Contention:
    """CPU used by *other* processes while one benchmark process runs, as a
    fraction of all cores: (machine busy time - our child's CPU time) /
    (wall time * cores).  0 = we had the machine to ourselves."""

    def __enter__(self):
        self.b0, self.c0, self.t0 = _busy_s(), _children_cpu_s(), time.perf_counter()
        self.st0 = cpu_steal_jiffies()
        return self

    def __exit__(self, *exc):
        self.wall = time.perf_counter() - self.t0
        b1, c1, st1 = _busy_s(), _children_cpu_s(), cpu_steal_jiffies()
        self.result = {}
        if self.b0 is not None and b1 is not None and self.wall > 0:
            other = (b1 - self.b0) - (c1 - self.c0)
            self.result["other_cpu_fraction"] = round(
                max(0.0, other) / (self.wall * (os.cpu_count() or 1)), 3)
        if self.st0 is not None and st1 is not None:
            self.result["cpu_steal_jiffies"] = st1 - self.st0
        return False


QUIET = {"max_wait_s": 0.0, "threshold": 0.2}


def machine_busy_fraction(sample_s: float = 1.0) -> float | None:
    """Fraction of all cores busy over sample_s while this script idles."""
    b0 = _busy_s()
    time.sleep(sample_s)
    b1 = _busy_s()
    if b0 is None or b1 is None:
        return None
    return max(0.0, (b1 - b0) / (sample_s * (os.cpu_count() or 1)))


def wait_quiet() -> dict:
    """Before a timed run, wait (at most QUIET['max_wait_s']) until other
    processes use less than QUIET['threshold'] of the machine."""
    t0 = time.perf_counter()
    busy = machine_busy_fraction()
    while (busy is not None and busy > QUIET["threshold"]
           and time.perf_counter() - t0 < QUIET["max_wait_s"]):
        time.sleep(4.0)
        busy = machine_busy_fraction()
    return {"waited_s": round(time.perf_counter() - t0, 1),
            "busy_fraction_before": None if busy is None else round(busy, 3)}


def load_snapshot(wait: bool = True) -> dict:
    snap = {"quiet": wait_quiet()} if wait else {}
    la = os.getloadavg()
    snap.update({"loadavg_1_5_15": [round(x, 2) for x in la], "speed_probe_s": speed_probe(),
                 "memory_probe_s": memory_probe()})
    try:
        snap["uptime"] = subprocess.run(
            ["uptime"], capture_output=True, text=True, timeout=10
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return snap


def median(xs):
    xs = [x for x in xs if x is not None]
    return statistics.median(xs) if xs else None


def fmt_sci(x) -> str:
    if x is None:
        return "n/a"
    return f"{x:.3g}" if abs(x) < 1e3 else f"{x:.2e}"


def file_hash(*paths: Path, extra: str = "") -> str:
    h = hashlib.sha256(extra.encode())
    for p in paths:
        h.update(p.read_bytes())
    return h.hexdigest()[:12]


# ------------------------------------------------------------------------ LIGGGHTS


class Liggghts:
    def __init__(self, exe: str | None, workdir: Path, timeout: float):
        self.exe = exe or shutil.which("liggghts") or shutil.which("lmp_auto")
        self.mpirun = shutil.which("mpirun")
        self.workdir = workdir
        self.timeout = timeout
        self.env = dict(os.environ)
        # Open MPI refuses to run as root without these.
        self.env.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
        self.env.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")

    def available(self) -> str | None:
        if not self.exe:
            return "no liggghts/lmp_auto executable on PATH (apt-get install -y liggghts)"
        return None

    def version(self) -> str | None:
        if not self.exe:
            return None
        p = self.workdir / "version.in"
        p.write_text('print "ok"\n')
        try:
            out = subprocess.run(
                [self.exe, "-in", str(p), "-log", "none", "-echo", "none"],
                capture_output=True, text=True, timeout=60, cwd=self.workdir, env=self.env,
            ).stdout
        except (OSError, subprocess.SubprocessError):
            return None
        m = re.search(r"LIGGGHTS \(Version ([^)]*)\)", out)
        return m.group(0) if m else out.strip().splitlines()[0] if out.strip() else None

    def mpi_version(self) -> str | None:
        if not self.mpirun:
            return None
        try:
            out = subprocess.run([self.mpirun, "--version"], capture_output=True,
                                 text=True, timeout=30).stdout
            return out.strip().splitlines()[0]
        except (OSError, subprocess.SubprocessError, IndexError):
            return None

    def command(self, nprocs: int, deck: Path, variables: dict, logfile: Path) -> list[str]:
        cmd: list[str] = []
        if nprocs > 1:
            if not self.mpirun:
                raise RuntimeError("mpirun not found (apt-get install -y openmpi-bin)")
            cmd = [self.mpirun, "-np", str(nprocs), "--oversubscribe", "--bind-to", "none"]
            if hasattr(os, "geteuid") and os.geteuid() == 0:
                cmd.append("--allow-run-as-root")
        cmd += [self.exe, "-in", str(deck), "-log", str(logfile), "-echo", "none"]
        for k, v in variables.items():
            cmd += ["-var", k, str(v)]
        return cmd

    def run(self, nprocs: int, deck: Path, variables: dict, tag: str) -> dict:
        logfile = self.workdir / f"log.{tag}"
        cmd = self.command(nprocs, deck, variables, logfile)
        rec = {"cmd": " ".join(cmd), "nprocs": nprocs, "load_before": load_snapshot()}
        with Contention() as cont:
            try:
                p = subprocess.run(cmd, capture_output=True, text=True, cwd=self.workdir,
                                   env=self.env, timeout=self.timeout)
                out, rc = p.stdout + p.stderr, p.returncode
            except subprocess.TimeoutExpired as e:
                out = (e.stdout.decode(errors="replace") if isinstance(e.stdout, bytes)
                       else (e.stdout or ""))
                rc = "timeout"
        rec["process_wall_s"] = round(cont.wall, 3)
        rec.update(cont.result)
        (self.workdir / f"out.{tag}").write_text(out)
        rec["returncode"] = rc
        rec["stdout_file"] = str(self.workdir / f"out.{tag}")
        rec["loops"] = [
            {"loop_s": float(m[0]), "procs": int(m[1]), "steps": int(m[2]), "atoms": int(m[3])}
            for m in LOOP_RE.findall(out)
        ]
        warn: dict[str, int] = {}
        for line in out.splitlines():
            if "WARNING" in line or line.startswith("ERROR"):
                warn[line.strip()] = warn.get(line.strip(), 0) + 1
        rec["warnings"] = warn
        rec["markers"] = [l for l in out.splitlines()
                          if re.match(r"^(BED|PIPE)_[A-Z]+ ", l)]
        if rc != 0:
            rec["error_tail"] = out.strip().splitlines()[-15:]
        return rec


def markers(rec: dict, name: str) -> dict:
    """Parse 'NAME key value key value ...' marker lines printed by the decks."""
    for line in rec.get("markers", []):
        parts = line.split()
        if parts[0] == name:
            d = {}
            for k, v in zip(parts[1::2], parts[2::2]):
                try:
                    d[k] = float(v)
                except ValueError:
                    d[k] = v
            return d
    return {}


def _lg_settle(lg: Liggghts, n: int, settle_np: int, resettle: bool) -> tuple[Path | None, dict]:
    """Settle the bed once per N (not timed); cached by deck hash in workdir."""
    deck_hash = file_hash(DECKS / "bed_settle.in", DECKS / "bed_geometry.in",
                          DECKS / "material.in", DECKS / "bed_walls.in",
                          extra=f"{n}:{BED_SKIN}")
    restart = lg.workdir / f"bed_{n}_{deck_hash}.restart"
    meta = restart.with_suffix(".json")
    if restart.exists() and meta.exists() and not resettle:
        log(f"LIGGGHTS bed N={n}: reusing settled bed {restart.name}")
        settle = json.loads(meta.read_text())
        settle["reused"] = True
        return restart, settle
    log(f"LIGGGHTS bed N={n}: settling (not timed, {settle_np} proc)")
    settle = lg.run(settle_np, DECKS / "bed_settle.in",
                    {"N": n, "deckdir": DECKS, "restart": restart, "skin": BED_SKIN},
                    f"bed_settle_{n}")
    if settle["returncode"] != 0 or not restart.exists():
        log(f"  settling failed: {settle.get('error_tail')}")
        return None, settle
    settle["settled"] = markers(settle, "BED_SETTLED")
    settle["geometry"] = markers(settle, "BED_GEOMETRY")
    meta.write_text(json.dumps(settle, indent=1, default=str))
    log(f"  settled: {settle['settled']} ({settle['process_wall_s']} s)")
    return restart, settle


def _lg_bed_once(lg: Liggghts, n, npr, steps, restart, r) -> dict:
    rec = lg.run(npr, DECKS / "bed_run.in",
                 {"N": n, "deckdir": DECKS, "restart": restart, "steps": steps, "skin": BED_SKIN},
                 f"bed_run_{n}_np{npr}_r{r}")
    timed = [l for l in rec["loops"] if l["steps"] == steps]
    rec["loop_s"] = timed[0]["loop_s"] if timed else None
    rec["atoms"] = timed[0]["atoms"] if timed else None
    rec["particle_steps_per_s"] = rec["atoms"] * steps / rec["loop_s"] if rec["loop_s"] else None
    rec["coordination"] = markers(rec, "BED_CONTACTS").get("coordination")
    rec["vrms_end"] = markers(rec, "BED_TIMED").get("vrms")
    log(f"LIGGGHTS bed N={n} np={npr} rep {r + 1}: loop {rec['loop_s']} s -> "
        f"{fmt_sci(rec['particle_steps_per_s'])} p-steps/s, Z={rec['coordination']}, "
        f"load {rec['load_before']['loadavg_1_5_15']}, probes {rec['load_before']['speed_probe_s']}"
        f"/{rec['load_before']['memory_probe_s']} s, other CPU {rec.get('other_cpu_fraction')}")
    return rec


def _counts(reps) -> dict:
    return {"repeats_clean": sum(map(is_clean, reps)), "repeats_run": len(reps)}


def _lg_bed_summary(n, npr, steps, all_reps, settle) -> dict:
    reps = clean_only(all_reps)
    z = median([r["coordination"] for r in reps])
    return {
        "engine": "liggghts", "scene": "bed", "n": n, "threads": npr, "steps": steps,
        "skin_m": BED_SKIN,
        "particle_steps_per_s": median([r["particle_steps_per_s"] for r in reps]),
        "wall_s": median([r["loop_s"] for r in reps]),
        "coordination": z,
        "contacts_per_particle": z,
        "pairs_per_particle": z / 2 if z is not None else None,
        "settle": {k: settle.get(k) for k in ("settled", "geometry", "process_wall_s",
                                               "warnings", "cmd", "reused") if k in settle},
        **_counts(all_reps),
        "repeats": all_reps,
    }


def _lg_pipe_once(lg: Liggghts, walls, npr, sim_time, stl, r) -> dict:
    nsteps = round(sim_time / 5e-5)
    rec = lg.run(npr, DECKS / "pipe.in",
                 {"deckdir": DECKS, "walls": walls, "stl": stl, "simtime": sim_time,
                  "skin": PIPE_SKIN[walls]},
                 f"pipe_{walls}_np{npr}_r{r}")
    timed = [l for l in rec["loops"] if l["steps"] == nsteps]
    rec["loop_s"] = timed[0]["loop_s"] if timed else None
    rec["final"] = markers(rec, "PIPE_DONE")
    log(f"LIGGGHTS pipe {walls} np={npr} rep {r + 1}: loop {rec['loop_s']} s "
        f"(process {rec['process_wall_s']} s), load {rec['load_before']['loadavg_1_5_15']}, "
        f"probes {rec['load_before']['speed_probe_s']}/{rec['load_before']['memory_probe_s']} s, "
        f"other CPU {rec.get('other_cpu_fraction')}")
    return rec


def _lg_pipe_summary(walls, npr, sim_time, all_reps) -> dict:
    reps = clean_only(all_reps)
    nsteps = round(sim_time / 5e-5)
    wall = median([r["loop_s"] for r in reps])
    return {
        "engine": "liggghts", "scene": "pipe", "walls": walls, "n": 550, "threads": npr,
        "steps": nsteps, "sim_time_s": sim_time, "skin_m": PIPE_SKIN[walls],
        "wall_s": wall,
        "particle_steps_per_s": 550 * nsteps / wall if wall else None,
        **_counts(all_reps),
        "repeats": all_reps,
    }


def make_stl(path: Path) -> None:
    import make_pipe_stl  # benches/peers/make_pipe_stl.py (the script's folder is on sys.path); needs numpy

    make_pipe_stl.main([str(path), "--check"])


# --------------------------------------------------------------------------- ifprs


class Ifprs:
    def __init__(self, timeout: float):
        target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
        if not target.is_absolute():
            target = REPO / target
        self.exe = target / "release" / "dem_peer"
        self.timeout = timeout
        self.reason: str | None = None

    def build(self, do_build: bool) -> None:
        if do_build:
            cmd = ["cargo", "build", "--release", "-p", "ifprs-benches", "--bin", "dem_peer"]
            log("building ifprs: " + " ".join(cmd))
            try:
                p = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=3600)
                if p.returncode != 0:
                    tail = (p.stderr or p.stdout).strip().splitlines()[-3:]
                    self.reason = "cargo build failed: " + " | ".join(tail)
            except (OSError, subprocess.SubprocessError) as e:
                self.reason = f"cargo build could not run: {e}"
        if not self.exe.exists():
            self.reason = self.reason or f"{self.exe} does not exist"
        elif self.reason:
            # A binary from an earlier build is not what the sources say now.
            self.reason += " (an older target/release/dem_peer exists; not used)"
        if self.reason:
            log("ifprs not available: " + self.reason)

    def run(self, args: list[str]) -> dict:
        cmd = [str(self.exe)] + args
        rec = {"cmd": " ".join(cmd), "load_before": load_snapshot()}
        with Contention() as cont:
            try:
                p = subprocess.run(cmd, capture_output=True, text=True, timeout=self.timeout,
                                   cwd=REPO)
                rc, stdout, stderr = p.returncode, p.stdout, p.stderr
            except subprocess.TimeoutExpired:
                rc, stdout, stderr = "timeout", "", ""
        rec["process_wall_s"] = round(cont.wall, 3)
        rec.update(cont.result)
        rec["returncode"] = rc
        result = None
        for line in stdout.splitlines():
            line = line.strip()
            if line.startswith("{"):
                try:
                    obj = json.loads(line)
                except json.JSONDecodeError:
                    continue
                if obj.get("engine") == "ifprs":
                    result = obj
        rec["result"] = result
        if rc != 0 or result is None:
            rec["error_tail"] = (stderr or stdout).strip().splitlines()[-15:]
        return rec


def _us_bed_once(ip: Ifprs, n, t, steps, r) -> dict:
    rec = ip.run(["--scene", "bed", "--n", str(n), "--threads", str(t), "--steps", str(steps)])
    res = rec["result"] or {}
    log(f"ifprs    bed N={n} threads={t} rep {r + 1}: "
        f"{fmt_sci(res.get('particle_steps_per_s'))} p-steps/s, "
        f"contacts/particle {res.get('contacts_per_particle')}, "
        f"other CPU {rec.get('other_cpu_fraction')}"
        + (f" ERROR {rec.get('error_tail')}" if rec.get("error_tail") else ""))
    return rec


def _us_bed_summary(n, t, steps, all_reps) -> dict:
    reps = clean_only([r for r in all_reps if r["result"]]) or all_reps
    ok = [r["result"] for r in reps if r["result"]]
    return {
        "engine": "ifprs", "scene": "bed", "n": n, "threads": t, "steps": steps,
        "particle_steps_per_s": median([o.get("particle_steps_per_s") for o in ok]),
        "wall_s": median([o.get("wall_s") for o in ok]),
        "contacts_per_particle": median([o.get("contacts_per_particle") for o in ok]),
        "error": None if ok else "no result (see repeats[].error_tail)",
        **_counts(all_reps),
        "repeats": all_reps,
    }


def _us_pipe_once(ip: Ifprs, walls, t, sim_time, stl, r) -> dict:
    rec = ip.run(["--scene", "pipe", "--walls", walls, "--stl", str(stl),
                  "--sim-time", str(sim_time), "--threads", str(t)])
    res = rec["result"] or {}
    log(f"ifprs    pipe {walls} threads={t} rep {r + 1}: wall {res.get('wall_s')} s, "
        f"other CPU {rec.get('other_cpu_fraction')}"
        + (f" ERROR {rec.get('error_tail')}" if rec.get("error_tail") else ""))
    return rec


def _us_pipe_summary(walls, t, sim_time, all_reps) -> dict:
    reps = clean_only([r for r in all_reps if r["result"]]) or all_reps
    ok = [r["result"] for r in reps if r["result"]]
    return {
        "engine": "ifprs", "scene": "pipe", "walls": walls, "n": 550, "threads": t,
        "sim_time_s": sim_time,
        "wall_s": median([o.get("wall_s") for o in ok]),
        "particle_steps_per_s": median([o.get("particle_steps_per_s") for o in ok]),
        "error": None if ok else "no result (see repeats[].error_tail)",
        **_counts(all_reps),
        "repeats": all_reps,
    }


CONTENTION = {"max_other_cpu": 0.15, "max_retries": 3}


def is_clean(rec: dict) -> bool:
    f = rec.get("other_cpu_fraction")
    return f is None or f <= CONTENTION["max_other_cpu"]


def clean_only(reps: list[dict]) -> list[dict]:
    """Repeats not disturbed by other processes; all of them if none is clean."""
    ok = [r for r in reps if is_clean(r)]
    return ok or reps


def _interleaved(jobs, repeats) -> list[list[dict]]:
    """jobs: callables taking the repeat index.  Runs them in turn (engine A,
    engine B, A, B, ...) until each has `repeats` clean repeats or has used
    CONTENTION['max_retries'] extra tries; a repeat during which other
    processes used more than CONTENTION['max_other_cpu'] of the machine is
    kept in the record, flagged, and redone."""
    reps: list[list[dict]] = [[] for _ in jobs]
    for attempt in range(repeats + CONTENTION["max_retries"]):
        for k, job in enumerate(jobs):
            if sum(map(is_clean, reps[k])) >= repeats or attempt >= repeats + CONTENTION["max_retries"]:
                continue
            rec = job(attempt)
            rec["contended"] = not is_clean(rec)
            if rec["contended"]:
                log(f"  (other processes used {rec.get('other_cpu_fraction')} of the machine "
                    "during that run: flagged, will be repeated)")
            reps[k].append(rec)
        if all(sum(map(is_clean, r)) >= repeats for r in reps):
            break
    return reps


def run_all(lg: Liggghts | None, ip: Ifprs | None, scenes, sizes, threads, pipe_threads,
            walls_list, steps, sim_time, repeats, resettle, stl, checkpoint=None,
            previous=None) -> list[dict]:
    """Run every configuration; the two engines' repeats are interleaved
    (LIGGGHTS, ifprs, LIGGGHTS, ...) so both meet the same machine phases.
    checkpoint(results_so_far) is called after every configuration."""
    class _Out(list):
        def append(self, item):
            super().append(item)
            if checkpoint is not None:
                checkpoint(list(self))

    out = _Out()
    previous = previous or {}

    def reuse(key):
        """A LIGGGHTS summary from --resume with enough undisturbed repeats."""
        old = previous.get(key)
        if old is not None:
            log(f"LIGGGHTS {key}: reused from --resume file")
        return old
    if "bed" in scenes:
        for n in sizes:
            restart, settle = (None, {})
            need_lg = lg is not None and any(
                ("bed", n, t) not in previous for t in threads)
            if need_lg:
                restart, settle = _lg_settle(lg, n, max(threads), resettle)
                if restart is None:
                    log(f"LIGGGHTS bed N={n}: settling failed, no LIGGGHTS bed numbers")
            for t in threads:
                jobs, kinds = [], []
                old = reuse(("bed", n, t)) if lg is not None else None
                if old is not None:
                    out.append(old)
                elif lg is not None and restart is not None:
                    jobs.append(lambda r, t=t: _lg_bed_once(lg, n, t, steps, restart, r))
                    kinds.append("lg")
                if ip is not None:
                    jobs.append(lambda r, t=t: _us_bed_once(ip, n, t, steps, r))
                    kinds.append("us")
                for kind, reps in zip(kinds, _interleaved(jobs, repeats)):
                    out.append(_lg_bed_summary(n, t, steps, reps, settle) if kind == "lg"
                               else _us_bed_summary(n, t, steps, reps))
    if "pipe" in scenes:
        for walls in walls_list:
            for t in pipe_threads:
                jobs, kinds = [], []
                old = reuse(("pipe", walls, t)) if lg is not None else None
                if old is not None:
                    out.append(old)
                elif lg is not None:
                    jobs.append(lambda r, t=t, w=walls: _lg_pipe_once(lg, w, t, sim_time, stl, r))
                    kinds.append("lg")
                if ip is not None:
                    jobs.append(lambda r, t=t, w=walls: _us_pipe_once(ip, w, t, sim_time, stl, r))
                    kinds.append("us")
                for kind, reps in zip(kinds, _interleaved(jobs, repeats)):
                    out.append(_lg_pipe_summary(walls, t, sim_time, reps) if kind == "lg"
                               else _us_pipe_summary(walls, t, sim_time, reps))
    return out


# ---------------------------------------------------------------------------- docs


def _find(results, engine, scene, threads, n=None, walls=None):
    for r in results:
        if (r.get("engine") == engine and r.get("scene") == scene
                and r.get("threads") == threads
                and (n is None or r.get("n") == n)
                and (walls is None or r.get("walls") == walls)):
            return r
    return None


def _dagger(r, repeats) -> str:
    if r is None or "repeats_clean" not in r:
        return ""
    return "†" if r["repeats_clean"] < repeats else ""


def _ours_cell(r, key, ifprs_state, digits=None, repeats=0):
    if r is None:
        return ifprs_state
    if r.get(key) is None:
        return "failed"
    v = r[key]
    return (f"{v:.{digits}f}" if digits is not None else fmt_sci(v)) + _dagger(r, repeats)


def render_section(data: dict) -> str:
    res = data["results"]
    meta = data["meta"]
    ifprs_state = "pending" if not meta.get("ifprs_available") else "not run"
    L = []
    L.append(f"## {SECTION}")
    L.append("")
    vm = re.search(r"LIGGGHTS-PUBLIC [0-9.]+", meta.get("liggghts_version") or "")
    L.append("Side-by-side with " + (vm.group(0) if vm else "LIGGGHTS 3.8")
             + " (Debian package `liggghts`, Open MPI build), as asked by issue 2. "
             "Same scenes for both engines; LIGGGHTS decks in `benches/peers/liggghts/`, "
             "driver `benches/peers/compare_liggghts.py`, raw results in "
             f"`benches/peers/results/{data['results_file']}`.")
    L.append("")
    L.append(f"- Measured {meta['date']} on {meta['cpu']} ({meta['cpu_count']} logical CPUs, "
             "shared with other work: load averages are recorded before every run in the JSON; "
             f"this run's 1-min load ranged {meta.get('load_range', 'n/a')}; fixed probes taken "
             f"before every run: CPU loop {meta.get('speed_probe_range_s', 'n/a')} s, memory "
             f"gather {meta.get('memory_probe_range_s', 'n/a')} s; CPU share used by other "
             f"processes during the runs {meta.get('other_cpu_fraction_range', 'not recorded')}).")
    q = meta.get("quiet_wait") or {}
    if q.get("max_wait_s"):
        L.append(f"- Before each run the driver waited (up to {q['max_wait_s']:g} s) until other "
                 f"processes used less than {q['threshold']:.0%} of the machine.")
    c = meta.get("contention_policy") or {}
    if c:
        L.append(f"- A run during which other processes used more than {c['max_other_cpu']:.0%} "
                 f"of the machine is flagged and redone (up to {c['max_retries']} extra tries); "
                 "the median is over the undisturbed runs. † marks a cell with fewer than "
                 f"{meta['repeats']} undisturbed runs (median over all its runs then), "
                 "or one from a run in which contention was not yet measured; read † numbers "
                 "as lower bounds for that engine, and a ratio next to one with care.")
    L.append(f"- Median of {meta['repeats']} runs each. LIGGGHTS time = its own `Loop time` "
             "of the timed `run` only (setup, mesh import and the settling of the bed are not "
             "timed); ifprs time = `wall_s` printed by `dem_peer`.")
    L.append("- Cores: LIGGGHTS 1 = one process, 2 = `mpirun -np 2 --bind-to none`; "
             "ifprs 1/2 = `--threads 1/2`.")
    L.append("- Material: 14 mm spheres, 2650 kg/m^3, Hertz + tangential history, E 6e7 Pa, "
             "nu 0.25, e 0.5, mu 0.5, no rolling friction, dt 5e-5 s. LIGGGHTS neighbour skin "
             f"{BED_SKIN * 1e3:g} mm (bed), {PIPE_SKIN['analytic'] * 1e3:g} mm (pipe, analytic) "
             f"and {PIPE_SKIN['mesh'] * 1e3:g} mm (pipe, mesh), chosen from a small sweep.")
    if meta.get("resumed_from"):
        L.append("- Assembled (`--no-run --resume`) from the measurement runs "
                 + ", ".join(f"`{Path(f).name}`" for f in meta["resumed_from"])
                 + " (later files win per configuration); all their runs are in the JSON.")
    if not meta.get("ifprs_available"):
        L.append(f"- ifprs: **pending** — {meta.get('ifprs_reason', 'not run')}.")
    L.append("")
    bed = sorted({(r["n"]) for r in res if r.get("scene") == "bed"})
    if bed:
        L.append(f"### Settled bed, {data['meta']['steps']} timed steps (particle-steps per second)")
        L.append("")
        L.append("Contacts/particle = mean coordination number (particle-particle contacts "
                 "counted for both partners, walls excluded, from LIGGGHTS's `compute contact/atom`); "
                 "pairs per particle is half of it. The ifprs column is `contacts_per_particle` "
                 "as printed by `dem_peer`, which must use the same definition.")
        L.append("")
        L.append("| N | cores | LIGGGHTS p-steps/s | ifprs p-steps/s | ifprs / LIGGGHTS "
                 "| LIGGGHTS contacts/particle | ifprs contacts/particle |")
        L.append("|---:|---:|---:|---:|---:|---:|---:|")
        threads = sorted({r["threads"] for r in res if r.get("scene") == "bed"})
        for n in bed:
            for t in threads:
                lg = _find(res, "liggghts", "bed", t, n=n)
                us = _find(res, "ifprs", "bed", t, n=n)
                if lg is None and us is None:
                    continue
                lp = lg.get("particle_steps_per_s") if lg else None
                up = us.get("particle_steps_per_s") if us else None
                ratio = (f"{up / lp:.2f}" + ("†" if _dagger(lg, meta["repeats"]) or _dagger(us, meta["repeats"]) else "")
                         if (lp and up) else ifprs_state if us is None else "n/a")
                lz = lg.get("coordination") if lg else None
                L.append(f"| {n:,} | {t} | "
                         f"{fmt_sci(lp) + _dagger(lg, meta['repeats']) if lg else 'not run'} | "
                         f"{_ours_cell(us, 'particle_steps_per_s', ifprs_state, repeats=meta['repeats'])}"
                         f" | {ratio} | "
                         f"{f'{lz:.2f}' if lz is not None else 'n/a'} | "
                         f"{_ours_cell(us, 'contacts_per_particle', ifprs_state, 2)} |")
        L.append("")
        L.append(f"Issue 2's reference for LIGGGHTS: {REFERENCE['bed_1core_pps']} p-steps/s on one "
                 f"core, {REFERENCE['bed_2core_pps']} on two, for 10^3-10^5 particles.")
        L.append("")
    pipe = [r for r in res if r.get("scene") == "pipe"]
    if pipe:
        L.append("### Pipe, 550 spheres, 1 s simulated (wall seconds)")
        L.append("")
        L.append("| walls | cores | LIGGGHTS wall s | ifprs wall s | speed-up (LIGGGHTS / ifprs) |")
        L.append("|---|---:|---:|---:|---:|")
        threads = sorted({r["threads"] for r in pipe})
        for walls in ("analytic", "mesh"):
            for t in threads:
                lg = _find(res, "liggghts", "pipe", t, walls=walls)
                us = _find(res, "ifprs", "pipe", t, walls=walls)
                if lg is None and us is None:
                    continue
                lw = lg.get("wall_s") if lg else None
                uw = us.get("wall_s") if us else None
                ratio = (f"{lw / uw:.2f}" + ("†" if _dagger(lg, meta["repeats"]) or _dagger(us, meta["repeats"]) else "")
                         if (lw and uw) else ifprs_state if us is None else "n/a")
                label = "analytic (cylinder + 2 planes)" if walls == "analytic" else "mesh (20,880 triangles)"
                L.append(f"| {label} | {t} | "
                         f"{f'{lw:.2f}' + _dagger(lg, meta['repeats']) if lw else 'not run'} | "
                         f"{_ours_cell(us, 'wall_s', ifprs_state, 2, meta['repeats'])} | {ratio} |")
        L.append("")
        for t in threads:
            parts = []
            for eng in ("liggghts", "ifprs"):
                a = _find(res, eng, "pipe", t, walls="analytic")
                m = _find(res, eng, "pipe", t, walls="mesh")
                if a and m and a.get("wall_s") and m.get("wall_s"):
                    parts.append(f"{'LIGGGHTS' if eng == 'liggghts' else 'ifprs'} "
                                 f"{m['wall_s'] / a['wall_s']:.1f}x")
                elif eng == "ifprs":
                    parts.append(f"ifprs {ifprs_state}")
            if parts:
                L.append(f"Mesh / analytic cost on {t} core(s): " + ", ".join(parts)
                         + " (target for ifprs: at most 1.5x).")
        L.append("")
        L.append(f"Issue 2's reference for LIGGGHTS: {REFERENCE['pipe_analytic_wall_s']} s with "
                 f"analytic walls, {REFERENCE['pipe_mesh_wall_s']:g} s with the mesh.")
        L.append("")
    L.append("Reproduce: `python3 benches/peers/compare_liggghts.py` with numpy available "
             "(e.g. `.venv/bin/python`); `--quick` for 10^3 and 10^4 only, `--only liggghts|ifprs`, "
             "`--sizes`, `--steps`, `--repeats`. See `benches/peers/README.md`.")
    L.append("")
    return "\n".join(L)


def replace_section(text: str, section: str) -> str:
    """Replace the '## DEM vs LIGGGHTS' section (up to the next heading of level
    1 or 2) in text, or append it."""
    return docs_section.replace_section(text, SECTION, section)


def write_docs(data: dict) -> None:
    section = render_section(data)
    if DOCS.exists():
        text = DOCS.read_text()
    else:
        DOCS.parent.mkdir(parents=True, exist_ok=True)
        text = "# Benchmarks\n"
    DOCS.write_text(replace_section(text, section))
    log(f"wrote section '{SECTION}' of {DOCS.relative_to(REPO)}")


# ---------------------------------------------------------------------------- main


def parse_list(s: str, conv=int):
    return [conv(float(x)) if conv is int else conv(x) for x in s.split(",") if x.strip()]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="1000,10000,100000",
                    help="bed particle counts, comma separated (default 1e3,1e4,1e5)")
    ap.add_argument("--quick", action="store_true", help="bed at 1e3 and 1e4 only")
    ap.add_argument("--steps", type=int, default=2000, help="timed bed steps (default 2000)")
    ap.add_argument("--only", choices=["liggghts", "ifprs"], help="run one engine only")
    ap.add_argument("--scenes", default="bed,pipe", help="bed,pipe (default both)")
    ap.add_argument("--threads", default="1,2", help="core counts for the bed (default 1,2)")
    ap.add_argument("--pipe-threads", default="1", help="core counts for the pipe (default 1)")
    ap.add_argument("--walls", default="analytic,mesh", help="pipe wall variants")
    ap.add_argument("--sim-time", type=float, default=1.0, help="pipe simulated time, s")
    ap.add_argument("--repeats", type=int, default=3, help="repeats per measurement (median)")
    ap.add_argument("--reuse-liggghts", metavar="JSON|latest",
                    help="take LIGGGHTS results from a results JSON instead of running it "
                         "(default with --only ifprs: latest full results/liggghts_*.json)")
    ap.add_argument("--resettle", action="store_true", help="settle the LIGGGHTS beds anew")
    ap.add_argument("--resume", metavar="JSON", action="append", default=[],
                    help="results or work/partial_results.json of an interrupted run: its "
                         "LIGGGHTS measurements with enough undisturbed repeats are kept, "
                         "the rest is run (repeatable; later files win)")
    ap.add_argument("--no-build", action="store_true", help="don't run cargo build")
    ap.add_argument("--no-run", action="store_true",
                    help="run nothing: write the JSON and docs from the --resume files' "
                         "LIGGGHTS results (all of them, undisturbed or not)")
    ap.add_argument("--no-docs", action="store_true", help="don't touch docs/benchmarks.md")
    ap.add_argument("--liggghts-exe", help="LIGGGHTS executable (default: liggghts on PATH)")
    ap.add_argument("--workdir", default=str(HERE / "work"),
                    help="logs, restart files, STL (default benches/peers/work, git-ignored)")
    ap.add_argument("--out", help="results JSON path (default results/<engines>_<date>.json)")
    ap.add_argument("--timeout", type=float, default=3600, help="per-run timeout, s")
    ap.add_argument("--wait-quiet", type=float, default=120, metavar="S",
                    help="before each timed run wait up to S seconds until other processes "
                         "use less than --quiet-threshold of the machine (default 120; 0 = off)")
    ap.add_argument("--max-other-cpu", type=float, default=0.15,
                    help="a run during which other processes used more than this fraction of "
                         "the machine is flagged and redone (default 0.15)")
    ap.add_argument("--max-retries", type=int, default=3,
                    help="extra tries per measurement for flagged runs (default 3)")
    ap.add_argument("--quiet-threshold", type=float, default=0.2,
                    help="machine busy fraction counted as quiet (default 0.2)")
    args = ap.parse_args(argv)

    QUIET["max_wait_s"], QUIET["threshold"] = args.wait_quiet, args.quiet_threshold
    CONTENTION["max_other_cpu"], CONTENTION["max_retries"] = args.max_other_cpu, args.max_retries
    sizes = [1000, 10000] if args.quick else parse_list(args.sizes)
    scenes = parse_list(args.scenes, str)
    threads = parse_list(args.threads)
    pipe_threads = parse_list(args.pipe_threads)
    walls = parse_list(args.walls, str)
    workdir = Path(args.workdir).resolve()
    workdir.mkdir(parents=True, exist_ok=True)
    RESULTS.mkdir(parents=True, exist_ok=True)

    run_lg = args.only in (None, "liggghts")
    run_us = args.only in (None, "ifprs")
    reuse = args.reuse_liggghts
    if args.only == "ifprs" and reuse is None:
        reuse = "latest"
    if reuse:
        run_lg = False

    date = _dt.date.today().isoformat()
    lg = Liggghts(args.liggghts_exe, workdir, args.timeout)
    meta = {
        "date": date,
        "started": _dt.datetime.now().isoformat(timespec="seconds"),
        "host": platform.node(),
        "cpu": docs_section.cpu_model(),
        "cpu_count": os.cpu_count(),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "git_commit": docs_section.git_commit(REPO),
        "sizes": sizes, "steps": args.steps, "threads": threads, "pipe_threads": pipe_threads,
        "walls": walls, "scenes": scenes, "sim_time_s": args.sim_time, "repeats": args.repeats,
        "liggghts_skin_m": {"bed": BED_SKIN, "pipe": PIPE_SKIN},
        "quiet_wait": dict(QUIET),
        "contention_policy": dict(CONTENTION),
        "load_at_start": load_snapshot(wait=False),
        "argv": sys.argv[1:],
    }
    results: list[dict] = []

    stl = workdir / "pipe.stl"
    if "pipe" in scenes:
        make_stl(stl)

    lg_active = None
    if run_lg:
        why = lg.available()
        if why:
            log("LIGGGHTS not available: " + why)
            meta["liggghts_reason"] = why
        else:
            lg_active = lg
            meta["liggghts_exe"] = lg.exe
            meta["liggghts_version"] = lg.version()
            meta["mpirun_version"] = lg.mpi_version()
            log(f"LIGGGHTS: {meta['liggghts_version']} ({lg.exe}); {meta['mpirun_version']}")
    elif reuse:
        path = None
        if reuse == "latest":
            cands = sorted(p for p in RESULTS.glob("liggghts_*.json")
                           if re.fullmatch(r"liggghts_\d{4}-\d\d-\d\d\.json", p.name))
            path = cands[-1] if cands else None
        else:
            path = Path(reuse)
        if path and path.exists():
            old = json.loads(path.read_text())
            results += [r for r in old["results"] if r.get("engine") == "liggghts"]
            for k in ("liggghts_version", "mpirun_version", "liggghts_exe", "load_range"):
                if k in old.get("meta", {}):
                    meta["liggghts_" + k if k == "load_range" else k] = old["meta"][k]
            meta["liggghts_results_from"] = str(
                path.resolve().relative_to(REPO) if path.resolve().is_relative_to(REPO) else path)
            log(f"LIGGGHTS results reused from {path}")
        else:
            log("no LIGGGHTS results to reuse")

    ip = Ifprs(args.timeout)
    us_active = None
    meta["ifprs_available"] = False
    if run_us:
        ip.build(not args.no_build)
        if ip.reason is None:
            us_active = ip
            meta["ifprs_available"] = True
            meta["ifprs_exe"] = str(ip.exe)
        else:
            meta["ifprs_reason"] = ip.reason
    else:
        meta["ifprs_reason"] = ("not measured in this pass (`--only liggghts`); "
                                "`.venv/bin/python benches/peers/compare_liggghts.py --only ifprs` "
                                "fills these columns, reusing the LIGGGHTS numbers")

    previous = {}
    for f in args.resume:
        for r in json.loads(Path(f).read_text()).get("results", []):
            if r.get("engine") != "liggghts" or r.get("steps") is None:
                continue
            if r.get("scene") == "bed" and r.get("steps") != args.steps:
                continue
            if "repeats_clean" not in r:
                # from a run before contention was measured: count it as disturbed
                r["repeats_clean"] = 0
                r["contention_not_measured"] = True
            if r.get("repeats_clean", 0) < args.repeats and not args.no_run:
                continue
            key = (("bed", r["n"], r["threads"]) if r["scene"] == "bed"
                   else ("pipe", r["walls"], r["threads"]))
            previous[key] = r
    if previous:
        meta["resumed_from"] = args.resume
    partial = workdir / "partial_results.json"

    def checkpoint(done):
        partial.write_text(json.dumps({"meta": meta, "results": results + done}, indent=1,
                                      default=str) + "\n")

    if args.no_run:
        lg_active = us_active = None
        results += list(previous.values())
        meta["liggghts_version"] = meta.get("liggghts_version") or lg.version()
    else:
        results += run_all(lg_active, us_active, scenes, sizes, threads, pipe_threads, walls,
                           args.steps, args.sim_time, args.repeats, args.resettle, stl,
                           checkpoint, previous)

    loads = [rep["load_before"]["loadavg_1_5_15"][0]
             for r in results for rep in r.get("repeats", []) if "load_before" in rep]
    probes = [rep["load_before"]["speed_probe_s"]
              for r in results for rep in r.get("repeats", []) if "load_before" in rep]
    mprobes = [rep["load_before"].get("memory_probe_s")
               for r in results for rep in r.get("repeats", []) if "load_before" in rep]
    mprobes = [x for x in mprobes if x is not None]
    if loads:
        meta["load_range"] = f"{min(loads):.2f}-{max(loads):.2f}"
        meta["speed_probe_range_s"] = f"{min(probes):.3f}-{max(probes):.3f}"
    others = [rep.get("other_cpu_fraction")
              for r in results for rep in r.get("repeats", []) if "load_before" in rep]
    others = [x for x in others if x is not None]
    if others:
        meta["other_cpu_fraction_range"] = f"{min(others):.2f}-{max(others):.2f}"
    if mprobes:
        meta["memory_probe_range_s"] = f"{min(mprobes):.3f}-{max(mprobes):.3f}"
    meta["finished"] = _dt.datetime.now().isoformat(timespec="seconds")

    engines = "compare" if (run_us and (run_lg or reuse)) else ("ifprs" if run_us else "liggghts")
    out = Path(args.out) if args.out else RESULTS / (
        f"{engines}_{date}{'_quick' if args.quick else ''}.json")
    data = {"meta": meta, "results": results, "results_file": out.name}
    out.write_text(json.dumps(data, indent=1, default=str) + "\n")
    log(f"wrote {out}")

    # summary on stdout
    for r in results:
        if r.get("scene") == "bed":
            print(f"{r['engine']:8s} bed  N={r['n']:>7} cores={r.get('threads')} "
                  f"p-steps/s={fmt_sci(r.get('particle_steps_per_s'))} "
                  f"contacts/particle={r.get('contacts_per_particle')}")
        else:
            print(f"{r['engine']:8s} pipe {r.get('walls'):8s} cores={r.get('threads')} "
                  f"wall_s={r.get('wall_s')}")
    if not args.no_docs:
        write_docs(data)
    return 0


if __name__ == "__main__":
    sys.exit(main())
