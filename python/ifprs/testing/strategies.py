"""Hypothesis strategies for ifprs scenes.

``valid_scenes()`` draws scene dicts that satisfy the schema and every
cross-field rule; ``invalid_scenes()`` draws a valid scene with exactly one
defect and returns ``(scene_dict, key_fragment)`` where ``key_fragment`` is
the key path the resulting :class:`ifprs.SceneError` must name.

Scalar parameters are drawn from the schema itself
(:data:`ifprs.scene_schema.SCENE`), so new keys are covered automatically.
"""

from __future__ import annotations

import math
from typing import Any

from hypothesis import strategies as st

from ..schema import Param, Table, Variant
from ..scene import Scene, diameter_range
from ..scene_schema import COUPLING, DEM, FLUID, FORCES, MATERIAL, OUTPUT, PARTICLE_GROUP, SCENE, TIME

_FINITE = dict(allow_nan=False, allow_infinity=False)


def _number(p: Param) -> st.SearchStrategy:
    lo = p.min if p.min is not None else -1e6
    hi = p.max if p.max is not None else (lo + 1e6 if p.min is not None else 1e6)
    if p.type is int:
        lo_i = int(math.ceil(lo)) + (1 if p.min_exclusive and float(lo).is_integer() else 0)
        return st.integers(min_value=lo_i, max_value=int(min(hi, lo_i + 10**6)))
    return st.floats(min_value=lo, max_value=hi, exclude_min=p.min_exclusive, **_FINITE)


def param_values(p: Param) -> st.SearchStrategy:
    """Valid values of one parameter."""
    if p.choices is not None:
        base = st.sampled_from(list(p.choices))
    elif p.type is bool:
        base = st.booleans()
    elif p.type is str:
        base = st.text(alphabet="abcdefghijklmnopqrstuvwxyz_-0123456789 ", min_size=1, max_size=12)
    else:
        base = _number(p)
    if p.variable_length:
        if p.choices is not None:
            return st.lists(base, min_size=1, max_size=len(p.choices), unique=True)
        return st.lists(base, min_size=0, max_size=4)
    if p.length:
        return st.lists(base, min_size=p.length, max_size=p.length)
    return base


@st.composite
def _free_params(draw, table: Table, skip: tuple = ()) -> dict:
    """Draws any subset of the table's plain (unconstrained) parameters."""
    out: dict[str, Any] = {}
    for name, node in table.fields.items():
        if name in skip or not isinstance(node, Param) or node.required:
            continue
        if node.variable_length or node.optional:
            continue
        if draw(st.booleans()):
            out[name] = draw(param_values(node))
    return out


_coord = st.floats(min_value=-10.0, max_value=10.0, **_FINITE)


@st.composite
def boxes(draw) -> tuple[list[float], list[float]]:
    lo = [draw(_coord) for _ in range(3)]
    ext = [draw(st.floats(min_value=0.01, max_value=5.0, **_FINITE)) for _ in range(3)]
    return lo, [a + e for a, e in zip(lo, ext)]


@st.composite
def regions(draw, bounded: bool = True) -> dict:
    kinds = ["box", "cylinder"] + ([] if bounded else ["half_space"])
    kind = draw(st.sampled_from(kinds))
    if kind == "box":
        lo, hi = draw(boxes())
        return {"shape": "box", "lower_m": lo, "upper_m": hi}
    if kind == "cylinder":
        a = [draw(_coord) for _ in range(3)]
        d = [draw(st.floats(min_value=0.05, max_value=3.0, **_FINITE)) for _ in range(3)]
        return {"shape": "cylinder", "start_m": a, "end_m": [x + y for x, y in zip(a, d)], "radius_m": draw(st.floats(min_value=0.01, max_value=1.0, **_FINITE))}
    n = [draw(st.floats(min_value=0.1, max_value=1.0, **_FINITE)) for _ in range(3)]
    return {"shape": "half_space", "point_m": [draw(_coord) for _ in range(3)], "normal": n}


@st.composite
def distributions(draw) -> dict:
    kind = draw(st.sampled_from(["constant", "uniform", "normal", "lognormal", "sieve", "gradation"]))
    lo = draw(st.floats(min_value=0.001, max_value=0.05, **_FINITE))
    hi = lo * draw(st.floats(min_value=1.05, max_value=3.0, **_FINITE))
    mid = 0.5 * (lo + hi)
    if kind == "constant":
        return {"kind": kind, "diameter_m": mid}
    if kind == "uniform":
        return {"kind": kind, "min_m": lo, "max_m": hi}
    if kind == "normal":
        return {"kind": kind, "mean_m": mid, "std_m": (hi - lo) / 4, "min_m": lo, "max_m": hi}
    if kind == "lognormal":
        return {"kind": kind, "median_m": mid, "sigma_ln": 0.2, "min_m": lo, "max_m": hi}
    if kind == "gradation":
        return {"kind": kind, "sieve_min_m": lo, "sieve_max_m": hi, "spread": draw(st.sampled_from(["normal", "uniform"]))}
    return {"kind": kind, "diameters_m": [lo, mid, hi], "passing": [0.0, draw(st.floats(min_value=0.0, max_value=1.0, **_FINITE)), 1.0]}


