"""A small declarative schema language for ifprs scenes.

The scene schema (:mod:`ifprs.scene_schema`) is written once with these
classes and drives everything else: validation with key paths, defaults,
TOML round trips, the parameter reference in ``docs/scene-reference.md`` and
the hypothesis strategies in :mod:`ifprs.testing.strategies`.

- :class:`Param` — one value (bool, int, float, str, or a fixed-length
  vector of them) with a default, a unit, an allowed range or choices.
- :class:`Table` — a mapping of named fields (params, tables, lists,
  variants). Unknown keys are errors.
- :class:`ListOf` — an array of tables.
- :class:`Variant` — a table whose allowed fields depend on a discriminator
  key (e.g. ``shape = "cylinder"``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterator, Mapping, Optional, Sequence, Union

from .errors import SceneError

_MISSING = object()

Node = Union["Param", "Table", "ListOf", "Variant"]


def _type_name(t: type) -> str:
    return {bool: "boolean", int: "integer", float: "number", str: "string"}[t]


@dataclass
class Param:
    """A scalar or fixed-length vector parameter.

    ``default=None`` with ``optional=True`` means "absent unless given";
    ``required=True`` means the user must give it.
    """

    type: type
    default: Any = _MISSING
    unit: str = ""
    doc: str = ""
    min: Optional[float] = None
    max: Optional[float] = None
    min_exclusive: bool = False
    choices: Optional[Sequence[Any]] = None
    length: Optional[int] = None  # vector length; None = scalar
    variable_length: bool = False  # list of any length (``length`` ignored)
    required: bool = False
    optional: bool = False

    def range_text(self) -> str:
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.type is bool:
            return "true or false"
        lo = "-inf" if self.min is None else repr(self.min)
        hi = "inf" if self.max is None else repr(self.max)
        if self.min is None and self.max is None:
            return f"any {_type_name(self.type)}"
        left = "(" if (self.min is None or self.min_exclusive) else "["
        right = ")" if self.max is None else "]"
        return f"{left}{lo}, {hi}{right}"

    def _check_scalar(self, v: Any, path: str) -> Any:
        v = _plain(v)
        t = self.type
        if t is bool:
            if not isinstance(v, bool):
                raise SceneError(f"{path}: expected true or false, got {v!r}", key=path, value=v, limit=self.range_text())
            return v
        if t is int:
            if isinstance(v, bool) or not isinstance(v, int):
                if isinstance(v, float) and v.is_integer() and abs(v) < 2**53:
                    v = int(v)
                else:
                    raise SceneError(f"{path}: expected an integer, got {v!r}", key=path, value=v, limit=self.range_text())
        elif t is float:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise SceneError(f"{path}: expected a number, got {v!r}", key=path, value=v, limit=self.range_text())
            v = float(v)
            if not math.isfinite(v):
                raise SceneError(f"{path}: expected a finite number, got {v!r}", key=path, value=v, limit=self.range_text())
        elif t is str:
            if not isinstance(v, str):
                raise SceneError(f"{path}: expected a string, got {v!r}", key=path, value=v, limit=self.range_text())
        if self.choices is not None and v not in self.choices:
            raise SceneError(f"{path} = {v!r} is not allowed; allowed: {self.range_text()}", key=path, value=v, limit=self.range_text())
        if t in (int, float):
            low_bad = self.min is not None and (v < self.min or (self.min_exclusive and v == self.min))
            high_bad = self.max is not None and v > self.max
            if low_bad or high_bad:
                unit = f" {self.unit}" if self.unit else ""
                raise SceneError(f"{path} = {v!r}{unit} is outside the allowed range {self.range_text()}{unit}", key=path, value=v, limit=self.range_text())
        return v

    def check(self, v: Any, path: str) -> Any:
        if self.length is None and not self.variable_length:
            return self._check_scalar(v, path)
        if _is_array(v):
            if v.ndim == 0:
                raise SceneError(f"{path}: expected a list of {self._what()}, got the single value {v!r}", key=path, value=v, limit=f"a list of {self._what()}")
            v = v.ravel().tolist()  # C order: an (N, 3) array of points is x0, y0, z0, x1, ...
        elif isinstance(v, (str, bytes, Mapping)) or not isinstance(v, Sequence):
            # a set or a generator has no order to trust, a string is not a list of numbers
            raise SceneError(f"{path}: expected a list of {self._what()} (a list, tuple or numpy array), got {type(v).__name__} {v!r}", key=path, value=v, limit=f"a list of {self._what()}")
        if not self.variable_length and len(v) != self.length:
            raise SceneError(f"{path}: expected {self.length} values, got {len(v)}", key=path, value=len(v), limit=self.length)
        return [self._check_scalar(x, f"{path}[{i}]") for i, x in enumerate(v)]

    def _what(self) -> str:
        """What a list parameter holds, for messages: "3 numbers", "numbers"."""
        n = "" if self.variable_length or not self.length else f"{self.length} "
        return f"{n}{_type_name(self.type)}s"

    def resolve(self, v: Any, path: str) -> Any:
        if v is _MISSING:
            if self.required:
                raise SceneError(f"{path} is required ({self.doc or self.range_text()})", key=path, limit=self.range_text())
            if self.default is _MISSING or self.default is None:
                return None
            return self.check(self.default, path)
        if v is None and self.optional:
            return None
        return self.check(v, path)


def _is_array(v: Any) -> bool:
    """A numpy array (or anything with its interface), without importing numpy."""
    return hasattr(v, "__array__") and hasattr(v, "ndim") and hasattr(v, "ravel")


def _plain(v: Any) -> Any:
    """A numpy scalar (``np.int64``, ``np.float32``, ``np.bool_``, a 0-d array) as the Python
    value it holds; anything else unchanged."""
    if type(v).__module__ == "numpy" and getattr(v, "ndim", None) == 0 and hasattr(v, "item"):
        return v.item()
    return v


@dataclass
class Table:
    """A table of named fields; unknown keys are errors."""

    fields: Mapping[str, Node]
    doc: str = ""
    optional: bool = False  # absent table resolves to None instead of defaults

    def resolve(self, v: Any, path: str) -> Any:
        if v is _MISSING or v is None:
            if self.optional:
                return None
            v = {}
        if not isinstance(v, Mapping):
            raise SceneError(f"{path or 'scene'}: expected a table, got {type(v).__name__}", key=path or None, value=v, limit="a table")
        unknown = [k for k in v if k not in self.fields]
        if unknown:
            where = path or "the scene"
            allowed = ", ".join(sorted(self.fields))
            key = f"{path}.{unknown[0]}" if path else str(unknown[0])
            raise SceneError(f"unknown key '{key}' in {where}; allowed keys: {allowed}", key=key, value=unknown[0], limit=allowed)
        out = {}
        for name, node in self.fields.items():
            sub = f"{path}.{name}" if path else name
            out[name] = node.resolve(v.get(name, _MISSING), sub)
        return out


@dataclass
class ListOf:
    """An array of tables (or variants)."""

    item: Union[Table, "Variant"]
    doc: str = ""
    min_len: int = 0
    max_len: Optional[int] = None

    def resolve(self, v: Any, path: str) -> Any:
        if v is _MISSING or v is None:
            v = []
        if isinstance(v, Mapping) or isinstance(v, (str, bytes)) or not isinstance(v, Sequence):
            raise SceneError(f"{path}: expected a list of tables, got {type(v).__name__}", key=path, value=v, limit="a list of tables")
        if len(v) < self.min_len:
            raise SceneError(f"{path}: needs at least {self.min_len} entries, got {len(v)}", key=path, value=len(v), limit=self.min_len)
        if self.max_len is not None and len(v) > self.max_len:
            raise SceneError(f"{path}: allows at most {self.max_len} entries, got {len(v)}", key=path, value=len(v), limit=self.max_len)
        return [self.item.resolve(x, f"{path}[{i}]") for i, x in enumerate(v)]


@dataclass
class Variant:
    """A table whose fields depend on the value of the discriminator ``key``."""

    key: str
    variants: Mapping[str, Table]
    doc: str = ""
    default: Optional[str] = None
    optional: bool = False

    def resolve(self, v: Any, path: str) -> Any:
        if v is _MISSING or v is None:
            if self.optional:
                return None
            if self.default is None:
                raise SceneError(f"{path} is required: a table with '{self.key}' = one of {', '.join(self.variants)}", key=f"{path}.{self.key}", limit=', '.join(self.variants))
            v = {self.key: self.default}
        if not isinstance(v, Mapping):
            raise SceneError(f"{path}: expected a table, got {type(v).__name__}", key=path, value=v, limit="a table")
        kind = v.get(self.key, self.default)
        if kind is None:
            raise SceneError(f"{path}.{self.key} is required; allowed: {', '.join(map(repr, self.variants))}", key=f"{path}.{self.key}", limit=', '.join(map(repr, self.variants)))
        if kind not in self.variants:
            raise SceneError(f"{path}.{self.key} = {kind!r} is not allowed; allowed: {', '.join(map(repr, self.variants))}", key=f"{path}.{self.key}", value=kind, limit=', '.join(map(repr, self.variants)))
        body = {k: x for k, x in v.items() if k != self.key}
        out = self.variants[kind].resolve(body, path)
        return {self.key: kind, **out}


def walk(node: Node, path: str = "") -> Iterator[tuple[str, Param]]:
    """Yields (key path, Param) for every parameter of a schema (lists as ``[]``)."""
    if isinstance(node, Param):
        yield path, node
    elif isinstance(node, Table):
        for name, sub in node.fields.items():
            yield from walk(sub, f"{path}.{name}" if path else name)
    elif isinstance(node, ListOf):
        yield from walk(node.item, f"{path}[]")
    elif isinstance(node, Variant):
        yield f"{path}.{node.key}", Param(str, node.default, choices=list(node.variants), doc=node.doc)
        for kind, table in node.variants.items():
            yield from walk(table, f"{path}({node.key}={kind})")


@dataclass
class _Doc:
    rows: list = field(default_factory=list)


def reference_markdown(schema: Table) -> str:
    """The parameter reference as a Markdown table (for docs/scene-reference.md)."""
    lines = ["| key | type | default | unit | allowed | meaning |", "|---|---|---|---|---|---|"]
    for path, p in walk(schema):
        t = _type_name(p.type)
        if p.variable_length:
            t = f"list of {t}"
        elif p.length:
            t = f"{p.length} x {t}"
        default = "required" if p.required else ("-" if p.default in (_MISSING, None) else repr(p.default))
        doc = p.doc.replace("|", "\\|")
        lines.append(f"| `{path}` | {t} | {default} | {p.unit} | {p.range_text()} | {doc} |")
    return "\n".join(lines) + "\n"
