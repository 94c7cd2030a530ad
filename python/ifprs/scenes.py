"""Scene presets: ready-made, validated scenes for the common cases.

Each function returns a :class:`ifprs.Scene`; pass keyword arguments to vary
it, or call ``.to_dict()`` and edit.
"""

from __future__ import annotations

import math
from typing import Optional

from .scene import Scene

WATER = {"density_kg_m3": 998.2, "kinematic_viscosity_m2_s": 1.0035e-6}


def pipe_pour(
    n_particles: int = 300,
    angle_deg: float = 60.0,
    d_p: float = 0.014,
    rho_p: float = 2650.0,
    length_m: float = 1.0,
    radius_m: float = 0.06,
    end_s: float = 1.0,
    seed: int = 1,
) -> Scene:
    """Dry rocks released at random in a closed pipe tilted ``angle_deg`` from the
    horizontal (gravity rotated; the pipe axis is z). A DEM-only scene that runs
    in seconds; the default scene of ``ifprs run``."""
    a = math.radians(angle_deg)
    g = [-9.81 * math.cos(a), 0.0, -9.81 * math.sin(a)]
    return Scene(
        {
            "name": f"pipe_pour_{angle_deg:g}deg",
            "description": "rocks released in a closed inclined pipe (DEM only)",
            "seed": seed,
            "gravity_m_s2": g,
            "materials": [{"name": "rock", "density_kg_m3": rho_p, "youngs_modulus_pa": 6e7, "poisson_ratio": 0.25, "restitution": 0.5, "sliding_friction": 0.5}],
            "particles": [
                {
                    "material": "rock",
                    "placement": "random",
                    "count": n_particles,
                    "region": {"shape": "cylinder", "start_m": [0.0, 0.0, 0.0], "end_m": [0.0, 0.0, length_m], "radius_m": radius_m},
                    "diameter": {"kind": "constant", "diameter_m": d_p},
                }
            ],
            "dem": {
                "contact_model": "hertz",
                "walls": [{"shape": "pipe", "start_m": [0.0, 0.0, 0.0], "end_m": [0.0, 0.0, length_m], "radius_m": radius_m, "cap_start": True, "cap_end": True}],
            },
            "time": {"dt_s": 1e-3, "end_s": end_s},
            "output": {"every_s": 0.05, "formats": ["parquet", "vtk"]},
        }
    )


def settling_sphere(
    d_p: float = 0.01,
    rho_p: float = 2650.0,
    dx: float = 0.01,
    width_m: float = 0.3,
    height_m: float = 0.9,
    gamma: float = 1.0,
    cd_factor: float = 1.0,
    kernel: str = "gaussian_polynomial",
    dt_s: float = 1e-3,
    end_s: float = 0.6,
    two_d: bool = False,
) -> Scene:
    """A single sphere settling from rest in a closed box of water (thesis table 5.1:
    10 mm rock, 0.3 m wide domain, gamma = 1, dt = 1e-3 s)."""
    ny_hi = dx if two_d else width_m
    grid = {"lower_m": [0.0, 0.0, 0.0], "upper_m": [width_m, ny_hi, height_m], "spacing_m": dx, "two_d": two_d}
    if two_d:
        grid["boundaries"] = {"y_lo": "periodic", "y_hi": "periodic"}
    return Scene(
        {
            "name": f"settling_sphere_d{d_p * 1e3:g}mm_dx{dx * 1e3:g}mm",
            "materials": [{"name": "rock", "density_kg_m3": rho_p, "cd_factor": cd_factor}],
            "particles": [{"material": "rock", "placement": "explicit", "positions_m": [0.5 * width_m, 0.5 * ny_hi, height_m - 0.1], "diameters_m": [d_p]}],
            "fluid": {**WATER, "grid": grid},
            "dem": {"walls": [{"shape": "box", "lower_m": [0.0, -1.0 if two_d else 0.0, 0.0], "upper_m": [width_m, 1.0 if two_d else width_m, height_m]}]},
            "coupling": {"kernel": kernel, "gamma": gamma},
            "time": {"dt_s": dt_s, "end_s": end_s, "adaptive": False},
        }
    )


def default_scene() -> Scene:
    """The scene ``ifprs run`` uses without a scene file."""
    return pipe_pour()


__all__ = ["pipe_pour", "settling_sphere", "default_scene"]
