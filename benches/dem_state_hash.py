#!/usr/bin/env python3
"""Bit-for-bit check of DEM changes: the final-state hashes of the LIGGGHTS
comparison's scenes (`dem_peer`, built with `cargo build --release -p
ifprs-benches --bin dem_peer`), on 1 and 2 threads. A change that keeps every
floating-point operation and its order prints the same hashes as before it.

    python3 benches/dem_state_hash.py [--exe target/release/dem_peer]
"""
import argparse
import json
import subprocess
import sys
from pathlib import Path

CASES = [
    ("pipe, analytic walls, 1 s", ["--scene", "pipe", "--walls", "analytic", "--sim-time", "1.0"]),
    ("pipe, mesh walls, 0.3 s", ["--scene", "pipe", "--walls", "mesh", "--sim-time", "0.3"]),
    ("bed of 10^4, 300 steps", ["--scene", "bed", "--n", "10000", "--steps", "300"]),
]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    root = Path(__file__).resolve().parents[1]
    ap.add_argument("--exe", default=str(root / "target" / "release" / "dem_peer"))
    a = ap.parse_args()
    if not Path(a.exe).exists():
        print(f"{a.exe} missing: cargo build --release -p ifprs-benches --bin dem_peer", file=sys.stderr)
        return 2
    print("| case | 1 thread | 2 threads |\n|---|---|---|")
    for name, args in CASES:
        row = []
        for t in (1, 2):
            out = subprocess.run([a.exe, *args, "--threads", str(t)], capture_output=True,
                                 text=True, check=True, cwd=root).stdout
            row.append(json.loads(out.strip().splitlines()[-1])["state_hash"])
        print(f"| {name} | {row[0]} | {row[1]} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
