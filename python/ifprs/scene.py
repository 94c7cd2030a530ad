"""Scenes: validated, defaulted descriptions of a simulation.

A scene is written as a TOML file or as the same structure in a Python
dict. :class:`Scene` validates it against :data:`ifprs.scene_schema.SCENE`
(unknown keys and out-of-range values raise :class:`ifprs.SceneError` with
the key path and the allowed range), fills every default, and checks the
cross-field rules the schema alone cannot express.

>>> scene = Scene({"materials": [{"name": "rock"}]})
>>> scene["materials"][0]["density_kg_m3"]
2650.0
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import tomllib
from pathlib import Path
from typing import Any, Iterator, Mapping, Union

from .errors import SceneError
from .scene_schema import SCENE

PathLike = Union[str, Path]


# Rock Manual sieve size -> equivalent-sphere diameter, 0.84 / (pi/6)^(1/3) (thesis eq. 5.1-5.3;
# the engine's `rock_manual_sieve_to_sphere`)
SIEVE_TO_SPHERE = 0.84 / (math.pi / 6.0) ** (1.0 / 3.0)


def diameter_range(dist: Mapping[str, Any]) -> tuple[float, float]:
    """The smallest and largest diameter [m] a resolved size distribution (a scene's
    ``diameter`` table) can draw (the engine's ``placement::max_diameter`` for the largest)."""
    kind = dist["kind"]
    if kind == "constant":
        d = float(dist["diameter_m"])
        return d, d
    if kind in ("uniform", "normal", "lognormal"):
        return float(dist["min_m"]), float(dist["max_m"])
    if kind == "gradation":
        f = dist.get("sieve_to_sphere")
        f = SIEVE_TO_SPHERE if f is None else float(f)
        return float(dist["sieve_min_m"]) * f, float(dist["sieve_max_m"]) * f
    if kind == "sieve":
        return float(dist["diameters_m"][0]), float(dist["diameters_m"][-1])
    raise SceneError(f"diameter.kind = {kind!r}: not a size distribution (allowed: constant, uniform, normal, lognormal, gradation, sieve)")


def _strip_none(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _strip_none(x) for k, x in v.items() if x is not None}
    if isinstance(v, list):
        return [_strip_none(x) for x in v]
    return v


def _copy_tree(v: Any) -> Any:
    """A copy of the tables and lists of user input; other values as they are (the schema
    checks them and names the key of anything it cannot take, a generator or a set
    included, which a deep copy would fail on with a bare TypeError)."""
    if isinstance(v, Mapping):
        return {k: _copy_tree(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_copy_tree(x) for x in v]
    return v


class Scene(Mapping[str, Any]):
    """A validated scene with every default filled in.

    ``Scene(data)`` accepts a mapping (as read from TOML); ``Scene.load(path)``
    reads a TOML file. The scene behaves as a read-only mapping; use
    :meth:`to_dict` for an editable copy and :meth:`replace` to derive a
    variant.
    """

    def __init__(self, data: Mapping[str, Any] | "Scene"):
        if isinstance(data, Scene):
            data = data.to_dict()
        if not isinstance(data, Mapping):
            raise SceneError(f"a scene must be a table (dict), got {type(data).__name__}")
        resolved = SCENE.resolve(_copy_tree(data), "")
        _cross_checks(resolved)
        self._data = resolved

    # -- construction -------------------------------------------------------
    @classmethod
    def load(cls, path: PathLike) -> "Scene":
        """Reads and validates a TOML scene file."""
        p = Path(path)
        try:
            text = p.read_text()
        except OSError as e:
            raise SceneError(f"cannot read scene file {p}: {e}") from e
        return cls.from_toml(text, source=str(p))

    @classmethod
    def from_toml(cls, text: str, source: str = "<string>") -> "Scene":
        """Parses and validates TOML text."""
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise SceneError(f"{source}: not valid TOML: {e}") from e
        return cls(data)

    # -- mapping protocol ---------------------------------------------------
    def __getitem__(self, key: str) -> Any:
        return self._data[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __repr__(self) -> str:
        return f"Scene(name={self._data['name']!r}, hash={self.hash()[:12]})"

    # -- conversions --------------------------------------------------------
    def to_dict(self) -> dict:
        """A deep copy of the resolved scene (absent optional values are omitted)."""
        return _strip_none(copy.deepcopy(self._data))

    def to_toml(self) -> str:
        """The resolved scene as TOML (every default written out)."""
        return dumps_toml(self.to_dict())

    def save(self, path: PathLike) -> Path:
        """Writes the resolved scene as TOML."""
        p = Path(path)
        p.write_text(self.to_toml())
        return p

    def hash(self) -> str:
        """SHA-256 of the canonical JSON form of the resolved scene."""
        blob = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()

    def replace(self, **changes: Any) -> "Scene":
        """A new scene with top-level keys replaced (validated again)."""
        d = self.to_dict()
        d.update(changes)
        return Scene(d)

    def material(self, name: str) -> dict:
        """The material named ``name``."""
        for m in self._data["materials"]:
            if m["name"] == name:
                return m
        raise SceneError(f"unknown material {name!r}; defined: {', '.join(m['name'] for m in self._data['materials'])}")


def _check_major_axis(key: str, shape: dict) -> None:
    """An elliptic shape's major_axis must have a part across its axis (end_m - start_m)."""
    ax = [e - s for s, e in zip(shape["start_m"], shape["end_m"])]
    m = shape["major_axis"]
    l2 = sum(a * a for a in ax)
    if l2 == 0.0:
        raise SceneError(f"{key}: start_m and end_m must differ", key=key)
    t = sum(a * b for a, b in zip(m, ax)) / l2
    across = math.sqrt(sum((b - t * a) ** 2 for a, b in zip(ax, m)))
    if not across > 1e-9 * math.sqrt(sum(b * b for b in m)):
        raise SceneError(
            f"{key}.major_axis {m} is parallel to the pipe's axis {ax}: give a direction across it",
            key=f"{key}.major_axis",
            value=m,
            limit="a direction not parallel to end_m - start_m",
        )


def _cross_checks(s: dict) -> None:
    names = [m["name"] for m in s["materials"]]
    if len(set(names)) != len(names):
        raise SceneError(f"materials: names must be unique, got {names}", key="materials")

    def check_material(path: str, name: Any) -> None:
        if name is not None and name not in names:
            raise SceneError(f"{path} = {name!r} names no material; defined: {', '.join(names)}", key=path)

    def check_distribution(path: str, d: dict) -> None:
        kind = d["kind"]
        if kind in ("uniform", "normal", "lognormal") and not d["min_m"] < d["max_m"]:
            raise SceneError(f"{path}: min_m ({d['min_m']}) must be below max_m ({d['max_m']})", key=path)
        if kind == "normal" and not d["min_m"] <= d["mean_m"] <= d["max_m"]:
            raise SceneError(f"{path}.mean_m = {d['mean_m']} must lie within [min_m, max_m]", key=f"{path}.mean_m")
        if kind == "lognormal" and not d["min_m"] <= d["median_m"] <= d["max_m"]:
            raise SceneError(f"{path}.median_m = {d['median_m']} must lie within [min_m, max_m]", key=f"{path}.median_m")
        if kind == "gradation" and not d["sieve_min_m"] < d["sieve_max_m"]:
            raise SceneError(f"{path}: sieve_min_m ({d['sieve_min_m']}) must be below sieve_max_m ({d['sieve_max_m']})", key=path)
        if kind == "sieve":
            ds, ps = d["diameters_m"], d["passing"]
            if len(ds) != len(ps) or len(ds) < 2:
                raise SceneError(f"{path}: diameters_m and passing need the same length (>= 2), got {len(ds)} and {len(ps)}", key=path)
            if any(b <= a for a, b in zip(ds, ds[1:])):
                raise SceneError(f"{path}.diameters_m must increase strictly, got {ds}", key=f"{path}.diameters_m")
            if any(b < a for a, b in zip(ps, ps[1:])) or ps[0] != 0.0 or ps[-1] != 1.0:
                raise SceneError(f"{path}.passing must increase from 0 to 1, got {ps}", key=f"{path}.passing")

    def check_region(path: str, r: dict | None) -> None:
        if r is None:
            return
        if r["shape"] == "box" and not all(a < b for a, b in zip(r["lower_m"], r["upper_m"])):
            raise SceneError(f"{path}: lower_m {r['lower_m']} must be below upper_m {r['upper_m']} on every axis", key=path)
        if r["shape"] == "cylinder" and r["start_m"] == r["end_m"]:
            raise SceneError(f"{path}: start_m and end_m must differ", key=path)
        if r["shape"] == "half_space" and math.hypot(*r["normal"]) == 0.0:
            raise SceneError(f"{path}.normal must not be zero", key=f"{path}.normal")

    for i, g in enumerate(s["particles"]):
        p = f"particles[{i}]"
        check_material(f"{p}.material", g["material"])
        check_distribution(f"{p}.diameter", g["diameter"])
        check_region(f"{p}.region", g["region"])
        if g["placement"] == "explicit":
            if g["positions_m"] is None:
                raise SceneError(f"{p}.positions_m is required for placement = 'explicit'", key=f"{p}.positions_m")
            if len(g["positions_m"]) % 3:
                raise SceneError(f"{p}.positions_m needs 3 values per particle, got {len(g['positions_m'])}", key=f"{p}.positions_m")
            n = len(g["positions_m"]) // 3
            if g["diameters_m"] is not None and len(g["diameters_m"]) != n:
                raise SceneError(f"{p}.diameters_m has {len(g['diameters_m'])} values for {n} particles", key=f"{p}.diameters_m")
        else:
            if (g["count"] is None) == (g["volume_fraction"] is None):
                raise SceneError(f"{p}: give exactly one of count or volume_fraction for placement = {g['placement']!r}", key=p)
            if g["region"] is None:
                raise SceneError(f"{p}.region is required for placement = {g['placement']!r}", key=f"{p}.region")
            if g["region"]["shape"] == "half_space":
                raise SceneError(f"{p}.region: particles must be placed in a bounded region (box or cylinder)", key=f"{p}.region")
    for i, ins in enumerate(s["insertion"]):
        p = f"insertion[{i}]"
        check_material(f"{p}.material", ins["material"])
        check_distribution(f"{p}.diameter", ins["diameter"])
        check_region(f"{p}.region", ins["region"])
        if ins["region"]["shape"] == "half_space":
            raise SceneError(f"{p}.region: insertion needs a bounded region (box or cylinder)", key=f"{p}.region")
        if ins["end_s"] < ins["start_s"]:
            raise SceneError(f"{p}: end_s ({ins['end_s']}) is before start_s ({ins['start_s']})", key=p)
        # a region that cannot hold the smallest rock the distribution draws delivers nothing
        d_min = diameter_range(ins["diameter"])[0]
        r = ins["region"]
        if r["shape"] == "box":
            extent = min(b - a for a, b in zip(r["lower_m"], r["upper_m"]))
        else:
            extent = min(2.0 * r["radius_m"], math.dist(r["start_m"], r["end_m"]))
        if extent < d_min:
            raise SceneError(
                f"{p}.region is {extent:.4g} m across at its narrowest, less than the smallest rock it should insert "
                f"({d_min:.4g} m, {p}.diameter): it can hold none; make the region at least {d_min:.4g} m wide on every axis",
                key=f"{p}.region",
                value=extent,
                limit=d_min,
            )
    for i, r in enumerate(s["removal"]):
        check_region(f"removal[{i}].region", r["region"])
    for i, pr in enumerate(s["dem"]["pairs"]):
        for k, m in enumerate(pr["materials"]):
            check_material(f"dem.pairs[{i}].materials[{k}]", m)
    for i, w in enumerate(s["dem"]["walls"]):
        check_material(f"dem.walls[{i}].material", w.get("material"))
        if w["shape"] == "box" and not all(a < b for a, b in zip(w["lower_m"], w["upper_m"])):
            raise SceneError(f"dem.walls[{i}]: lower_m must be below upper_m on every axis", key=f"dem.walls[{i}]")
        if w["shape"] in ("pipe", "elliptic_pipe") and w["start_m"] == w["end_m"]:
            raise SceneError(f"dem.walls[{i}]: start_m and end_m must differ", key=f"dem.walls[{i}]")
        if w["shape"] == "elliptic_pipe":
            _check_major_axis(f"dem.walls[{i}]", w)
        if w["shape"] == "plane" and math.hypot(*w["normal"]) == 0.0:
            raise SceneError(f"dem.walls[{i}].normal must not be zero", key=f"dem.walls[{i}].normal")
    f = s["fluid"]
    if f is not None:
        g = f["grid"]
        if not all(a < b for a, b in zip(g["lower_m"], g["upper_m"])):
            raise SceneError(f"fluid.grid: lower_m {g['lower_m']} must be below upper_m {g['upper_m']} on every axis", key="fluid.grid")
        if (g["cells"] is None) == (g["spacing_m"] is None):
            raise SceneError("fluid.grid: give exactly one of cells or spacing_m", key="fluid.grid")
        if g["two_d"] and g["cells"] is not None and g["cells"][1] != 1:
            raise SceneError(f"fluid.grid.cells[1] = {g['cells'][1]}: 2D mode needs exactly one cell in y", key="fluid.grid.cells[1]")
        bnd, inflow = g["boundaries"], g["inflow_m_s"]
        for face, kind in bnd.items():
            if (kind == "inflow") != (inflow.get(face) is not None):
                what = "give the velocity of the water entering" if kind == "inflow" else f"the boundary of that face is {kind!r}, not 'inflow'"
                raise SceneError(f"fluid.grid.inflow_m_s.{face}: {what}", key=f"fluid.grid.inflow_m_s.{face}", value=inflow.get(face), limit="a velocity exactly for the inflow faces")
        if "inflow" in bnd.values() and "open" not in bnd.values():
            raise SceneError(
                "fluid.grid.boundaries: an inflow face needs an open face for the water to leave by (the volume must balance)",
                key="fluid.grid.boundaries",
                value=dict(bnd),
                limit="at least one 'open' face with an 'inflow'",
            )
        for a in "xyz":
            lo, hi = g["boundaries"][f"{a}_lo"], g["boundaries"][f"{a}_hi"]
            if (lo == "periodic") != (hi == "periodic"):
                raise SceneError(f"fluid.grid.boundaries: {a}_lo and {a}_hi must both be periodic or neither (got {lo!r}, {hi!r})", key="fluid.grid.boundaries")
        for i, r in enumerate(g["refine"]):
            if not all(a < b for a, b in zip(r["lower_m"], r["upper_m"])):
                raise SceneError(f"fluid.grid.refine[{i}]: lower_m must be below upper_m on every axis", key=f"fluid.grid.refine[{i}]")
        for i, sh in enumerate(f["geometry"]):
            if sh["shape"] == "tube_wall" and not sh["inner_radius_m"] < sh["outer_radius_m"]:
                raise SceneError(f"fluid.geometry[{i}]: inner_radius_m must be below outer_radius_m", key=f"fluid.geometry[{i}]")
            if sh["shape"] == "elliptic_tube_wall" and not all(a < b for a, b in zip(sh["inner_semi_axes_m"], sh["outer_semi_axes_m"])):
                raise SceneError(
                    f"fluid.geometry[{i}].inner_semi_axes_m {sh['inner_semi_axes_m']}: each must be below outer_semi_axes_m {sh['outer_semi_axes_m']}",
                    key=f"fluid.geometry[{i}].inner_semi_axes_m",
                    value=sh["inner_semi_axes_m"],
                    limit=sh["outer_semi_axes_m"],
                )
            if sh["shape"] in ("elliptic_cylinder", "elliptic_tube_wall"):
                _check_major_axis(f"fluid.geometry[{i}]", sh)
            if sh["shape"] == "box" and not all(a < b for a, b in zip(sh["lower_m"], sh["upper_m"])):
                raise SceneError(f"fluid.geometry[{i}]: lower_m must be below upper_m on every axis", key=f"fluid.geometry[{i}]")
    if s["time"]["dt_min_s"] > s["time"]["dt_s"]:
        raise SceneError(f"time.dt_min_s ({s['time']['dt_min_s']}) exceeds time.dt_s ({s['time']['dt_s']})", key="time.dt_min_s")


# --------------------------------------------------------------------------
# A minimal TOML writer for resolved scenes (tomllib only reads).


def _toml_key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() and k.isascii() else json.dumps(k)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise SceneError(f"cannot write non-finite number {v} to TOML")
        r = repr(v)
        return r if any(c in r for c in ".en") else r + ".0"
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise SceneError(f"cannot write {type(v).__name__} to TOML")


def _is_table_list(v: Any) -> bool:
    return isinstance(v, list) and len(v) > 0 and all(isinstance(x, dict) for x in v)


def _emit(prefix: str, d: dict, out: list[str], array_item: bool = False) -> None:
    scalars = [(k, v) for k, v in d.items() if not isinstance(v, dict) and not _is_table_list(v)]
    tables = [(k, v) for k, v in d.items() if isinstance(v, dict)]
    lists = [(k, v) for k, v in d.items() if _is_table_list(v)]
    if prefix:
        out.append(f"[[{prefix}]]" if array_item else f"[{prefix}]")
    for k, v in scalars:
        out.append(f"{_toml_key(k)} = {_toml_value(v)}")
    if prefix or scalars:
        out.append("")
    for k, v in tables:
        _emit(f"{prefix}.{_toml_key(k)}" if prefix else _toml_key(k), v, out)
    for k, v in lists:
        name = f"{prefix}.{_toml_key(k)}" if prefix else _toml_key(k)
        for item in v:
            _emit(name, item, out, array_item=True)


def dumps_toml(d: Mapping[str, Any]) -> str:
    """Serialises a scene-like mapping (tables, arrays of tables, scalars, vectors) as TOML."""
    out: list[str] = []
    _emit("", dict(d), out)
    return "\n".join(out).rstrip() + "\n"


__all__ = ["Scene", "dumps_toml"]
