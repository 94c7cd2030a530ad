"""ifprs: a fast, verified semi-resolved CFD-DEM engine for rocks in inclined fall pipes.

All quantities are SI (m, s, kg, N, Pa); units are part of every scene key
(``diameter_m``) and ride along as Arrow field metadata in snapshots.

Quick start::

    import ifprs
    sim = ifprs.Simulation(ifprs.scenes.settling_sphere())
    sim.run(until=0.5)
    table = sim.particles()          # a pyarrow.Table sharing engine memory

See ``docs/user-guide.md``.
"""

from __future__ import annotations

from ._core import __version__
from .errors import IfprsError, OutputError, SceneError, SolverError, StabilityError
from .scene import Scene
from .simulation import IterationInterval, Simulation, TimeInterval, WallTimeInterval
from .writers import ParquetWriter, VTKWriter, read_series, read_vtu
from . import scenes
from .info import prune

__all__ = [
    "__version__",
    "Scene",
    "Simulation",
    "TimeInterval",
    "IterationInterval",
    "WallTimeInterval",
    "ParquetWriter",
    "VTKWriter",
    "read_series",
    "read_vtu",
    "scenes",
    "prune",
    "IfprsError",
    "SceneError",
    "StabilityError",
    "SolverError",
    "OutputError",
]
