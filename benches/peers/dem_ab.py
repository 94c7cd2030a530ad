#!/usr/bin/env python3
"""Interleaved wall-time A/B of two `dem_peer` builds on the LIGGGHTS comparison's
pipe (or bed): each round runs every executable once, in turn, so a drifting host
slows them alike; medians over the rounds of the whole run and of dem_peer's phase
timers. Build the older engine's `dem_peer` into its own directory first, e.g.

    git worktree add /tmp/old REV && (cd /tmp/old && cargo build --release -p ifprs-benches --bin dem_peer)
    python3 benches/peers/dem_ab.py /tmp/old/target/release/dem_peer target/release/dem_peer --rounds 11

Extra dem_peer arguments follow `--` (default: the pipe with analytic walls, 1 s, one thread).
"""
import argparse
import json
import re
import statistics
import subprocess
import sys


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("exes", nargs="+", help="dem_peer executables, the baseline first")
    ap.add_argument("--rounds", type=int, default=9)
    argv = sys.argv[1:]
    cut = argv.index("--") if "--" in argv else len(argv)
    a = ap.parse_args(argv[:cut])
    extra = argv[cut + 1:] or ["--scene", "pipe", "--walls", "analytic", "--sim-time", "1.0", "--threads", "1"]
    keys = ("wall", "integrate", "neighbour", "pairs", "walls+gather")
    res = {e: {k: [] for k in keys} for e in a.exes}
    hashes = {e: set() for e in a.exes}
    for _ in range(a.rounds):
        for e in a.exes:
            p = subprocess.run([e, *extra], capture_output=True, text=True, check=True)
            j = json.loads(p.stdout.strip().splitlines()[-1])
            res[e]["wall"].append(j["wall_s"])
            hashes[e].add(j.get("state_hash", "?"))
            m = re.search(r"integrate ([\d.]+), neighbour ([\d.]+), pairs ([\d.]+), walls\+gather ([\d.]+)", p.stderr)
            if m:
                for k, v in zip(keys[1:], m.groups()):
                    res[e][k].append(float(v))
    base = statistics.median(res[a.exes[0]]["wall"])
    print(f"dem_peer {' '.join(extra)}; {a.rounds} interleaved rounds; medians [s]")
    print("| engine | " + " | ".join(keys) + " | baseline / this | state hash |\n|---|" + "---:|" * (len(keys) + 1) + "---|")
    for e in a.exes:
        med = [statistics.median(res[e][k]) if res[e][k] else float("nan") for k in keys]
        print(f"| {e} | " + " | ".join(f"{v:.3f}" for v in med) + f" | {base / med[0]:.3f}x | {','.join(sorted(hashes[e]))} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
