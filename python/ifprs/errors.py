"""The exception tree of ifprs.

Every error the engine raises is an :class:`IfprsError`; the subclasses say
what went wrong and also derive from the matching built-in exception, so
``except ValueError`` keeps working for bad input.

- :class:`SceneError` (``ValueError``): a scene, argument or array is invalid.
  The message names the key path (e.g. ``particles.diameter_m``), the value
  and the allowed range.
- :class:`StabilityError` (``ArithmeticError``): a run crossed a stability
  limit (Courant number, contact resolution, NaN). The message names the
  limit, the value and the remedy. The state is left as it was before the
  failing step.
- :class:`SolverError` (``RuntimeError``): an iterative solver did not
  converge (iterations and residual are named).
- :class:`OutputError` (``OSError``): output could not be written or read.
"""

from __future__ import annotations

from typing import Any, Optional


class IfprsError(Exception):
    """Base class of every error raised by ifprs.

    Where they apply, the structured parts of the message are attributes
    (``None`` otherwise):

    - ``key``: the scene key (path) to change, e.g. ``"fluid.turbulence"`` or
      ``"materials[0].restitution"``; for a stability limit the key that remedies
      it (``"time.dt_s"`` for a Courant number above its limit);
    - ``value``: the value that was refused, or the quantity that crossed its
      limit (a number where it is one);
    - ``limit``: the allowed range or values in words (``"[0.01, 1.0]"``,
      ``"one of `laminar`, `smagorinsky`, `wale`"``), or the number crossed.
    """

    def __init__(self, *args: Any, key: Optional[str] = None, value: Any = None, limit: Any = None) -> None:
        super().__init__(*args)
        self.key = key
        self.value = value
        self.limit = limit


class SceneError(IfprsError, ValueError):
    """Invalid scene, argument or array (names the key path and allowed range)."""


class StabilityError(IfprsError, ArithmeticError):
    """A stability limit was crossed (names the limit, the value and the remedy)."""


class SolverError(IfprsError, RuntimeError):
    """An iterative solver failed to converge."""


class OutputError(IfprsError, OSError):
    """Output could not be written or read."""


__all__ = ["IfprsError", "SceneError", "StabilityError", "SolverError", "OutputError"]
