"""ifprs: a fast, verified semi-resolved CFD-DEM engine for rocks in inclined fall pipes.

All quantities are SI (m, s, kg, N, Pa).
"""

from __future__ import annotations

from ._core import __version__

__all__ = ["__version__"]
