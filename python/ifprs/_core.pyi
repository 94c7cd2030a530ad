"""Type stubs of the Rust extension module ``ifprs._core`` (crates/py)."""

from typing import Any, Optional, Sequence

__version__: str
GAMMA_RATIO_THRESHOLD: float

def version() -> str: ...

class ArrowBatch:
    """A snapshot of engine columns; implements the Arrow PyCapsule protocol."""

    def __arrow_c_array__(self, requested_schema: Optional[Any] = None) -> tuple[Any, Any]: ...
    @property
    def num_rows(self) -> int: ...
    @property
    def column_names(self) -> list[str]: ...
    def buffer_address(self, name: str) -> int: ...

def check_scene(scene_toml: str) -> str:
    """Reads a resolved scene file as the engine would, without building it; returns the scene as the
    engine writes it back. Raises ``SceneError`` naming an unknown or missing key or an unknown enum value."""

class Engine:
    """A built simulation; use :class:`ifprs.Simulation`, which wraps it."""

    def __init__(self, scene_toml: str, scene_hash: str, threads: Optional[int] = None) -> None:
        """Builds the engine from a resolved scene file (``Scene.to_toml()``), which the engine reads itself."""
    @property
    def time(self) -> float:
        """Simulated time [s]."""
    @property
    def step_count(self) -> int: ...
    @property
    def threads(self) -> int: ...
    def advance(self, max_steps: int, until: float, wall_budget_s: float, land_at: float = ...) -> dict[str, Any]:
        """Advances at most ``max_steps`` steps until the time reaches ``until`` [s] (the first step boundary at or
        after it; a finite ``land_at >= until``: the steps that would pass it shortened to end on it), for about
        ``wall_budget_s`` [s] of wall time."""
    def last_report(self) -> dict[str, Any]: ...
    def insertion_totals(self) -> list[tuple[int, float, float]]: ...
    def particles_batch(self, forces: bool = False) -> ArrowBatch: ...
    def fields_batch(self) -> ArrowBatch: ...
    def grid_faces(self) -> tuple[list[float], list[float], list[float]]: ...
    def particle_column_address(self, name: str) -> int: ...
    def info(self) -> dict[str, Any]: ...
    def phase_times(self) -> dict[str, float]: ...
    def capture_pressure_system(self) -> None: ...
    def captured_pressure_system(self) -> Optional[bytes]: ...
    def checkpoint(self) -> bytes:
        """The complete engine state (scene included); :meth:`from_checkpoint` continues bit for bit."""
    @staticmethod
    def from_checkpoint(data: bytes, threads: Optional[int] = None) -> "Engine":
        """Rebuilds an engine from :meth:`checkpoint` bytes; raises ``OutputError`` for damaged or foreign data."""
    def scene_toml(self) -> str:
        """The scene as TOML (readable by ``ifprs.Scene.from_toml``)."""

def kernel_weights(
    faces: tuple[Sequence[float], Sequence[float], Sequence[float]],
    fluid_fraction: Sequence[float],
    position: Sequence[float],
    diameter: float,
    kernel: str = "gaussian_polynomial",
    gamma: float = 1.0,
    periodic: Sequence[bool] = (False, False, False),
    two_d: bool = False,
) -> tuple[list[int], list[float], list[int], list[float]]:
    """(spread cells, spread weights, sampling cells, sampling weights) of one particle."""

def spread_volume(
    faces: tuple[Sequence[float], Sequence[float], Sequence[float]],
    fluid_fraction: Sequence[float],
    x: Sequence[float],
    y: Sequence[float],
    z: Sequence[float],
    diameter: Sequence[float],
    kernel: str = "gaussian_polynomial",
    gamma: float = 1.0,
    periodic: Sequence[bool] = (False, False, False),
    two_d: bool = False,
) -> tuple[list[float], float]:
    """(alpha_p per cell, particle volume on the grid [m^3])."""
