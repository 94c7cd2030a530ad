"""The Python schema and the engine's own scene reader agree key by key.

The engine reads the resolved TOML itself (``crates/engine/src/spec/file.rs``);
the schema (``ifprs.scene_schema``) keeps the defaults, ranges and the
reference. These tests walk the schema: a scene holding every key, every
variant and every optional key is read by the engine; every enum value the
schema allows is read, and one it does not is refused by the engine with the
key named (a typo never selects another model); the scene the engine writes
back is one the schema reads, so neither side has a key the other lacks.
"""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path
from typing import Any, Iterator

import pytest

from ifprs import Scene, _core, scenes
from ifprs import scene_schema as S
from ifprs.errors import SceneError
from ifprs.scene import _strip_none, dumps_toml
from ifprs.schema import _MISSING, ListOf, Param, Table, Variant

ROOT = Path(__file__).resolve().parents[2]


def _value(p: Param) -> Any:
    """A value the schema accepts for `p` (its default where it has one)."""
    if p.default is not _MISSING and p.default is not None:
        return copy.deepcopy(p.default)
    if p.choices:
        x: Any = p.choices[0]
    elif p.type is str:
        x = "rock"  # names the one material
    elif p.type is bool:
        x = True
    else:
        lo = p.min if p.min is not None else 0.0
        hi = p.max if p.max is not None else lo + 1.0
        x = (int(lo) + int(hi)) // 2 if p.type is int else 0.5 * (lo + hi)
    if p.variable_length:
        return [x] * 3
    if p.length:
        return [x] * p.length
    return x


def _variant(v: Variant, k: int) -> dict:
    kind = list(v.variants)[k % len(v.variants)]
    return {v.key: kind, **_every_key(v.variants[kind], k)}


def _every_key(node: Any, k: int = 0) -> Any:
    """Every key of `node`, optional ones included; lists hold one item per variant."""
    if isinstance(node, Param):
        return _value(node)
    if isinstance(node, Variant):
        return _variant(node, k)
    if isinstance(node, ListOf):
        item = node.item
        if isinstance(item, Variant):
            return [_variant(item, i) for i in range(len(item.variants))]
        n = max([len(f.variants) for f in item.fields.values() if isinstance(f, Variant)] or [1])
        return [_every_key(item, i) for i in range(n)]
    assert isinstance(node, Table)
    return {name: _every_key(sub, k) for name, sub in node.fields.items()}


def full_scene() -> dict:
    """The resolved scene with every key the schema has."""
    return _strip_none(S.SCENE.resolve(_every_key(S.SCENE), ""))


def choice_sites(node: Any, value: Any, path: str) -> Iterator[tuple[dict, str, Param, str]]:
    """(table, key, param, key path) of every enum-valued key in `value`."""
    if isinstance(node, Table):
        for name, sub in node.fields.items():
            sub_path = f"{path}.{name}" if path else name
            if isinstance(sub, Param):
                if sub.choices and not sub.variable_length:
                    yield value, name, sub, sub_path
            elif value.get(name) is not None:
                yield from choice_sites(sub, value[name], sub_path)
    elif isinstance(node, ListOf):
        for i, item in enumerate(value):
            yield from choice_sites(node.item, item, f"{path}[{i}]")
    elif isinstance(node, Variant):
        yield from choice_sites(node.variants[value[node.key]], value, path)


def test_a_scene_with_every_key_and_variant_is_read_by_the_engine():
    d = full_scene()
    # the walk reached every variant of every list
    assert {w["shape"] for w in d["dem"]["walls"]} == set(S.WALL.variants)
    assert {g["shape"] for g in d["fluid"]["geometry"]} == set(S.SOLID.variants)
    assert {g["diameter"]["kind"] for g in d["particles"]} == set(S._distribution().variants)
    assert {g["region"]["shape"] for g in d["particles"]} == set(S._region().variants)
    _core.check_scene(dumps_toml(d))


