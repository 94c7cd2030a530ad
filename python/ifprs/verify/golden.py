"""Verification cases as data: one folder per case under ``verify/data/<case>/``.

Each folder holds

- ``case.toml``: the case's name, title, what it checks, the reference data it
  compares against (files of ``ifprs/reference_data/``, where their sources are
  documented in ``refdata.md``) and the command that regenerates its table;
- ``golden-quick.json`` / ``golden-full.json``: the engine's last accepted output of
  the quick and the full variant (the table's columns and rows, pass or fail, and the
  hash of every scene the variant ran), written by ``ifprs verify --accept`` into a
  checkout (the installed package's copy is only read);
- ``scenes-quick/`` / ``scenes-full/``: those scenes as TOML files, one per
  simulation the variant built, in the order it built them.

``ifprs verify`` compares each run with its golden output: a value that moved by more
than :data:`MOVED` (relative; values below :data:`ROUNDOFF_ABS` on both sides never
move) or a scene that changed is reported as a diff, and so is a value that changed by
round-off only; accepting a result rewrites the files, so a
change that moves a result also shows up in ``git diff``.
"""

from __future__ import annotations

import json
import math
import shutil
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional, Sequence

from ..errors import IfprsError
from ..scene import Scene

DATA_DIR = Path(__file__).resolve().parent / "data"
REFERENCE_DIR = Path(__file__).resolve().parents[1] / "reference_data"

#: relative change of a table value above which it counts as moved (below: round-off,
#: e.g. another thread count's reduction order)
MOVED = 1e-6
#: values this small on both sides are round-off whatever their ratio (zero_forcing's
#: speeds of ~1e-16 m/s change with the reduction order)
ROUNDOFF_ABS = 1e-12


def case_dir(name: str) -> Path:
    return DATA_DIR / name


def load_case(name: str) -> dict:
    """``case.toml`` of the case ``name``."""
    with open(case_dir(name) / "case.toml", "rb") as f:
        return tomllib.load(f)


def _variant(quick: bool) -> str:
    return "quick" if quick else "full"


def golden_path(name: str, quick: bool) -> Path:
    return case_dir(name) / f"golden-{_variant(quick)}.json"


def _plain(v: Any) -> Any:
    """A table value as JSON keeps it (numpy scalars to Python numbers)."""
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return v
    if hasattr(v, "item"):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return repr(v)
    return v


def accept(name: str, quick: bool, columns: Sequence[str], rows: Sequence[Sequence[Any]], passed: bool, scenes: Sequence[Any], data_dir: Path) -> Path:
    """Writes the golden output and the scenes of one variant of a case into the case
    folders under ``data_dir`` (a checkout's ``python/ifprs/verify/data``: the installed
    package's copy is only read)."""
    d = Path(data_dir) / name
    if not (d / "case.toml").exists():
        raise FileNotFoundError(f"{d}/case.toml: not a case folder (accept from a checkout's root, or give its python/ifprs/verify/data)")
    sdir = d / f"scenes-{_variant(quick)}"
    if sdir.exists():
        shutil.rmtree(sdir)
    sdir.mkdir(parents=True)
    files = []
    for i, sc in enumerate(scenes):
        f = sdir / f"{i:03d}.toml"
        sc.save(f)
        files.append({"file": f"{sdir.name}/{f.name}", "hash": sc.hash()})
    golden = {"case": name, "variant": _variant(quick), "columns": list(columns), "rows": [[_plain(v) for v in r] for r in rows], "passed": bool(passed), "scenes": files}
    path = d / golden_path(name, quick).name
    path.write_text(json.dumps(golden, indent=1) + "\n")
    return path


@dataclass
class GoldenDiff:
    """How a run of a case compares with its golden output."""

    name: str
    variant: str
    #: "unchanged", "round-off" (values changed below MOVED only), "moved", or "no golden"
    status: str
    changes: list[str] = field(default_factory=list)

    def text(self) -> str:
        head = f"golden ({self.variant}): {self.status}"
        if self.status == "no golden":
            return head + f" (accept this run with `ifprs verify {self.name}{' --quick' if self.variant == 'quick' else ''} --accept`)"
        return "\n".join([head] + [f"  {c}" for c in self.changes])


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _relative(a: float, b: float) -> float:
    if a == b:
        return 0.0
    scale = max(abs(a), abs(b))
    return abs(a - b) / scale if scale > 0 else math.inf


