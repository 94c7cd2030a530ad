"""Scene presets: ready-made, validated scenes for the common cases.

Each function returns a :class:`ifprs.Scene`; pass keyword arguments to vary
it, or call ``.to_dict()`` and edit.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

from .errors import SceneError
from .scene import Scene
from .scene_schema import _distribution

_SIZE = _distribution()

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
    """The scene ``ifprs run`` uses without a scene file: the thesis's inclined
    fall pipe (:func:`inclined_fall_pipe`) at 60 degrees with 550 rocks of 14 mm
    placed at random, Cd factor 3, gamma 1, for 2 s, on a coarse grid (15 mm
    cells in the pipe instead of 7.5 mm) so that it runs in minutes on two
    cores. It writes particle snapshots and a mid-plane slice of the fluid
    every 0.05 s; ``ifprs run`` adds the pipe's summary and pictures. The
    thesis grid is ``inclined_fall_pipe(angle_deg=60)``."""
    d = inclined_fall_pipe(angle_deg=60.0, n_particles=550, dx_pipe=0.015, end_s=2.0).to_dict()
    d["name"] = "ifp_60deg_550_particles_demo"
    d["description"] += "; coarse 15 mm pipe cells (the demo of `ifprs run`)"
    d["output"].update(fields=True, fields_slice="y0")
    return Scene(d)


__all__ = ["pipe_pour", "settling_sphere", "default_scene"]


# --------------------------------------------------------------------------
# The inclined fall pipe (thesis table 5.6)

PIPE_LENGTH_M = 2.88
PIPE_DIAMETER_M = 0.12
TEST_SECTION_M = 1.44  # the lower half, the lab's pipe length (thesis 5.5.2)


def ifp_gravity(angle_deg: float, g: float = 9.81) -> list[float]:
    """Gravity for a pipe along +z (mouth at z = 0, closed top at z = L) tilted
    ``angle_deg`` above the horizontal: the downhill direction is -z and the
    pipe's lower side is -x (the thesis tilts the pipe by rotating gravity)."""
    a = math.radians(angle_deg)
    return [-g * math.cos(a), 0.0, -g * math.sin(a)]


def _mean_volume(dist: dict) -> float:
    """The mean volume [m^3] of a rock drawn from the size distribution ``dist`` (a scene's
    ``diameter`` table): exact for a constant or uniform diameter, by a fine quadrature of the
    truncated normal's density."""
    kind = dist.get("kind", "constant")
    if kind not in ("constant", "uniform", "normal"):
        raise SceneError(f"diameter.kind = {kind!r}: the preset counts rocks for constant, uniform or normal sizes only (give n_particles in a scene file for the others)", key="diameter", value=kind, limit="constant, uniform or normal")
    dist = _SIZE.resolve(dist, "diameter")  # the schema's defaults for keys left out
    if kind == "constant":
        return math.pi / 6 * float(dist["diameter_m"]) ** 3
    if kind == "uniform":
        a, b = float(dist["min_m"]), float(dist["max_m"])
        return math.pi / 6 * (b**4 - a**4) / (4.0 * (b - a)) if b > a else math.pi / 6 * a**3
    if kind == "normal":
        mu, sd, a, b = (float(dist[k]) for k in ("mean_m", "std_m", "min_m", "max_m"))
        ds = [a + (b - a) * (i + 0.5) / 2000 for i in range(2000)]
        w = [math.exp(-0.5 * ((d - mu) / sd) ** 2) if sd > 0 else float(abs(d - mu) < (b - a) / 2000) for d in ds]
        return math.pi / 6 * sum(wi * d**3 for wi, d in zip(w, ds)) / sum(w)
    raise AssertionError(kind)  # refused above


