"""Verification cases as data (issue 18, item 6): every case has a folder with what it
compares against and its last accepted output, and a run that moves a result shows up as
a diff against it."""

from __future__ import annotations

import json

import pytest

from ifprs import verify
from ifprs.verify import golden


@pytest.mark.parametrize("name", list(verify.CASES))
def test_every_case_has_a_folder_with_its_references_and_its_accepted_quick_output(name):
    assert golden.check_case_folder(name) == []
    c = golden.load_case(name)
    assert c["description"] == verify.CASES[name].__doc__.strip()
    g = json.loads(golden.golden_path(name, quick=True).read_text())
    assert g["rows"] and g["scenes"], "accept a quick run: ifprs verify --quick --accept"


@pytest.mark.parametrize("name", ["zero_forcing", "wet_restitution"])
def test_the_quick_cases_reproduce_their_golden_output(name):
    """Deterministic one- and two-particle cases: the table and every scene equal the accepted
    ones (or differ by round-off); a change to the physics or a scene default fails here
    until the new output is accepted (`ifprs verify --quick --accept`)."""
    (r,) = verify.run([name], quick=True)
    assert r.golden_diff.status in ("unchanged", "round-off"), r.golden_diff.text()


def _result(value: float, dx: float = 0.02) -> verify.CaseResult:
    return verify.CaseResult("probe", "Probe", ["dx [m]", "u [m/s]", "ok"], [[dx, value, True]], True, "criterion")


def test_a_moved_value_or_a_changed_scene_shows_up_as_a_diff(tmp_path, monkeypatch):
    from ifprs import Scene, scenes

    monkeypatch.setattr(golden, "DATA_DIR", tmp_path)
    scene = scenes.settling_sphere(dx=0.02)
    r = _result(0.7301)
    assert golden.compare("probe", True, r.columns, r.rows, r.passed, [scene]).status == "no golden"
    (tmp_path / "probe").mkdir()
    (tmp_path / "probe" / "case.toml").write_text('name = "probe"\n')
    golden.accept("probe", True, r.columns, r.rows, r.passed, [scene], tmp_path)
    assert Scene.load(tmp_path / "probe" / "scenes-quick" / "000.toml").hash() == scene.hash()
    same = golden.compare("probe", True, r.columns, r.rows, r.passed, [scene])
    assert same.status == "unchanged" and not same.changes
    tiny = _result(0.7301 * (1 + 1e-12))
    assert golden.compare("probe", True, tiny.columns, tiny.rows, True, [scene]).status == "round-off"
    noise = golden.compare("probe", True, r.columns, [[0.02, 0.7301, True]], True, [scene])
    assert noise.status == "unchanged"
    tiny_values = _result(3.6e-16)
    golden.accept("probe", True, tiny_values.columns, tiny_values.rows, True, [scene], tmp_path)
    assert golden.compare("probe", True, r.columns, [[0.02, 5.1e-16, True]], True, [scene]).status == "round-off"
    golden.accept("probe", True, r.columns, r.rows, r.passed, [scene], tmp_path)
    moved = _result(0.7355)
    d = golden.compare("probe", True, moved.columns, moved.rows, True, [scene])
    assert d.status == "moved" and "row 1, u [m/s]: 0.7301 -> 0.7355" in d.text(), d.text()
    other = scenes.settling_sphere(dx=0.01)
    d = golden.compare("probe", True, r.columns, r.rows, True, [other])
    assert d.status == "moved" and "scene 0 differs" in d.text(), d.text()
    failed = golden.compare("probe", True, r.columns, r.rows, False, [scene])
    assert failed.status == "moved" and "criterion: pass -> fail" in failed.text()


def test_a_scene_recorded_before_a_key_was_added_at_its_default_is_not_a_changed_scene(tmp_path, monkeypatch):
    """The golden stores each scene's hash and file; a key the schema gained since (dem.pairs = [] here)
    changes the hash but not the scene: the recorded file, read by today's schema, is today's scene."""
    import json

    from ifprs import scenes

    monkeypatch.setattr(golden, "DATA_DIR", tmp_path)
    scene = scenes.settling_sphere(dx=0.02)
    r = _result(0.7301)
    (tmp_path / "probe").mkdir()
    (tmp_path / "probe" / "case.toml").write_text('name = "probe"\n')
    golden.accept("probe", True, r.columns, r.rows, r.passed, [scene], tmp_path)
    # as an older schema wrote it: without the key, and with the hash of that dict
    f = tmp_path / "probe" / "scenes-quick" / "000.toml"
    text = f.read_text()
    assert "pairs = []\n" in text
    f.write_text(text.replace("pairs = []\n", "", 1))
    g = tmp_path / "probe" / "golden-quick.json"
    rec = json.loads(g.read_text())
    rec["scenes"][0]["hash"] = "0" * 64
    g.write_text(json.dumps(rec))
    d = golden.compare("probe", True, r.columns, r.rows, r.passed, [scene])
    assert d.status == "unchanged" and "older schema" in d.text(), d.text()
    # a real change in the recorded file still is one
    f.write_text(text.replace("dt_s = 0.001", "dt_s = 0.002", 1))
    d = golden.compare("probe", True, r.columns, r.rows, r.passed, [scene])
    assert d.status == "moved" and "scene 0 differs" in d.text(), d.text()