def compare(name: str, quick: bool, columns: Sequence[str], rows: Sequence[Sequence[Any]], passed: bool, scenes: Sequence[Any]) -> GoldenDiff:
    """Compares a run (its table and the scenes it ran) with the case's golden output."""
    variant = _variant(quick)
    path = golden_path(name, quick)
    if not path.exists():
        return GoldenDiff(name, variant, "no golden")
    g = json.loads(path.read_text())
    moved: list[str] = []
    roundoff: list[str] = []
    if list(columns) != g["columns"]:
        moved.append(f"columns changed: {g['columns']} -> {list(columns)}")
    if len(rows) != len(g["rows"]):
        moved.append(f"{len(g['rows'])} rows -> {len(rows)} rows")
    for r, (new, old) in enumerate(zip(rows, g["rows"])):
        for c, (a, b) in enumerate(zip((_plain(v) for v in new), old)):
            col = columns[c] if c < len(columns) else c
            if _is_number(a) and _is_number(b):
                rel = _relative(float(a), float(b))
                if rel > MOVED and max(abs(a), abs(b)) > ROUNDOFF_ABS:
                    moved.append(f"row {r + 1}, {col}: {b:.6g} -> {a:.6g} ({100 * (a - b) / b if b else math.inf:+.3g} %)")
                elif rel > 0:
                    roundoff.append(f"row {r + 1}, {col}: {b!r} -> {a!r} (round-off, {rel:.1e} relative)")
            elif a != b:
                moved.append(f"row {r + 1}, {col}: {b!r} -> {a!r}")
    if bool(passed) != g["passed"]:
        moved.append(f"criterion: {'pass' if g['passed'] else 'fail'} -> {'pass' if passed else 'fail'}")
    hashes = [sc.hash() for sc in scenes]
    old_hashes = [s["hash"] for s in g["scenes"]]
    if len(hashes) != len(old_hashes):
        moved.append(f"ran {len(hashes)} scenes, the golden run {len(old_hashes)}")
    notes: list[str] = []
    for i, (h, s) in enumerate(zip(hashes, g["scenes"])):
        if h == s["hash"]:
            continue
        if _recorded_hash(case_dir(name) / s["file"]) == h:
            # the recorded file, read by today's schema, is today's scene: keys added since at their defaults
            notes.append(f"scene {i}: {s['file']} was written by an older schema; read today it is the scene run (keys added since, at their defaults)")
        else:
            moved.append(f"scene {i} differs from {s['file']} (diff it against the scene the run saves with --accept)")
    status = "moved" if moved else ("round-off" if roundoff else "unchanged")
    return GoldenDiff(name, variant, status, moved + roundoff + notes)


def _recorded_hash(path: Path) -> Optional[str]:
    """The hash of a recorded scene file as today's schema reads it (None: missing or refused)."""
    try:
        return Scene.from_toml(path.read_text()).hash()
    except (OSError, IfprsError):
        return None


def check_case_folder(name: str) -> list[str]:
    """What is missing or inconsistent in the folder of case ``name`` (empty: nothing)."""
    problems = []
    d = case_dir(name)
    if not (d / "case.toml").exists():
        return [f"{d}/case.toml is missing"]
    c = load_case(name)
    if c.get("name") != name:
        problems.append(f"{d}/case.toml: name = {c.get('name')!r}, expected {name!r}")
    for ref in c.get("references", []):
        if not (REFERENCE_DIR / ref).exists():
            problems.append(f"{d}/case.toml: reference {ref!r} is not in {REFERENCE_DIR}")
    for quick in (True, False):
        p = golden_path(name, quick)
        if p.exists():
            for s in json.loads(p.read_text())["scenes"]:
                if not (d / s["file"]).exists():
                    problems.append(f"{p.name}: scene file {s['file']} is missing")
    return problems


__all__ = ["DATA_DIR", "MOVED", "GoldenDiff", "accept", "case_dir", "check_case_folder", "compare", "golden_path", "load_case"]