def inclined_fall_pipe(
    angle_deg: float = 60.0,
    n_particles: Optional[int] = 550,
    concentration: Optional[float] = None,
    d_p: float = 0.014,
    rho_p: float = 2650.0,
    cd_factor: float = 3.0,
    gamma: float = 1.0,
    dx_pipe: float = 0.0075,
    dx_tank: float = 0.03,
    dt_s: float = 2e-3,
    placement: str = "random",
    production_kg_s: Optional[float] = None,
    tank_width_m: float = 0.36,
    tank_below_m: float = 0.36,
    tank_above_m: float = 0.36,
    wall_thickness_m: float = 0.005,
    pipe_length_m: float = PIPE_LENGTH_M,
    pipe_diameter_m: float = PIPE_DIAMETER_M,
    end_s: float = 5.0,
    seed: int = 1,
    kernel: str = "gaussian_polynomial",
    youngs_modulus_pa: float = 6e7,
    oval_aspect: float = 1.0,
    top_inflow_m_s: float = 0.0,
    opening_along_m: Optional[Sequence[float]] = None,
    opening_half_angle_deg: float = 30.0,
    wall_friction: Optional[float] = None,
    open_tank: bool = False,
    sizes_m: Optional[Sequence[float]] = None,
    diameter: Optional[dict] = None,
) -> Scene:
    """The thesis's inclined fall pipe (table 5.6, figures 5.7-5.8).

    A pipe of 120 mm inner diameter and 2.88 m length along +z, closed at the
    top (z = L), its mouth (z = 0) in a closed tank of water, tilted by
    rotating gravity (:func:`ifp_gravity`), so one grid serves all angles.
    Particles of 14 mm and 2650 kg/m^3 with Cd factor 3, gamma = 1, dt = 2e-3 s;
    7.5 mm cells in the pipe, graded to ``dx_tank`` in the tank.

    Either 275 / 550 particles (``n_particles``; 1.25% / 2.5% of the pipe
    volume; or give ``concentration``) placed over the whole pipe at random
    (seeded, without overlap) or on an even lattice (``placement``), or a
    production-fed run (``production_kg_s``, the lab's control variable:
    0.16-0.64 kg/s): particles inserted near the top at that mass rate and
    removed once they have fallen below the mouth, so the pipe reaches a
    steady state.

    ``oval_aspect`` > 1 makes the pipe an oval of the same area (issue 20's
    lever against clusters): semi-axes ``R sqrt(k)`` across the inclination
    plane (along y, so the lower side is wide and flat) and ``R / sqrt(k)`` in
    it, for the fluid (``elliptic_cylinder``, ``elliptic_tube_wall``) and the
    DEM (``elliptic_pipe``). Rocks are then placed and inserted in the
    inscribed circle of the oval.

    ``top_inflow_m_s`` > 0 pumps water into the top of the pipe (issue 20's
    first lever): the grid's top face is an inflow at that speed down the
    pipe's axis, open where the pipe meets it (the fluid pipe runs through the
    top face; the rocks' cap stays), and the tank's +x side is an open face the
    water leaves by. The volume rate is the speed times the open area the grid
    resolves of the pipe's section.

    ``opening_along_m = (z0, z1)`` cuts a hole in the pipe wall (issue 20's
    second lever): the wall between ``z0`` and ``z1`` metres above the mouth,
    within ``opening_half_angle_deg`` of the upper side (+x, away from the side
    the rocks slide on), is gone for the water and for the rocks. Outside the
    hole the water of a channel across the grid stands for the sea around the
    pipe: the channel reaches the grid's +x face, which is open (still water at
    its hydrostatic pressure), and so does the tank's +x side, so the water
    the rocks draw in through the hole can leave at the mouth. A rock that
    leaves through the hole is removed once its centre is past the wall (and
    is not counted as production at the mouth, ``analysis.mouth_outflow``).

    ``open_tank`` opens the tank's +x side as the two levers above do (an open
    face at still water's hydrostatic pressure), without either: the control
    case that tells a lever's effect from that of the open side.

    ``sizes_m`` places (or feeds) rocks of several sizes at once (thesis 8.2: "3
    sizes would probably suffice"), each size with an equal share of the rock
    volume: that of ``concentration`` (else of ``n_particles`` rocks of ``d_p``),
    or of the production. ``diameter`` instead draws every rock from a size
    distribution (a scene's ``diameter`` table, e.g. ``{"kind": "uniform",
    "min_m": 0.010, "max_m": 0.018}``), as many as ``concentration`` (or
    ``n_particles`` rocks of ``d_p``) fills with the distribution's mean volume.

    ``wall_friction`` sets the sliding friction between the rocks and the pipe
    wall (issue 20's fourth lever; default: the rocks' own 0.5, thesis table
    5.6): the pipe wall is then of a material ``wall``, the rock's twin, and the
    rock-wall pair gets that friction (``dem.pairs``).

    The tank around the mouth is ``tank_width_m`` wide, ``tank_below_m`` deep
    and ``tank_above_m`` high above the mouth. The height is 0.36 m: on the
    thesis grid the rocks' mean speed falls by 2.9 % from the former 0.12 m to
    0.36 m and by a further 0.6 % to 0.48 m (docs/results.md, "Tank size on the
    thesis grid"; the return flow enters the pipe from above the mouth). The
    studies and benchmarks recorded with 0.12 m pin it (their sweep files'
    ``[pinned]`` table, the benchmarks' ``tank_above_m=0.12``).
    """
    if not (isinstance(top_inflow_m_s, (int, float)) and 0.0 <= top_inflow_m_s <= 5.0):
        raise SceneError(f"top_inflow_m_s = {top_inflow_m_s!r} is outside the allowed range [0, 5] m/s", key="top_inflow_m_s", value=top_inflow_m_s, limit="[0, 5] m/s")
    if opening_along_m is not None:
        ok = isinstance(opening_along_m, Sequence) and len(opening_along_m) == 2 and all(isinstance(v, (int, float)) for v in opening_along_m)
        if not (ok and 0.0 <= opening_along_m[0] < opening_along_m[1] <= pipe_length_m):
            raise SceneError(
                f"opening_along_m = {opening_along_m!r}: expected (z0, z1) with 0 <= z0 < z1 <= pipe_length_m = {pipe_length_m} m",
                key="opening_along_m",
                value=opening_along_m,
                limit=f"0 <= z0 < z1 <= {pipe_length_m} m",
            )
        if oval_aspect != 1.0:
            raise SceneError("opening_along_m: an opening is cut in a circular pipe only (oval_aspect must be 1)", key="opening_along_m", value=opening_along_m, limit="oval_aspect = 1")
        if not (isinstance(opening_half_angle_deg, (int, float)) and 0.0 < opening_half_angle_deg <= 90.0):
            raise SceneError(
                f"opening_half_angle_deg = {opening_half_angle_deg!r} is outside the allowed range (0, 90] degrees",
                key="opening_half_angle_deg",
                value=opening_half_angle_deg,
                limit="(0, 90] deg",
            )
    if sizes_m is not None:
        if not (isinstance(sizes_m, Sequence) and len(sizes_m) >= 1 and all(isinstance(v, (int, float)) and 0.0 < v <= 0.5 * pipe_diameter_m for v in sizes_m)):
            raise SceneError(f"sizes_m = {sizes_m!r}: expected one or more diameters in (0, {0.5 * pipe_diameter_m:g}] m (half the pipe)", key="sizes_m", value=sizes_m, limit=f"(0, {0.5 * pipe_diameter_m:g}] m each")
        if diameter is not None:
            raise SceneError("sizes_m and diameter: give one of them", key="sizes_m", value=sizes_m)
        if placement != "random" and production_kg_s is None:
            raise SceneError(f"sizes_m: several sizes are placed at random only (placement = {placement!r})", key="placement", value=placement, limit="random")
    if wall_friction is not None and not (isinstance(wall_friction, (int, float)) and 0.0 <= wall_friction <= 10.0):
        raise SceneError(f"wall_friction = {wall_friction!r} is outside the allowed range [0, 10]", key="wall_friction", value=wall_friction, limit="[0, 10]")
    if not (isinstance(oval_aspect, (int, float)) and 1.0 <= oval_aspect <= 4.0):
        raise SceneError(f"oval_aspect = {oval_aspect!r} is outside the allowed range [1, 4]", key="oval_aspect", value=oval_aspect, limit="[1, 4]")
    L, R = pipe_length_m, 0.5 * pipe_diameter_m
    half = 0.5 * tank_width_m
    r_out = R + wall_thickness_m
    semi = [R * math.sqrt(oval_aspect), R / math.sqrt(oval_aspect)]  # along y, along x
    lower = [-half, -half, -tank_below_m]
    upper = [half, half, L]
    pipe_vol = math.pi * R * R * L
    v_p = math.pi / 6 * d_p**3
    rock_volume = concentration * pipe_vol if concentration is not None else (n_particles or 0) * v_p
    if production_kg_s is None and concentration is not None:
        n_particles = int(round(concentration * pipe_vol / v_p))
    band = max(semi) + wall_thickness_m + 2 * dx_pipe
    grid = {
        "lower_m": lower,
        "upper_m": upper,
        "spacing_m": dx_tank,
        "refine": [
            # the pipe cross-section along its whole length, and the mouth region
            {"lower_m": [-band, -band, -0.5 * tank_below_m], "upper_m": [band, band, L], "spacing_m": dx_pipe},
        ],
        "boundaries": {f"{a}_{s}": "no_slip" for a in "xyz" for s in ("lo", "hi")},
    }
    geometry = [
        {"shape": "cylinder", "start_m": [0.0, 0.0, -1e-9], "end_m": [0.0, 0.0, L], "radius_m": R, "role": "fluid"},
        {"shape": "box", "lower_m": lower, "upper_m": [half, half, tank_above_m], "role": "fluid"},
        {"shape": "tube_wall", "start_m": [0.0, 0.0, 0.0], "end_m": [0.0, 0.0, L], "inner_radius_m": R, "outer_radius_m": r_out, "role": "solid"},
    ]
    if top_inflow_m_s > 0.0:
        # the fluid pipe continues through the top face, so that face is open inside the pipe
        geometry[0] = {**geometry[0], "end_m": [0.0, 0.0, L + 1.0]}
        # and the tank through its +x side, so that face has open area
        geometry[1] = {**geometry[1], "upper_m": [half + 1.0, half, tank_above_m]}
        grid["boundaries"] = {**grid["boundaries"], "z_hi": "inflow", "x_hi": "open"}
        grid["inflow_m_s"] = {"z_hi": [0.0, 0.0, -float(top_inflow_m_s)]}
    if open_tank and top_inflow_m_s == 0.0:
        geometry[1] = {**geometry[1], "upper_m": [half + 1.0, half, tank_above_m]}
        grid["boundaries"] = {**grid["boundaries"], "x_hi": "open"}
    pipe_wall = {"shape": "pipe", "start_m": [0.0, 0.0, 0.0], "end_m": [0.0, 0.0, L], "radius_m": R, "cap_start": False, "cap_end": True}
    if opening_along_m is not None:
        z0, z1 = float(opening_along_m[0]), float(opening_along_m[1])
        # the hole's chord at the inner radius, and the channel from it through the wall to the open +x face
        chord = R * math.sin(math.radians(opening_half_angle_deg))
        geometry.append({"shape": "box", "lower_m": [0.0, -chord, z0], "upper_m": [half + 1.0, chord, z1], "role": "opening"})
        geometry[1] = {**geometry[1], "upper_m": [half + 1.0, half, tank_above_m]}
        grid["boundaries"] = {**grid["boundaries"], "x_hi": "open"}
        pipe_wall["openings"] = [{"along_m": [z0, z1], "toward": [1.0, 0.0, 0.0], "half_angle_deg": float(opening_half_angle_deg)}]
        # a rock whose centre has passed the wall through the hole leaves the simulation (the
        # tank's +x plane would hold it in the channel, and the pipe's outside is no DEM wall)
        lost = [{"region": {"shape": "box", "lower_m": [r_out, -chord - d_p, z0 - d_p], "upper_m": [half + 1.0, chord + d_p, z1 + d_p]}}]
    else:
        lost = []
    if oval_aspect != 1.0:
        oval = {"semi_axes_m": semi, "major_axis": [0.0, 1.0, 0.0]}
        geometry[0] = {"shape": "elliptic_cylinder", "start_m": [0.0, 0.0, -1e-9], "end_m": geometry[0]["end_m"], **oval, "role": "fluid"}
        geometry[2] = {
            "shape": "elliptic_tube_wall",
            "start_m": [0.0, 0.0, 0.0],
            "end_m": [0.0, 0.0, L],
            "inner_semi_axes_m": semi,
            "outer_semi_axes_m": [r + wall_thickness_m for r in semi],
            "major_axis": [0.0, 1.0, 0.0],
            "role": "solid",
        }
        pipe_wall = {"shape": "elliptic_pipe", "start_m": [0.0, 0.0, 0.0], "end_m": [0.0, 0.0, L], **oval, "cap_start": False, "cap_end": True}
        R = min(semi)  # rocks placed and inserted in the inscribed circle
    walls = [
        pipe_wall,
        # the tank as five planes (infinite planes never touch particles inside the pipe)
        {"shape": "plane", "point_m": [-half, 0.0, 0.0], "normal": [1.0, 0.0, 0.0]},
        {"shape": "plane", "point_m": [half, 0.0, 0.0], "normal": [-1.0, 0.0, 0.0]},
        {"shape": "plane", "point_m": [0.0, -half, 0.0], "normal": [0.0, 1.0, 0.0]},
        {"shape": "plane", "point_m": [0.0, half, 0.0], "normal": [0.0, -1.0, 0.0]},
        {"shape": "plane", "point_m": [0.0, 0.0, -tank_below_m], "normal": [0.0, 0.0, 1.0]},
    ]
    particles, insertion, removal = [], [], []
    region_pipe = {"shape": "cylinder", "start_m": [0.0, 0.0, 0.0], "end_m": [0.0, 0.0, L], "radius_m": R}
    # the size classes: (diameter table, share of the rock volume or production)
    if sizes_m is not None:
        classes = [({"kind": "constant", "diameter_m": float(d)}, 1.0 / len(sizes_m)) for d in sizes_m]
    elif diameter is not None:
        classes = [(dict(diameter), 1.0)]
    else:
        classes = [({"kind": "constant", "diameter_m": d_p}, 1.0)]
    if (sizes_m is not None or diameter is not None) and production_kg_s is None and rock_volume <= 0.0:
        raise SceneError("sizes_m / diameter: no rock volume to share (give concentration, or n_particles > 0)", key="concentration", value=concentration, limit="> 0")
    for dist, share in classes:
        if production_kg_s is None:
            count = int(n_particles)
            if sizes_m is not None or diameter is not None:
                count = int(round(share * rock_volume / _mean_volume(dist)))
            particles.append({"material": "rock", "placement": placement, "count": count, "region": region_pipe, "diameter": dist})
        else:
            insertion.append(
                {
                    "material": "rock",
                    "region": {"shape": "cylinder", "start_m": [0.0, 0.0, L - 0.3], "end_m": [0.0, 0.0, L - 0.02], "radius_m": R},
                    "mass_rate_kg_s": production_kg_s * share,
                    "diameter": dist,
                }
            )
    # particles that have fallen well below the mouth leave the simulation
    removal.append({"region": {"shape": "half_space", "point_m": [0.0, 0.0, -0.5 * tank_below_m], "normal": [0.0, 0.0, -1.0]}})
    removal.extend(lost)
    rock = {"name": "rock", "density_kg_m3": rho_p, "cd_factor": cd_factor, "youngs_modulus_pa": youngs_modulus_pa, "poisson_ratio": 0.25, "restitution": 0.5, "sliding_friction": 0.5}
    materials, pairs = [rock], []
    if wall_friction is not None:
        # the wall: the rock's twin (same stiffness and restitution), with its own friction against the rocks
        materials.append({**rock, "name": "wall"})
        pairs.append({"materials": ["rock", "wall"], "sliding_friction": float(wall_friction)})
        walls[0] = {**walls[0], "material": "wall"}
    what = f"{sum(p['count'] for p in particles)} particles" if production_kg_s is None else f"{production_kg_s} kg/s"
    if sizes_m is not None:
        what += " sizes " + "-".join(f"{1e3 * d:g}" for d in sizes_m) + " mm"
    elif diameter is not None:
        what += f" {diameter.get('kind', 'graded')} sizes"
    if oval_aspect != 1.0:
        what += f" oval {oval_aspect:g}"
    if top_inflow_m_s > 0.0:
        what += f" inflow {top_inflow_m_s:g} m/s"
    if opening_along_m is not None:
        what += f" opening {opening_along_m[0]:g}-{opening_along_m[1]:g} m"
    if wall_friction is not None:
        what += f" wall friction {wall_friction:g}"
    if open_tank:
        what += " open tank"
    return Scene(
        {
            "name": f"ifp_{angle_deg:g}deg_{what.replace(' ', '_')}",
            "description": f"inclined fall pipe at {angle_deg} deg, {what}, Cd factor {cd_factor}, gamma {gamma}",
            "seed": seed,
            "gravity_m_s2": ifp_gravity(angle_deg),
            "materials": materials,
            "particles": particles,
            "insertion": insertion,
            "removal": removal,
            # a relative continuity tolerance of 1e-6 of the velocity scale (OpenFOAM-like);
            # the speed-vs-accuracy study (docs/speed-vs-accuracy.md) shows its effect
            "fluid": {**WATER, "geometry": geometry, "grid": grid, "pressure_tolerance": 1e-6},
            "dem": {"contact_model": "hertz", "walls": walls, **({"pairs": pairs} if pairs else {})},
            "coupling": {"kernel": kernel, "gamma": gamma},
            "time": {"dt_s": dt_s, "end_s": end_s, "adaptive": True},
            "output": {"every_s": 0.05, "formats": ["parquet"]},
        }
    )


