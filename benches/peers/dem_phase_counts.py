#!/usr/bin/env python3
"""Instruction counts of the DEM's phases (callgrind; repeatable where wall
time on a shared host is not), for the per-phase table issue 21 asks for.

Runs `dem_peer` under `valgrind --tool=callgrind` and reads the inclusive
counts of the phase functions: neighbour rebuild (`DemSystem::rebuild`, which
calls `PairList::build`), pair forces (`pair_pass`), wall contacts with the
gather of second sides (`wall_pass`), and the whole advance; the rest of the
advance (the kicks and drifts, which are inlined into it, and the bookkeeping)
is their difference.

    python3 benches/peers/dem_phase_counts.py [--scene pipe|bed] [--sim-time 1.0] \
        [--exe target/release/dem_peer] [--label TEXT] [-- extra dem_peer args]
"""
import argparse
import re
import subprocess
import sys
import tempfile
from pathlib import Path

PHASES = [
    ("neighbour rebuild", [r"DemSystem>::rebuild\b"]),
    ("pair forces", [r"forces::pair_pass"]),
    ("walls + gather", [r"forces::wall_pass"]),
    ("advance (all)", [r"DemSystem>::advance_on_worker"]),
]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    root = Path(__file__).resolve().parents[2]
    ap.add_argument("--exe", default=str(root / "target" / "release" / "dem_peer"))
    ap.add_argument("--scene", default="pipe")
    ap.add_argument("--sim-time", default="1.0")
    ap.add_argument("--label", default="")
    ap.add_argument("extra", nargs="*")
    a = ap.parse_args()
    args = ["--scene", a.scene, "--threads", "1"]
    args += ["--walls", "analytic", "--sim-time", a.sim_time] if a.scene == "pipe" else []
    args += a.extra
    with tempfile.TemporaryDirectory() as td:
        out = Path(td) / "cg.out"
        run = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
                              a.exe, *args], capture_output=True, text=True, cwd=root)
        if run.returncode != 0:
            print(run.stderr[-2000:], file=sys.stderr)
            return 1
        ann = subprocess.run(["callgrind_annotate", "--inclusive=yes", "--threshold=100", str(out)],
                             capture_output=True, text=True, check=True).stdout
    rows = []
    for line in ann.splitlines():
        m = re.match(r"\s*([\d,]+)\s+\([^)]*\)\s+(\S.*)$", line)
        if m:
            rows.append((int(m.group(1).replace(",", "")), m.group(2)))
    counts = {}
    for name, pats in PHASES:
        tot = 0
        for pat in pats:
            # Each function once: its largest inclusive entry.
            hits = [c for c, f in rows if re.search(pat, f) and "{{closure}}" not in f]
            tot += max(hits, default=0)
        counts[name] = tot
    hashes = re.findall(r'"state_hash":"([0-9a-f]+)"', run.stdout)
    print(f"dem_peer {' '.join(args)}  {a.label}")
    print("| phase | instructions | share |\n|---|---:|---:|")
    total = counts["advance (all)"] or 1
    counts["integration and the rest"] = total - sum(
        counts[k] for k in ("neighbour rebuild", "pair forces", "walls + gather"))
    names = [p for p, _ in PHASES[:-1]] + ["integration and the rest", "advance (all)"]
    for name in names:
        print(f"| {name} | {counts[name] / 1e9:.3f}e9 | {100 * counts[name] / total:.1f} % |")
    print(f"state hash {hashes[0] if hashes else '?'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
