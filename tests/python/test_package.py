"""The installed package exposes the engine and reports the crate version."""

import re
from pathlib import Path

import ifprs


def test_version_matches_the_workspace_version():
    cargo = (Path(__file__).parents[2] / "Cargo.toml").read_text()
    m = re.search(r'\[workspace\.package\][^\[]*?version\s*=\s*"([^"]+)"', cargo, re.S)
    assert m is not None
    assert ifprs.__version__ == m.group(1)