__all__ += ["inclined_fall_pipe", "ifp_gravity"]


#: The lab-scale arguments of :func:`inclined_fall_pipe` that are lengths [m], times [s] and speeds
#: [m/s], for Froude scaling (:func:`field_fall_pipe`).
_LENGTH_ARGS = ("d_p", "dx_pipe", "dx_tank", "tank_width_m", "tank_below_m", "tank_above_m", "wall_thickness_m", "pipe_length_m", "pipe_diameter_m")
_TIME_ARGS = ("dt_s", "end_s")


def field_fall_pipe(scale: float = 8.0, **lab) -> Scene:
    """The lab's inclined fall pipe scaled up by Froude similarity (issue 20, lab to field).

    ``lab`` are arguments of :func:`inclined_fall_pipe` at lab scale (its defaults: the
    thesis's 120 mm x 2.88 m pipe, 14 mm rocks); every length is multiplied by ``scale``
    (``scale = 8``: a 0.96 m x 23 m pipe, 112 mm rocks, 60 mm pipe cells), every time
    (``dt_s``, ``end_s``, the snapshot interval) and speed (``top_inflow_m_s``) by
    ``sqrt(scale)``, a production by ``scale**2.5``, the sizes of ``sizes_m`` and
    ``diameter`` by ``scale``, and the rocks' Young's modulus by
    ``scale`` (a Hertz contact's overlap then keeps its ratio to the diameter and its
    duration scales as the flow's time, so the DEM is exactly similar). The rock count
    and the concentration stay. Gravity, densities and the water's viscosity stay too:
    the Froude number ``u / sqrt(g d)`` is the lab's, the Reynolds number ``u d / nu``
    grows by ``scale**1.5`` (22.6 at ``scale = 8``), and that is the only thing that
    differs, through the drag law and the flow. The grid has the lab's cell count, so a
    case costs about what the lab case costs per step, with ``sqrt(scale)`` fewer steps
    per simulated second.
    """
    if not (isinstance(scale, (int, float)) and 0.1 <= scale <= 100.0):
        raise SceneError(f"scale = {scale!r} is outside the allowed range [0.1, 100]", key="scale", value=scale, limit="[0.1, 100]")
    import inspect

    defaults = {k: p.default for k, p in inspect.signature(inclined_fall_pipe).parameters.items()}
    unknown = set(lab) - set(defaults)
    if unknown:
        raise SceneError(f"field_fall_pipe: unknown lab arguments {sorted(unknown)}; it takes those of inclined_fall_pipe", key=sorted(unknown)[0])
    args = {**{k: v for k, v in defaults.items() if k in _LENGTH_ARGS + _TIME_ARGS + ("youngs_modulus_pa",)}, **lab}
    root = math.sqrt(scale)
    for k in _LENGTH_ARGS:
        args[k] = args[k] * scale
    for k in _TIME_ARGS:
        args[k] = args[k] * root
    args["youngs_modulus_pa"] = args["youngs_modulus_pa"] * scale
    if args.get("production_kg_s") is not None:
        args["production_kg_s"] = args["production_kg_s"] * scale**2.5
    if args.get("top_inflow_m_s"):
        args["top_inflow_m_s"] = args["top_inflow_m_s"] * root
    if args.get("opening_along_m") is not None:
        args["opening_along_m"] = [z * scale for z in args["opening_along_m"]]
    if args.get("sizes_m") is not None:
        args["sizes_m"] = [d * scale for d in args["sizes_m"]]
    if args.get("diameter") is not None:
        args["diameter"] = {k: (v * scale if k.endswith("_m") else v) for k, v in args["diameter"].items()}
    sc = inclined_fall_pipe(**args).to_dict()
    sc["output"]["every_s"] = sc["output"]["every_s"] * root
    # the impact speed that sets the DEM sub-step (a floor, 1 m/s by default) is a speed too
    sc["dem"]["impact_velocity_m_s"] = sc["dem"].get("impact_velocity_m_s", 1.0) * root
    # the feeder's zone below the closed top is given in metres by the lab preset (0.02-0.3 m): scaled too
    top = args["pipe_length_m"]
    for ins in sc["insertion"]:
        ins["region"]["start_m"] = [0.0, 0.0, top - 0.3 * scale]
        ins["region"]["end_m"] = [0.0, 0.0, top - 0.02 * scale]
    sc["name"] = f"{sc['name']}_field_x{scale:g}"
    sc["description"] = f"{sc['description']}; the lab pipe scaled {scale:g}x by Froude similarity"
    return Scene(sc)


__all__ += ["field_fall_pipe"]
