#!/usr/bin/env bash
# The whole test suite of ifprs, from a clean clone:
#   1. a Python virtual environment with the package and its test extras,
#   2. every Rust unit and integration test of the workspace, in release mode
#      (the same build the benchmarks and the Python module use),
#   3. the Python test suite (pytest + hypothesis).
# Slow studies are marked `slow` and excluded here; run them with `ifprs verify`.
# Exits non-zero as soon as any step fails.
set -euo pipefail
cd "$(dirname "$0")/.."

if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
# shellcheck disable=SC1091
. .venv/bin/activate
python -m pip install --quiet --upgrade pip
python -m pip install --quiet ".[test]"

cargo test --release --workspace --exclude ifprs-py
python -m pytest -q