@st.composite
def materials(draw, n: int) -> list[dict]:

    out = []
    for i in range(n):
        m = draw(_free_params(MATERIAL, skip=("name",)))
        m["name"] = f"mat{i}"
        out.append(m)
    return out


def _room_for_one_rock(ins: dict) -> None:
    """Widens an insertion region so it holds the smallest rock its distribution draws
    (a valid scene's rule: ``Scene`` refuses a region that can hold none)."""

    # resolve the distribution's defaults through a throw-away scene
    dist = Scene({"materials": [{"name": "m"}], "particles": [{"material": "m", "placement": "explicit", "positions_m": [0.0, 0.0, 0.0], "diameter": ins["diameter"]}]})["particles"][0]["diameter"]
    d = diameter_range(dist)[0] * (1 + 1e-9)
    r = ins["region"]
    if r["shape"] == "box":
        r["upper_m"] = [max(hi, lo + d) for lo, hi in zip(r["lower_m"], r["upper_m"])]
    elif r["shape"] == "cylinder":
        r["radius_m"] = max(r["radius_m"], 0.5 * d)
        length = math.dist(r["start_m"], r["end_m"])
        if length < d:
            r["end_m"] = [a + (b - a) * d / length for a, b in zip(r["start_m"], r["end_m"])]


@st.composite
def valid_scenes(draw) -> dict:
    """A scene dict that must validate."""

    n_mat = draw(st.integers(min_value=1, max_value=3))
    mats = draw(materials(n_mat))
    names = [m["name"] for m in mats]
    scene: dict[str, Any] = {"materials": mats}
    scene.update(draw(_free_params(SCENE)))
    groups = []
    for _ in range(draw(st.integers(min_value=0, max_value=2))):
        g = draw(_free_params(PARTICLE_GROUP, skip=("placement", "count", "volume_fraction")))
        g["material"] = draw(st.sampled_from(names))
        g["placement"] = draw(st.sampled_from(["random", "lattice", "explicit"]))
        g["diameter"] = draw(distributions())
        if g["placement"] == "explicit":
            n = draw(st.integers(min_value=1, max_value=4))
            g["positions_m"] = [draw(_coord) for _ in range(3 * n)]
            if draw(st.booleans()):
                g["diameters_m"] = [draw(st.floats(min_value=0.001, max_value=0.1, **_FINITE)) for _ in range(n)]
        else:
            g["region"] = draw(regions(bounded=True))
            if draw(st.booleans()):
                g["count"] = draw(st.integers(min_value=0, max_value=1000))
            else:
                g["volume_fraction"] = draw(st.floats(min_value=0.0, max_value=0.5, **_FINITE))
        groups.append(g)
    scene["particles"] = groups
    if draw(st.booleans()):
        t0 = draw(st.floats(min_value=0.0, max_value=5.0, **_FINITE))
        ins = {
            "material": draw(st.sampled_from(names)),
            "region": draw(regions(bounded=True)),
            "mass_rate_kg_s": draw(st.floats(min_value=0.0, max_value=10.0, **_FINITE)),
            "diameter": draw(distributions()),
            "start_s": t0,
            "end_s": t0 + draw(st.floats(min_value=0.0, max_value=10.0, **_FINITE)),
        }
        _room_for_one_rock(ins)
        scene["insertion"] = [ins]
    if draw(st.booleans()):
        scene["removal"] = [{"region": draw(regions(bounded=False))}]
    dem = draw(_free_params(DEM))
    walls = []
    for _ in range(draw(st.integers(min_value=0, max_value=2))):
        lo, hi = draw(boxes())
        kind = draw(st.sampled_from(["plane", "box", "pipe"]))
        if kind == "plane":
            walls.append({"shape": "plane", "point_m": lo, "normal": [0.0, 0.0, 1.0]})
        elif kind == "box":
            walls.append({"shape": "box", "lower_m": lo, "upper_m": hi, "inside": draw(st.booleans())})
        else:
            walls.append({"shape": "pipe", "start_m": lo, "end_m": hi, "radius_m": 0.06, "cap_start": draw(st.booleans())})
        if draw(st.booleans()):
            walls[-1]["material"] = draw(st.sampled_from(names))
    dem["walls"] = walls
    scene["dem"] = dem
    scene["coupling"] = draw(_free_params(COUPLING))
    scene["forces"] = draw(_free_params(FORCES))
    t = draw(_free_params(TIME, skip=("dt_min_s",)))
    t["dt_min_s"] = min(1e-6, t.get("dt_s", 2e-3))
    scene["time"] = t
    out = draw(_free_params(OUTPUT))
    if draw(st.booleans()):
        out["formats"] = draw(st.lists(st.sampled_from(["parquet", "vtk"]), min_size=1, max_size=2, unique=True))
    scene["output"] = out
    if draw(st.booleans()):
        fluid = draw(_free_params(FLUID))
        lo, hi = draw(boxes())
        grid: dict[str, Any] = {"lower_m": lo, "upper_m": hi, "two_d": draw(st.booleans())}
        if draw(st.booleans()):
            cells = [draw(st.integers(min_value=1, max_value=64)) for _ in range(3)]
            if grid["two_d"]:
                cells[1] = 1
            grid["cells"] = cells
        else:
            grid["spacing_m"] = draw(st.floats(min_value=0.001, max_value=0.5, **_FINITE))
        b = {}
        for a in "xyz":
            kind = draw(st.sampled_from(["no_slip", "free_slip", "open", "periodic"]))
            other = kind if kind == "periodic" else draw(st.sampled_from(["no_slip", "free_slip", "open"]))
            b[f"{a}_lo"], b[f"{a}_hi"] = kind, other
        grid["boundaries"] = b
        fluid["grid"] = grid
        if draw(st.booleans()):
            a, e = draw(boxes())
            fluid["geometry"] = [
                {"shape": "cylinder", "start_m": a, "end_m": e, "radius_m": 0.06},
                {"shape": "tube_wall", "start_m": a, "end_m": e, "inner_radius_m": 0.06, "outer_radius_m": 0.065},
            ]
        scene["fluid"] = fluid
    return scene


