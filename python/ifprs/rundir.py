"""Checkpoints of a run directory, from which a run resumes.

A run into a run directory (``ifprs run --out DIR``, ``Simulation.run(out=DIR)``)
keeps its last checkpoint in ``DIR/checkpoint/`` (``output.checkpoint``): at the
end of the run, on Ctrl-C and every ``output.checkpoint_every_s``. Each
checkpoint is a pair: ``step-<n>.json`` (the step, time, scene hash, thread
count and where each of the scene's writers stood, written first) and
``step-<n>.ifprs-checkpoint`` (the engine state, :meth:`Simulation.checkpoint`'s
format, written last); both are written to temporaries and renamed, and a new pair
replaces the one before only once it is whole. A run killed at any moment
leaves a whole pair to resume from (:func:`latest_checkpoint`), and the
snapshots it wrote after that pair are dropped on resume (the writers'
``rewind``), so the resumed series is the uninterrupted run's bit for bit.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Sequence, Union

from .errors import OutputError
from .writers import _atomic_write, _remove_temporaries

PathLike = Union[str, Path]

#: the folder of a run directory that holds its checkpoint
CHECKPOINTS = "checkpoint"
_SUFFIX = ".ifprs-checkpoint"


class RunCheckpoints:
    """Writes a run directory's checkpoint pairs (the last one kept)."""

    def __init__(self, directory: PathLike, writers: Sequence[Any]):
        """``writers``: the scene's writers of this run directory, whose ``state()``
        each pair records (``ifprs.writers.scene_writers``)."""
        self.directory = Path(directory) / CHECKPOINTS
        self.writers = list(writers)
        self._last_step = None
        _remove_temporaries(self.directory)

    def write(self, sim: Any) -> None:
        """Writes the pair of ``sim``'s current step (nothing if it has one already)."""
        step = sim.step_count
        if step == self._last_step:
            return
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise OutputError(f"cannot create {self.directory}: {e.strerror or e}") from e
        stem = f"step-{step:012d}"
        meta = {
            "step": step,
            "time_s": sim.time,
            "scene_hash": sim.scene.hash(),
            "threads": sim._engine.threads,
            "writers": [w.state() for w in self.writers],
        }
        text = json.dumps(meta, indent=1)
        _atomic_write(self.directory / f"{stem}.json", lambda p: p.write_text(text))
        data = sim._engine.checkpoint()
        _atomic_write(self.directory / f"{stem}{_SUFFIX}", lambda p: p.write_bytes(data))
        for f in self.directory.glob("step-*"):
            if not f.name.startswith(stem + "."):
                f.unlink(missing_ok=True)
        self._last_step = step


def latest_checkpoint(directory: PathLike) -> tuple[Path, dict]:
    """The last whole checkpoint pair of the run directory ``directory``: the engine
    file and its record. Raises :class:`~ifprs.errors.OutputError` when there is none."""
    d = Path(directory) / CHECKPOINTS
    for data in sorted(d.glob(f"step-*{_SUFFIX}"), reverse=True):
        meta = data.with_name(data.name[: -len(_SUFFIX)] + ".json")
        try:
            return data, json.loads(meta.read_text())
        except (OSError, ValueError):
            continue  # a pair without its record is not whole
    raise OutputError(
        f"{directory}: holds no checkpoint to resume from ({CHECKPOINTS}/step-*{_SUFFIX}); a run into a run directory "
        "writes one at its end, on Ctrl-C and every output.checkpoint_every_s, unless output.checkpoint = false"
    )


def rewind(writers: Sequence[Any], meta: dict) -> None:
    """Brings the scene's writers of a resumed run back to where they stood at the
    checkpoint ``meta`` (dropping the snapshots a killed run wrote after it)."""
    states = meta.get("writers", [])
    kinds = [s.get("writer") for s in states]
    mine = [w.state()["writer"] for w in writers]
    if kinds != mine:
        raise OutputError(f"the checkpoint's run wrote {kinds or 'no snapshots'}, this scene's [output] asks for {mine}: resume with the scene the run started with")
    for w, s in zip(writers, states):
        w.rewind(s)


__all__ = ["CHECKPOINTS", "RunCheckpoints", "latest_checkpoint", "rewind"]
