"""Build another revision of ifprs once into a cached environment, for same-run A/B benchmarks.

``ensure_env(rev)`` checks out ``rev`` into ``target/against/<hash>/src`` (a detached git
worktree), builds it with its own ``pip install .`` into ``target/against/<hash>/venv``
and returns that environment's Python. The build is done once per commit and reused
(a ``.ready`` marker is written after a successful install). The benchmark scripts run
the older engine in a subprocess with that Python and the current one with this
checkout's ``.venv``, interleaving the two, so both are timed on the same host in the
same minutes (docs/benchmarks.md: hosts differ several-fold in speed).

    .venv/bin/python benches/against.py b7f574a        # build (or find) the cached env
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CACHE = ROOT / "target" / "against"


def resolve(rev: str) -> str:
    """The full commit hash of ``rev`` (a ValueError naming it if git does not know it)."""
    r = subprocess.run(["git", "rev-parse", "--verify", f"{rev}^{{commit}}"], cwd=ROOT, capture_output=True, text=True)
    if r.returncode != 0:
        raise ValueError(f"--against {rev!r}: not a commit of this repository ({r.stderr.strip()})")
    return r.stdout.strip()


def ensure_env(rev: str, quiet: bool = False) -> Path:
    """The Python of a virtual environment with ``rev``'s ifprs installed (built once, then cached)."""
    full = resolve(rev)
    home = CACHE / full[:12]
    py = home / "venv" / "bin" / "python"
    if (home / ".ready").exists() and py.exists():
        return py
    home.mkdir(parents=True, exist_ok=True)
    src = home / "src"
    if not src.exists():
        subprocess.run(["git", "worktree", "add", "--detach", str(src), full], cwd=ROOT, check=True)
    if not py.exists():
        subprocess.run([sys.executable, "-m", "venv", str(home / "venv")], check=True)
    env = dict(os.environ, CARGO_TARGET_DIR=str(home / "target"))
    out = subprocess.DEVNULL if quiet else None
    subprocess.run([str(py), "-m", "pip", "install", "--quiet", str(src)], env=env, check=True, stdout=out)
    (home / ".ready").write_text(full + "\n")
    return py


def describe(rev: str) -> str:
    """``<short hash> (<subject>)`` of a commit, for provenance lines."""
    r = subprocess.run(["git", "log", "-1", "--format=%h (%s)", rev], cwd=ROOT, capture_output=True, text=True)
    return r.stdout.strip() or rev


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: against.py REV")
    print(ensure_env(sys.argv[1]))