def _tables(d: dict, path: str = ""):
    """(path, dict) for every table in a scene dict (array items included)."""
    yield path, d
    for k, v in d.items():
        p = f"{path}.{k}" if path else k
        if isinstance(v, dict):
            yield from _tables(v, p)
        elif isinstance(v, list):
            for i, x in enumerate(v):
                if isinstance(x, dict):
                    yield from _tables(x, f"{p}[{i}]")


def _numeric_params(node: Any, path: str = ""):
    """(path, Param) for numeric parameters with a bound, top-level tables only."""
    if isinstance(node, Table):
        for k, sub in node.fields.items():
            yield from _numeric_params(sub, f"{path}.{k}" if path else k)
    elif isinstance(node, Param) and node.type in (int, float) and node.length is None and not node.variable_length:
        if node.min is not None or node.max is not None:
            yield path, node


@st.composite
def invalid_scenes(draw) -> tuple[dict, str]:
    """A scene with exactly one defect, and the key path its error must name."""
    scene = draw(valid_scenes())
    defect = draw(st.sampled_from(["unknown_key", "out_of_range", "wrong_type", "bad_material"]))
    if defect == "unknown_key":
        tables = [(p, t) for p, t in _tables(scene) if "shape" not in t and "kind" not in t]
        path, table = draw(st.sampled_from(tables))
        key = "not_a_key_" + draw(st.text(alphabet="abcxyz", min_size=1, max_size=4))
        table[key] = 1
        return scene, f"{path}.{key}" if path else key
    if defect in ("out_of_range", "wrong_type"):
        candidates = [(p, n) for p, n in _numeric_params(SCENE) if "." in p and p.split(".")[0] in ("dem", "coupling", "forces", "time", "output")]
        path, p = draw(st.sampled_from(candidates))
        head, key = path.split(".")
        if defect == "wrong_type":
            value: Any = "not a number"
        elif p.max is not None and draw(st.booleans()):
            value = p.max * 2 + 1 if p.max >= 0 else p.max / 2 + 1
        elif p.min is not None:
            value = p.min - abs(p.min) - 1.0 if not p.min_exclusive else p.min
        else:
            value = p.max * 2 + 1
        if p.type is int and not isinstance(value, str):
            value = int(math.floor(value)) if value < (p.min if p.min is not None else 0) else int(math.ceil(value))
        scene.setdefault(head, {})[key] = value
        return scene, path
    # bad material reference
    scene["particles"] = scene.get("particles", []) + [
        {"material": "no_such_material", "placement": "explicit", "positions_m": [0.0, 0.0, 0.0]}
    ]
    return scene, f"particles[{len(scene['particles']) - 1}].material"


__all__ = ["valid_scenes", "invalid_scenes", "param_values", "regions", "distributions", "boxes"]
