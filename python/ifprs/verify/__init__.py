"""Verification cases (``ifprs verify``).

Each case runs the engine on a set-up with an independent reference
(an ODE integrated separately, a correlation, digitized experiments; see
``ifprs/reference_data/``), compares with a stated tolerance, and returns a
:class:`CaseResult` whose table goes to ``docs/verification.md``.
``quick=True`` runs a coarse subset (used by the default test suite);
the full cases are run by ``ifprs verify`` and by ``pytest -m slow``.
Every case has a folder ``verify/data/<case>/`` (:mod:`ifprs.verify.golden`) with
what it compares against and its last accepted output and scenes; each run is
compared with them and ``--accept`` rewrites them.
"""

from __future__ import annotations

import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional, Sequence

from ..simulation import record_scenes
from . import golden
from .golden import REFERENCE_DIR


@dataclass
class CaseResult:
    """Outcome of one verification case."""

    name: str
    title: str
    columns: list[str]
    rows: list[list]
    passed: bool
    criterion: str
    notes: list[str] = field(default_factory=list)
    wall_s: float = 0.0
    command: str = ""
    #: the scenes of the simulations the case built, in order (filled by :func:`run`)
    scenes: list = field(default_factory=list, repr=False)
    #: how the run compares with the case's golden output (filled by :func:`run`)
    golden_diff: Optional[golden.GoldenDiff] = None

    def markdown(self) -> str:
        def fmt(v):
            if isinstance(v, bool):
                return "yes" if v else "**no**"
            if isinstance(v, float):
                return f"{v:.4g}"
            return str(v)

        lines = [f"### {self.title}", "", f"Criterion: {self.criterion}. Result: **{'pass' if self.passed else 'FAIL'}** (wall time {self.wall_s:.0f} s).", ""]
        lines.append("| " + " | ".join(self.columns) + " |")
        lines.append("|" + "---|" * len(self.columns))
        for r in self.rows:
            lines.append("| " + " | ".join(fmt(v) for v in r) + " |")
        for n in self.notes:
            lines += ["", n]
        if self.command:
            lines += ["", f"Regenerate: `{self.command}`"]
        return "\n".join(lines) + "\n"


CASES: dict[str, Callable[..., CaseResult]] = {}


def case(name: str):
    def deco(fn):
        CASES[name] = fn
        return fn

    return deco


def read_csv(name: str) -> tuple[list[str], list[list[float]]]:
    """Header and numeric rows of a reference CSV (comment lines skipped)."""
    path = REFERENCE_DIR / name
    lines = [l for l in path.read_text().splitlines() if l and not l.startswith("#")]
    header = lines[0].split(",")
    rows = []
    for l in lines[1:]:
        vals = []
        for v in l.split(","):
            try:
                vals.append(float(v))
            except ValueError:
                vals.append(v)
        rows.append(vals)
    return header, rows


def write_docs(results: Sequence[CaseResult], path: Path) -> Path:
    """Replaces each case's section (between markers) in the Markdown file ``path``
    (``docs/verification.md`` of a checkout; created if absent)."""
    path = Path(path)
    text = path.read_text() if path.exists() else "# Verification\n\n"
    if "## Coupled engine" not in text:
        text += "\n## Coupled engine\n\nTables written by `ifprs verify --write-docs` (see each case for its command).\n"
    for r in results:
        begin, end = f"<!-- case:{r.name} -->", f"<!-- /case:{r.name} -->"
        block = f"{begin}\n{r.markdown()}{end}"
        if begin in text:
            text = re.sub(re.escape(begin) + r".*?" + re.escape(end), lambda m: block, text, flags=re.S)
        else:
            text = text.rstrip() + "\n\n" + block + "\n"
    path.write_text(text)
    return path


def run(names: Sequence[str] = (), quick: bool = False) -> list[CaseResult]:

    names = list(names) or list(CASES)
    unknown = [n for n in names if n not in CASES]
    if unknown:
        raise SystemExit(f"unknown case(s) {unknown}; available: {', '.join(CASES)}")
    out = []
    for n in names:
        t0 = time.perf_counter()
        with record_scenes() as scenes:
            r = CASES[n](quick=quick)
        r.wall_s = time.perf_counter() - t0
        r.scenes = list(scenes)
        r.golden_diff = golden.compare(n, quick, r.columns, r.rows, r.passed, r.scenes)
        out.append(r)
    return out


def accept(results: Sequence[CaseResult], quick: bool, data_dir: Path) -> list[Path]:
    """Writes each result as its case's golden output into the case folders under
    ``data_dir``; a failing one is recorded as failing (the coarse quick variant of
    gondret_bounce fails its criterion by design: a run that then passes shows up as
    ``criterion: fail -> pass``), with a warning."""
    written = []
    for r in results:
        if not r.passed:
            print(f"warning: {r.name}: accepted although its criterion fails (the golden output records the failure)", file=sys.stderr)
        written.append(golden.accept(r.name, quick, r.columns, r.rows, r.passed, r.scenes, data_dir))
    return written


def main(names: Sequence[str] = (), quick: bool = False, write_docs: Optional[Path] = None, list_only: bool = False, accept_into: Optional[Path] = None) -> int:
    """Runs the cases, prints their tables and how each compares with its golden output and,
    with ``write_docs`` (a path), writes the tables there; ``accept_into`` (``--accept``, a
    checkout's ``python/ifprs/verify/data``) makes the results the cases' golden outputs
    there; ``list_only`` (``ifprs verify --list``) prints the case names with their
    descriptions instead."""

    if accept_into is not None and not Path(accept_into).is_dir():
        raise SystemExit(f"--accept {accept_into}: no such directory (run from a checkout's root, or give its python/ifprs/verify/data)")
    if list_only or "list" in names:
        for n, fn in CASES.items():
            print(f"{n:18s} {(fn.__doc__ or '').strip().splitlines()[0]}")
        return 0
    results = run(names, quick=quick)
    for r in results:
        print(r.markdown())
        print(r.golden_diff.text() + "\n")
    if write_docs is not None:
        p = globals()["write_docs"](results, Path(write_docs))
        print(f"wrote {p}")
    if accept_into is not None:
        for p in accept(results, quick, Path(accept_into)):
            print(f"accepted: {p}")
    return 0 if all(r.passed for r in results) else 1


# The cases register themselves with @case; they import CaseResult from this module, so
# they are imported once it is complete (the one import not at the top of a module).
from . import cases  # noqa: E402,F401
