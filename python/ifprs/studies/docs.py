"""The docs-section writer of the study and benchmark scripts: one ``## heading`` section of a
Markdown file replaced (or appended), and the provenance every table carries (commit, CPU model)."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path
from typing import Optional


def replace_section(text: str, heading: str, section: str) -> str:
    """Replace the section whose first line is ``## heading`` (up to the next heading
    of level 1 or 2) in ``text`` by ``section`` (which starts with that heading line),
    or append it."""
    lines = text.splitlines(keepends=True)
    head = re.compile(r"^##\s+" + re.escape(heading) + r"\s*$")
    start = next((i for i, l in enumerate(lines) if head.match(l.rstrip("\n"))), None)
    if start is None:
        base = text.rstrip("\n")
        return (base + "\n\n" if base else "") + section.rstrip("\n") + "\n"
    end = len(lines)
    for j in range(start + 1, len(lines)):
        if re.match(r"^#{1,2}\s", lines[j]):
            end = j
            break
    new = "".join(lines[:start]) + section.rstrip("\n") + "\n"
    if end < len(lines):
        new += "\n" + "".join(lines[end:])
    return new


def write_section(path: Path, heading: str, body: str) -> None:
    """Writes ``## heading`` + ``body`` into the Markdown file ``path`` (created if absent)."""
    text = path.read_text() if path.exists() else "# Benchmarks\n"
    path.write_text(replace_section(text, heading, f"## {heading}\n\n{body.rstrip()}\n"))


def git_commit(repo: Optional[Path] = None) -> str:
    """The short hash of the commit checked out in ``repo`` (default: the working directory),
    for the provenance line of a section ("?" outside git)."""
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=repo, capture_output=True, text=True).stdout.strip() or "?"
    except OSError:
        return "?"


def cpu_model() -> str:
    """The host's CPU model (``/proc/cpuinfo``), for the provenance line every benchmark table carries."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown CPU"


def save_figure(fig, path: Path, dpi: int = 120) -> Path:
    """Lays out ``fig``, writes it to ``path`` (a docs figure), closes it and prints the
    path (what every study script does with its figures)."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    print(path)
    return path