def test_the_scene_the_engine_writes_back_is_one_the_schema_reads_to_the_same_engine_scene():
    # No key the engine writes is unknown to the schema, and no key is lost.
    for d in (full_scene(), scenes.inclined_fall_pipe().to_dict(), scenes.settling_sphere().to_dict()):
        written = _core.check_scene(dumps_toml(d))
        again = _strip_none(S.SCENE.resolve(tomllib.loads(written), ""))  # unknown keys raise here
        assert _core.check_scene(dumps_toml(again)) == written


def test_every_enum_value_the_schema_allows_is_read_and_any_other_is_refused_with_its_key():
    d = full_scene()
    sites = [s for s in choice_sites(S.SCENE, d, "") if not s[3].startswith("output.")]
    assert len(sites) >= 20, [s[3] for s in sites]
    for table, key, param, path in sites:
        original = table[key]
        for choice in param.choices:
            table[key] = choice
            _core.check_scene(dumps_toml(d))
        table[key] = "not_a_choice"
        with pytest.raises(SceneError) as e:
            _core.check_scene(dumps_toml(d))
        msg = str(e.value)
        assert path in msg and all(f"`{c}`" in msg for c in param.choices), (path, msg)
        table[key] = original


def test_the_engine_refuses_unknown_and_missing_keys_even_without_the_schema():
    text = scenes.settling_sphere().to_toml()
    with pytest.raises(SceneError, match=r"fluid\.densty_kg_m3.*unknown field"):
        _core.check_scene(text.replace("density_kg_m3 = 998.2", "densty_kg_m3 = 998.2", 1))
    with pytest.raises(SceneError, match=r"time.*missing field `dt_s`"):
        _core.check_scene(text.replace("dt_s = 0.001\n", "", 1))


@pytest.mark.parametrize("name", ["settling_sphere", "pipe_pour"])
def test_the_rust_test_scenes_are_the_presets_as_written_today(name):
    # crates/engine/tests load these files; regenerate with
    #   python -c "from ifprs import scenes; print(scenes.<name>().to_toml(), end='')" > crates/engine/tests/scenes/<name>.toml
    path = ROOT / "crates" / "engine" / "tests" / "scenes" / f"{name}.toml"
    assert path.read_text() == getattr(scenes, name)().to_toml()


@pytest.mark.parametrize("name", ["checkpoint_dem", "checkpoint_coupled", "checkpoint_mesh"])
def test_the_rust_checkpoint_scenes_pass_the_python_schema_and_resolve_to_themselves(name):
    # crates/engine/tests/checkpoint_restart.rs loads these files (written by the engine's SceneSpec::to_toml);
    # the schema accepts every key and value in them, and resolving adds nothing the engine reads differently
    text = (ROOT / "crates" / "engine" / "tests" / "scenes" / f"{name}.toml").read_text()
    resolved = Scene.from_toml(text).to_toml()
    assert _core.check_scene(resolved) == _core.check_scene(text)


def test_scene_errors_carry_the_key_the_value_and_the_limit_as_attributes():
    # from the schema (Python)
    with pytest.raises(SceneError) as e:
        Scene.from_toml('[[materials]]\nname = "rock"\nrestitution = 2.0\n')
    assert (e.value.key, e.value.value, e.value.limit) == ("materials[0].restitution", 2.0, "[0.01, 1.0]")
    with pytest.raises(SceneError) as e:
        Scene.from_toml('[[materials]]\nname = "rock"\n[fluid]\nturbulence = "lamnar"\n')
    assert (e.value.key, e.value.value) == ("fluid.turbulence", "lamnar") and "wale" in e.value.limit
    # from the engine's own reader (Rust), through the one conversion
    text = scenes.settling_sphere().to_toml().replace('turbulence = "laminar"', 'turbulence = "lamnar"', 1)
    with pytest.raises(SceneError) as e:
        _core.check_scene(text)
    assert (e.value.key, e.value.value) == ("fluid.turbulence", "lamnar") and "`wale`" in e.value.limit
    # errors without a key still have the attributes
    with pytest.raises(SceneError) as e:
        _core.check_scene("seed = = 1")
    assert e.value.key is None and e.value.value is None and e.value.limit is None


def test_the_scene_reference_in_docs_is_what_the_schema_gives():
    # regenerate with `python -m ifprs.scene_schema` from the checkout's root
    assert (ROOT / "docs" / "scene-reference.md").read_text() == S.reference_text()
