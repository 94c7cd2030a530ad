"""Analysis of inclined-fall-pipe runs (thesis section 5.5.2, chapter 6).

All functions work on particle snapshots as written by
:class:`ifprs.ParquetWriter` (one table with ``time_s`` and ``step``
columns, see :func:`ifprs.read_series`) or on a list of tables, and on the
pipe and rocks of the run's own scene: ``PipeGeometry.of(scene)`` reads the
pipe wall (axis along +z from its mouth, as :func:`ifprs.scenes.inclined_fall_pipe`
builds it), the lower side from gravity's cross component, and the rocks'
density and nominal diameter; a scene without such a pipe is refused with a
``SceneError``, never measured as if it were the thesis's pipe.

Measurements of the thesis:

- particles in the **test section** (the lower 1.44 m of the pipe, the lab's
  pipe length): :func:`in_test_section`;
- the **start-up** and **end** phases, detected from N(t) and the mean speed
  (:func:`detect_phases`; thesis figure 5.15): the end phase starts when N(t)
  starts to drop (no more particles arrive from the holding half), the
  start-up ends at the first time the mean speed reaches the mean speed at
  the start of the end phase;
- in the steady window, the **mean speed** and the **production**
  ``N avg|u| m_p / L`` (thesis 5.5.2): :func:`steady_state`;
- **speed bands** min/q1/median/q3/max over time (figure 6.33): :func:`speed_bands`.

What the thesis could only describe by eye:

- **clusters**: particles in the test section sorted along the pipe axis;
  two consecutive particles belong to the same cluster when the axial gap
  between their centres is below ``link * d_p`` (default ``link = 1.5``:
  centres within one and a half diameters, i.e. surfaces within half a
  diameter along the pipe); :func:`clusters` returns each cluster's particle
  count, length, mean axial speed and the gaps between clusters;
- a **flow-class indicator** after the thesis's classes A-E (table 6.1):
  :func:`classify`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Optional, Sequence, Union

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from .errors import SceneError
from .scene import diameter_range
from .writers import read_series

TEST_SECTION_M = 1.44


@dataclass(frozen=True)
class PipeGeometry:
    """The pipe of a run and its rocks: build it from the run's scene with
    :meth:`PipeGeometry.of` (or :meth:`PipeGeometry.thesis` for the lab pipe of
    the thesis, e.g. for synthetic snapshots)."""

    radius_m: float
    mouth_z_m: float
    #: The measured part: the lower ``test_length_m`` of the pipe above the mouth.
    test_length_m: float
    #: Unit vector (x, y) pointing to the pipe's lower side.
    lower_side: tuple
    rock_density_kg_m3: float
    #: Nominal rock diameter (the middle of the scene's size range) [m].
    rock_diameter_m: float
    #: An elliptic pipe's semi-axes (along ``major_axis``, across it) [m]; None for a
    #: circular pipe. ``radius_m`` is then the radius of the circle of the same area.
    semi_axes_m: Optional[tuple] = None
    #: Unit vector (x, y) of an elliptic pipe's first semi-axis.
    major_axis: tuple = (1.0, 0.0)

    def wall_distance(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Distance [m] of cross-section points from the pipe wall, positive inside
        (``radius - hypot(x, y)`` for a circular pipe)."""
        if self.semi_axes_m is None:
            return self.radius_m - np.hypot(x, y)
        ux, uy = self.major_axis
        return -ellipse_signed_distance(self.semi_axes_m[0], self.semi_axes_m[1], x * ux + y * uy, -x * uy + y * ux)

    def inside(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Mask of cross-section points inside the pipe (on the wall included)."""
        if self.semi_axes_m is None:
            return np.hypot(x, y) <= self.radius_m
        a, b = self.semi_axes_m
        ux, uy = self.major_axis
        return ((x * ux + y * uy) / a) ** 2 + ((-x * uy + y * ux) / b) ** 2 <= 1.0

    @classmethod
    def of(cls, scene: Any, test_length_m: Optional[float] = None) -> "PipeGeometry":
        """The pipe of ``scene`` (a ``pipe`` wall whose axis runs along +z from its
        start, the mouth), its lower side (gravity's cross component) and its rocks
        (the material of the first particle group, else of the first insertion; the
        nominal size the middle of all groups' size range). The test section is the lower ``test_length_m`` of the pipe
        (default: the lab's 1.44 m, thesis 5.5.2, or the whole pipe if shorter).
        Raises ``SceneError`` for a scene without such a pipe or without rocks."""
        walls = (scene["dem"] or {}).get("walls", [])
        pipe = next((w for w in walls if _is_axial_pipe(w)), None)
        if pipe is None:
            raise SceneError(
                f"scene {scene['name']!r} has no pipe wall along +z (dem.walls[] with shape = \"pipe\", start_m and end_m on the z axis): "
                "the pipe analysis measures such a pipe and assumes no other",
                key="dem.walls",
            )
        groups = list(scene["particles"] or []) + list(scene["insertion"] or [])
        if not groups:
            raise SceneError(f"scene {scene['name']!r} has no particles or insertion: no rocks to measure", key="particles")
        mats = {m["name"]: m for m in scene["materials"]}
        lo, hi = _size_range(groups)
        s, e = pipe["start_m"], pipe["end_m"]
        g = scene["gravity_m_s2"]
        cross = math.hypot(g[0], g[1])
        length = e[2] - s[2]
        section: dict = {"radius_m": float(pipe["radius_m"])} if pipe["shape"] == "pipe" else {}
        if pipe["shape"] == "elliptic_pipe":
            a, b = (float(v) for v in pipe["semi_axes_m"])
            mx, my = pipe["major_axis"][0], pipe["major_axis"][1]  # its part across the z axis
            n = math.hypot(mx, my)
            section = {"radius_m": math.sqrt(a * b), "semi_axes_m": (a, b), "major_axis": (mx / n, my / n)}
        return cls(
            **section,
            mouth_z_m=float(s[2]),
            test_length_m=float(min(TEST_SECTION_M, length) if test_length_m is None else test_length_m),
            lower_side=(g[0] / cross, g[1] / cross) if cross > 0 else (-1.0, 0.0),
            rock_density_kg_m3=float(mats[groups[0]["material"]]["density_kg_m3"]),
            rock_diameter_m=float(0.5 * (lo + hi)),
        )

    @classmethod
    def thesis(cls, test_length_m: float = TEST_SECTION_M) -> "PipeGeometry":
        """The lab pipe of the thesis (table 5.6): 120 mm, mouth at z = 0, the lower
        side along -x, 14 mm rocks of 2650 kg/m^3."""
        return cls(0.06, 0.0, test_length_m, (-1.0, 0.0), 2650.0, 0.014)


def ellipse_signed_distance(a: float, b: float, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Signed distance [m] of points (x, y) from the ellipse (x/a)^2 + (y/b)^2 = 1,
    negative inside. Written independently of the engine's (Rust, Newton) one: in the
    first quadrant with the major semi-axis e0 first, the foot of the normal is
    x_i = e_i^2 y_i / (t + e_i^2) with t the root of
    F(t) = sum (e_i y_i / (t + e_i^2))^2 - 1 in [-e1^2 + e1 y1, |(e0 y0, e1 y1)|]
    (Eberly 2013), found by 100 bisections, vectorised over the points; a point on
    the major axis inside the evolute's cusp (|y0| < (e0^2 - e1^2) / e0) has the
    closed form of the paper."""
    swap = b > a
    e0, e1 = (float(b), float(a)) if swap else (float(a), float(b))
    y0, y1 = (np.abs(np.asarray(y, float)), np.abs(np.asarray(x, float))) if swap else (np.abs(np.asarray(x, float)), np.abs(np.asarray(y, float)))
    lo = -(e1 * e1) + e1 * y1
    hi = np.hypot(e0 * y0, e1 * y1)
    with np.errstate(divide="ignore", invalid="ignore"):
        for _ in range(100):
            t = 0.5 * (lo + hi)
            f = (e0 * y0 / (t + e0 * e0)) ** 2 + (e1 * y1 / (t + e1 * e1)) ** 2 - 1.0
            lo, hi = np.where(f > 0, t, lo), np.where(f > 0, hi, t)
        t = 0.5 * (lo + hi)
        q0 = e0 * e0 * y0 / (t + e0 * e0)
        q1 = e1 * e1 * y1 / (t + e1 * e1)
    # on or a rounding error off the major axis inside the cusp, t + e1^2 cancels: the
    # closed form of the axis (x on the evolute's side of the cusp, y from the ellipse)
    cusp = (e1 * y1 < 1e-9 * e1 * e1) & (e0 * y0 < e0 * e0 - e1 * e1)  # never for a circle
    u = np.where(cusp, e0 * y0 / max(e0 * e0 - e1 * e1, np.finfo(float).tiny), 0.0)
    q0 = np.where(cusp, e0 * u, q0)
    q1 = np.where(cusp, e1 * np.sqrt(np.maximum(1.0 - u * u, 0.0)), q1)
    # the centre of a circle: every point of it is nearest
    centre = (y0 == 0.0) & (y1 == 0.0)
    q0, q1 = np.where(centre, 0.0, q0), np.where(centre, e1, q1)
    d = np.hypot(y0 - q0, y1 - q1)
    return np.where((y0 / e0) ** 2 + (y1 / e1) ** 2 <= 1.0, -d, d)


def _is_axial_pipe(w: dict) -> bool:
    if w.get("shape") not in ("pipe", "elliptic_pipe"):
        return False
    s, e = w["start_m"], w["end_m"]
    return s[0] == 0.0 and s[1] == 0.0 and e[0] == 0.0 and e[1] == 0.0 and e[2] > s[2]


def has_pipe(scene: Any) -> bool:
    """True when ``scene`` has the pipe :meth:`PipeGeometry.of` measures."""
    return any(_is_axial_pipe(w) for w in (scene["dem"] or {}).get("walls", []))


def _snapshots(run: Union[pa.Table, Sequence[pa.Table]]) -> list[tuple[float, pa.Table]]:
    if isinstance(run, pa.Table):
        t = run.column("time_s").to_numpy()
        out = []
        for tv in np.unique(t):
            out.append((float(tv), run.filter(pc.equal(run.column("time_s"), tv))))
        return out
    return [(float(s.schema.metadata[b"time_s"]) if s.schema.metadata and b"time_s" in s.schema.metadata else float(s.column("time_s")[0].as_py()), s) for s in run]


def in_test_section(snap: pa.Table, geom: PipeGeometry) -> np.ndarray:
    """Mask of particles inside the pipe within the test section (the lower ``test_length_m``)."""
    x, y, z = (snap.column(c).to_numpy() for c in "xyz")
    return (z >= geom.mouth_z_m) & (z <= geom.mouth_z_m + geom.test_length_m) & geom.inside(x, y)


def in_pipe(snap: pa.Table, geom: PipeGeometry) -> np.ndarray:
    """Mask of particles inside the pipe: above the mouth and within the radius."""
    x, y, z = (snap.column(c).to_numpy() for c in "xyz")
    return (z > geom.mouth_z_m) & geom.inside(x, y)


def speed(snap: pa.Table) -> np.ndarray:
    """Velocity magnitude |u_p| of every particle [m/s]."""
    u, v, w = (snap.column(c).to_numpy() for c in "uvw")
    return np.sqrt(u * u + v * v + w * w)


@dataclass
class Series:
    """Time series of the test section."""

    t: np.ndarray
    n: np.ndarray
    mean_speed: np.ndarray
    bands: np.ndarray  # (len(t), 5): min, q1, median, q3, max of |u|


def time_series(run, geom: PipeGeometry) -> Series:
    """N(t), mean speed and speed bands of the particles in the test section."""
    ts, ns, ms, bands = [], [], [], []
    for t, snap in _snapshots(run):
        m = in_test_section(snap, geom)
        s = speed(snap)[m]
        ts.append(t)
        ns.append(int(m.sum()))
        ms.append(float(s.mean()) if len(s) else math.nan)
        bands.append(np.quantile(s, [0, 0.25, 0.5, 0.75, 1.0]) if len(s) else [math.nan] * 5)
    order = np.argsort(ts)
    return Series(np.array(ts)[order], np.array(ns)[order], np.array(ms)[order], np.array(bands)[order])


def _smooth(x: np.ndarray, k: int) -> np.ndarray:
    if k <= 1 or len(x) < k:
        return x.astype(float)
    pad = k // 2
    xp = np.pad(x.astype(float), pad, mode="edge")
    return np.array([np.median(xp[i : i + k]) for i in range(len(x))])


def detect_phases(s: Series, drop: float = 0.95, window_s: float = 0.1, fed: bool = False) -> tuple[Optional[float], Optional[float]]:
    """(end of start-up, start of end phase) [s], or None where not found.

    All rocks placed at t = 0 (the thesis's start): the end phase starts at
    the last time the (median-smoothed) N(t) is at least ``drop`` times its
    maximum; the start-up ends at the first time the mean speed reaches 98%
    of the mean speed at the start of the end phase.

    Production-fed (``fed``): the pipe fills from the top; the front arrives
    as a dense head (N(t) of the test section overshoots) that leaves the
    mouth in one burst, after which N(t) fluctuates about a plateau until the
    end of the run. The start-up ends half a smoothing window after the
    smoothed N(t) last left the band of +-20 % about its median over the last
    quarter of the run (the plateau), and not before the smoothed mean speed
    has reached 98 % of its median there; the window runs to the end of the
    run. None when that happens only in the last quarter, or when N(t) drifts
    by more than 20 % of the plateau across the window (a linear fit): the
    run is too short to be steady.
    """
    if len(s.t) < 3:
        return None, None
    dt = float(np.median(np.diff(s.t)))
    k = max(1, int(round(window_s / dt)) | 1)
    n = _smooth(s.n, k)
    if n.max() <= 0:
        return None, None
    if fed:
        tail = s.t >= s.t[0] + 0.75 * (s.t[-1] - s.t[0])
        v = _smooth(np.nan_to_num(s.mean_speed), k)
        plateau = np.median(n[tail])
        outside = np.nonzero(np.abs(n - plateau) > 0.2 * plateau)[0]
        i_n = int(outside[-1]) + 1 + k // 2 if len(outside) else 0
        v_ok = np.nonzero(v >= 0.98 * np.median(v[tail]))[0]
        if plateau <= 0 or i_n >= len(s.t) or len(v_ok) == 0:
            return None, float(s.t[-1])
        t_start = float(max(s.t[i_n], s.t[v_ok[0]]))
        if t_start >= float(s.t[tail][0]):
            return None, float(s.t[-1])
        # a plateau has no trend: N(t) still filling (or draining) across the window is no steady state
        w = s.t >= t_start
        slope = np.polyfit(s.t[w], s.n[w].astype(float), 1)[0]
        if abs(slope) * (s.t[-1] - t_start) > 0.2 * plateau:
            return None, float(s.t[-1])
        return t_start, float(s.t[-1])
    above = np.nonzero(n >= drop * n.max())[0]
    i_end = int(above[-1])
    t_end = float(s.t[i_end])
    v = _smooth(np.nan_to_num(s.mean_speed), k)
    target = 0.98 * v[i_end]
    reach = np.nonzero(v[: i_end + 1] >= target)[0]
    if len(reach) == 0:
        return None, t_end
    t_start = float(s.t[reach[0]])
    return t_start, t_end


@dataclass
class SteadyState:
    """Mean speed and production in the steady window."""

    t_start_s: Optional[float]
    t_end_s: Optional[float]
    mean_speed_m_s: float
    n_mean: float
    production_kg_s: float


def steady_state(
    run,
    geom: PipeGeometry,
    series: Optional[Series] = None,
    fed: bool = False,
    d_p: Optional[float] = None,
    rho_p: Optional[float] = None,
    window_s: float = 0.1,
) -> SteadyState:
    """Mean speed and production = N avg|u| m_p / L over the steady window (thesis 5.5.2);
    ``fed`` for a production-fed run and ``window_s`` its smoothing (:func:`detect_phases`).
    The rock mass is that of ``d_p`` and ``rho_p`` (default: the geometry's rocks)."""
    d_p = geom.rock_diameter_m if d_p is None else d_p
    rho_p = geom.rock_density_kg_m3 if rho_p is None else rho_p
    s = series or time_series(run, geom)
    t0, t1 = detect_phases(s, fed=fed, window_s=window_s)
    if t0 is None or t1 is None or t1 <= t0:
        return SteadyState(t0, t1, math.nan, math.nan, math.nan)
    sel = (s.t >= t0) & (s.t <= t1)
    m_p = rho_p * math.pi / 6 * d_p**3
    n = s.n[sel].astype(float)
    v = s.mean_speed[sel]
    prod = float(np.mean(n * v) * m_p / geom.test_length_m)
    return SteadyState(t0, t1, float(np.nanmean(v)), float(n.mean()), prod)


def speed_bands(run, geom: PipeGeometry) -> Series:
    """Alias of :func:`time_series` (its ``bands`` are min, q1, median, q3, max)."""
    return time_series(run, geom)


@dataclass
class Cluster:
    """A connected group of particles along the pipe."""

    n: int
    z_min_m: float
    z_max_m: float
    length_m: float
    speed_m_s: float  # mean axial speed (positive down the pipe)
    ids: np.ndarray = field(repr=False)


def clusters(snap: pa.Table, geom: PipeGeometry, link: float = 1.5) -> list[Cluster]:
    """Clusters of the test-section particles along the pipe axis (see module doc)."""
    m = in_test_section(snap, geom)
    z = snap.column("z").to_numpy()[m]
    w = snap.column("w").to_numpy()[m]
    d = snap.column("diameter").to_numpy()[m]
    ids = snap.column("id").to_numpy()[m]
    if len(z) == 0:
        return []
    o = np.argsort(z)
    z, w, d, ids = z[o], w[o], d[o], ids[o]
    gaps = np.diff(z)
    breaks = np.nonzero(gaps >= link * 0.5 * (d[1:] + d[:-1]))[0]
    starts = np.concatenate([[0], breaks + 1])
    ends = np.concatenate([breaks + 1, [len(z)]])
    out = []
    for a, b in zip(starts, ends):
        out.append(Cluster(int(b - a), float(z[a]), float(z[b - 1]), float(z[b - 1] - z[a] + 0.5 * (d[a] + d[b - 1])), float(-np.mean(w[a:b])), ids[a:b]))
    return out


@dataclass
class ClusterStats:
    """Cluster statistics of one snapshot."""

    time_s: float
    n_clusters: int  # groups of at least `min_size` particles
    n_singles: int
    mean_size: float
    max_size: int
    mean_length_m: float
    mean_gap_m: float
    dispersion_index: float  # var/mean of counts in axial bins; 1 = random, <1 even, >1 clustered


def _dispersion(z: np.ndarray, lo: float, hi: float, bins: int) -> float:
    """Index of dispersion var/mean of the counts of `z` in `bins` equal bins over [lo, hi]."""
    counts, _ = np.histogram(z, bins=bins, range=(lo, hi))
    return float(counts.var() / counts.mean()) if counts.mean() > 0 else math.nan


def cluster_stats(snap: pa.Table, geom: PipeGeometry, time_s: float = math.nan, link: float = 1.5, min_size: int = 3, bin_d: float = 5.0) -> ClusterStats:
    """Counts, sizes, lengths and gaps of clusters, and the index of dispersion of the axial density."""
    cl = clusters(snap, geom, link)
    big = [c for c in cl if c.n >= min_size]
    singles = sum(1 for c in cl if c.n == 1)
    gaps = [b.z_min_m - a.z_max_m for a, b in zip(big, big[1:])]
    m = in_test_section(snap, geom)
    z = snap.column("z").to_numpy()[m]
    d = float(np.median(snap.column("diameter").to_numpy())) if snap.num_rows else geom.rock_diameter_m
    nb = max(1, int(geom.test_length_m / (bin_d * d)))
    disp = _dispersion(z, geom.mouth_z_m, geom.mouth_z_m + geom.test_length_m, nb)
    return ClusterStats(
        time_s,
        len(big),
        singles,
        float(np.mean([c.n for c in big])) if big else 0.0,
        max((c.n for c in cl), default=0),
        float(np.mean([c.length_m for c in big])) if big else 0.0,
        float(np.mean(gaps)) if gaps else math.nan,
        disp,
    )


def occupied_dispersion_index(snap: pa.Table, geom: PipeGeometry, bin_d: float = 5.0, quantiles: tuple = (0.05, 0.95)) -> float:
    """Index of dispersion (var/mean) of the axial particle counts in bins of ``bin_d``
    diameters over the *occupied* extent of the pipe (the 5-95 % quantiles of the axial
    positions of the particles inside the pipe, whole length), so that the pipe emptying
    from the top or the front leaving the mouth does not read as clustering.
    1 = Poisson (random), < 1 even (a lattice), > 1 clustered. NaN below 20 particles."""
    occ = occupied_axial_counts(snap, geom, bin_d, quantiles)
    if occ is None:
        return math.nan
    counts, _ = occ
    return float(counts.var() / counts.mean()) if counts.mean() > 0 else math.nan


def occupied_axial_counts(snap: pa.Table, geom: PipeGeometry, bin_d: float = 5.0, quantiles: tuple = (0.05, 0.95)) -> Optional[tuple]:
    """The axial counts behind :func:`occupied_dispersion_index`: ``(counts, edges)`` of
    the rocks inside the pipe in bins of ``bin_d`` diameters over the occupied extent (the
    ``quantiles`` of their axial positions; ``edges[0]`` the layer's front, ``edges[-1]``
    its tail) [-, m]; None below 20 particles."""
    x, y, z = (snap.column(c).to_numpy() for c in "xyz")
    m = (geom.wall_distance(x, y) > 0) & (z > geom.mouth_z_m)
    z = z[m]
    if len(z) < 20:
        return None
    d = float(np.median(snap.column("diameter").to_numpy()[m]))
    lo, hi = np.quantile(z, list(quantiles))
    return np.histogram(z, bins=max(2, int((hi - lo) / (bin_d * d))), range=(lo, hi))


def cluster_series(run, geom: PipeGeometry, **kw) -> list[ClusterStats]:
    """:func:`cluster_stats` for every snapshot of a run."""
    return [cluster_stats(s, geom, t, **kw) for t, s in _snapshots(run)]


@dataclass
class Outflow:
    """Mass leaving the pipe through its mouth between consecutive snapshots."""

    t: np.ndarray  # interval midpoints [s]
    rate_kg_s: np.ndarray  # mass out per interval over its length [kg/s]
    cumulative_kg: np.ndarray  # mass out since the first snapshot, at the interval ends [kg]

    def mean_rate(self, t_window: Optional[tuple] = None) -> float:
        """Mean outflow [kg/s] over the intervals inside ``t_window`` (all intervals if None)."""
        if len(self.t) == 0:
            return math.nan
        sel = np.ones(len(self.t), bool) if t_window is None else (self.t >= t_window[0]) & (self.t <= t_window[1])
        if not sel.any():
            return math.nan
        return float(np.mean(self.rate_kg_s[sel]))


def mouth_outflow(run, geom: PipeGeometry, rho_p: Optional[float] = None) -> Outflow:
    """The production measured where the lab measures it, at the mouth.

    A particle leaves the pipe through its mouth between two snapshots when it
    is inside the pipe (above the mouth, within the radius) in the first and,
    in the second, below the mouth, or removed from near the mouth (its last
    position no farther above the mouth than the fastest particle of the first
    snapshot travels in the interval, plus a diameter); one that re-enters
    counts back. A particle that leaves elsewhere (through an opening in the
    wall, removed there) is not production. Its mass is ``rho_p pi d^3 / 6``
    from its ``diameter`` column. Snapshots must be close enough that no
    particle enters and leaves the pipe in between (at 1 m/s and 0.05 s, 5 cm).
    This is independent of the thesis's ``N avg|u| m_p / L``
    (:func:`steady_state`), which equals it in a steady state of uniform speed."""
    rho_p = geom.rock_density_kg_m3 if rho_p is None else rho_p
    snaps = sorted(_snapshots(run), key=lambda ts: ts[0])

    def inside(snap: pa.Table) -> dict:
        m = in_pipe(snap, geom)
        ids = snap.column("id").to_numpy()[m]
        d = snap.column("diameter").to_numpy()[m]
        z = snap.column("z").to_numpy()[m]
        return dict(zip(ids.tolist(), zip((rho_p * math.pi / 6 * d**3).tolist(), z.tolist())))

    ts, rates, cum = [], [], []
    total = 0.0
    prev_t, prev, prev_reach = -math.inf, None, 0.0
    seen: set = set()  # ids that have been inside: one of them found inside again re-entered
    for t, snap in snaps:
        now = inside(snap)
        z_all = dict(zip(snap.column("id").to_numpy().tolist(), snap.column("z").to_numpy().tolist()))
        if prev is not None and t > prev_t:
            reach = prev_reach * (t - prev_t) + geom.rock_diameter_m

            def through_mouth(i: int, z_prev: float) -> bool:
                if i in z_all:  # still there, outside the pipe: below the mouth, or out through the wall
                    return z_all[i] <= geom.mouth_z_m
                return z_prev - geom.mouth_z_m <= reach  # removed: from near the mouth

            left = sum(m for i, (m, z) in prev.items() if i not in now and through_mouth(i, z))
            back = sum(m for i, (m, _) in now.items() if i not in prev and i in seen)
            total += left - back
            ts.append(0.5 * (prev_t + t))
            rates.append((left - back) / (t - prev_t))
            cum.append(total)
        seen |= set(now)
        prev_t, prev = t, now
        prev_reach = float(speed(snap).max()) if snap.num_rows else 0.0
    return Outflow(np.array(ts), np.array(rates), np.array(cum))


@dataclass
class Bursts:
    """The rocks leaving the mouth in bursts: a burst is a run of consecutive snapshot
    intervals whose outflow is above the mean outflow of the window; its mass is what left
    the mouth during it."""

    n_bursts: int
    mean_mass_kg: float  # mean mass of a burst [kg] (NaN without one)
    max_mass_kg: float  # largest burst [kg] (NaN without one)
    #: coefficient of variation of the outflow per interval (std / mean; 0 for a steady stream)
    outflow_cv: float


def mouth_bursts(outflow: Outflow, t_window: Optional[tuple] = None) -> Bursts:
    """The bursts at the mouth (:class:`Bursts`) among the intervals of ``outflow`` inside
    ``t_window`` (all intervals if None). A steady stream of rocks has no interval above its
    mean for long: its bursts are many and small, and ``outflow_cv`` is small; clusters
    leave as few large bursts between intervals with nothing, and ``outflow_cv`` is large."""
    sel = np.ones(len(outflow.t), bool) if t_window is None else (outflow.t >= t_window[0]) & (outflow.t <= t_window[1])
    rate = outflow.rate_kg_s[sel]
    t = outflow.t[sel]
    if rate.size < 2:
        return Bursts(0, math.nan, math.nan, math.nan)
    dt = np.diff(t)
    width = np.full(rate.size, float(np.median(dt)))  # the snapshot interval each rate covers
    mean = float(rate.mean())
    cv = float(rate.std() / mean) if mean > 0 else math.nan
    masses, cur = [], 0.0
    for r, w in zip(rate, width):
        if r > mean:
            cur += r * w
        elif cur > 0.0:
            masses.append(cur)
            cur = 0.0
    if cur > 0.0:
        masses.append(cur)
    if not masses:
        return Bursts(0, math.nan, math.nan, cv)
    return Bursts(len(masses), float(np.mean(masses)), float(np.max(masses)), cv)


def slip_velocity(run, geom: PipeGeometry, t_window: Optional[tuple] = None) -> float:
    """Mean axial slip [m/s] of the rocks in the test section: ``w_f - w`` (the fluid's
    velocity at the rock, sampled by the coupling, minus the rock's, along the pipe's +z
    axis), positive when the rocks fall faster than the water around them, averaged over
    the rocks of every snapshot inside ``t_window`` (all snapshots if None). NaN when the
    snapshots carry no fluid velocity (a DEM-only run) or no rock is in the test section."""
    total, count = 0.0, 0
    for t, snap in _snapshots(run):
        if t_window is not None and not (t_window[0] <= t <= t_window[1]):
            continue
        if "w_f" not in snap.column_names:
            return math.nan
        m = in_test_section(snap, geom)
        if m.any():
            total += float((snap.column("w_f").to_numpy()[m] - snap.column("w").to_numpy()[m]).sum())
            count += int(m.sum())
    return total / count if count else math.nan


def speed_by_size(
    run, geom: PipeGeometry, t_window: Optional[tuple] = None, max_classes: int = 6, edges_m: Optional[Sequence[float]] = None
) -> list[tuple[float, float, float, int]]:
    """Mean speed per size class of the test section's rocks over the snapshots inside
    ``t_window`` (all if None): ``(class's lower d, upper d, mean speed [m/s], rock-snapshots)``
    per class, smallest class first. Up to ``max_classes`` distinct diameters are a class
    each (rocks of a few sizes, lower = upper); more (a continuous gradation) fall into the
    bins between ``edges_m`` (so that runs of the same scene share their classes), or without
    edges into four classes of equal counts."""
    d_all, v_all = [], []
    for t, snap in _snapshots(run):
        if t_window is not None and not (t_window[0] <= t <= t_window[1]):
            continue
        m = in_test_section(snap, geom)
        d_all.append(snap.column("diameter").to_numpy()[m])
        v_all.append(speed(snap)[m])
    if not d_all or sum(len(d) for d in d_all) == 0:
        return []
    d, v = np.concatenate(d_all), np.concatenate(v_all)
    sizes = np.unique(np.round(d, 9))
    if len(sizes) <= max_classes:
        keys = np.round(d, 9)
        return [(float(x), float(x), float(v[keys == x].mean()), int((keys == x).sum())) for x in sizes]
    if edges_m is not None:
        e = np.asarray(edges_m, float)
        k = np.clip(np.searchsorted(e, d, side="right") - 1, 0, len(e) - 2)
        return [(float(e[j]), float(e[j + 1]), float(v[k == j].mean()), int((k == j).sum())) for j in range(len(e) - 1) if (k == j).any()]
    order = np.argsort(d, kind="stable")
    out = []
    for part in np.array_split(order, 4):
        out.append((float(d[part].min()), float(d[part].max()), float(v[part].mean()), int(len(part))))
    return out


@dataclass
class FlowClass:
    """The thesis's classes (table 6.1) as measured quantities."""

    classes: str  # e.g. "A,C"
    off_wall_fraction: float  # particles more than one diameter off the wall
    lower_side_fraction: float  # particles in the lower half of the cross-section
    lateral_std_m: float  # standard deviation of the cross-section position across the lower side
    dispersion_index: float


def lateral_spread(snap: pa.Table, geom: PipeGeometry) -> tuple[float, float, float]:
    """(off-wall fraction, lower-side fraction, lateral standard deviation [m]) of the test section."""
    m = in_test_section(snap, geom)
    x, y = snap.column("x").to_numpy()[m], snap.column("y").to_numpy()[m]
    d = snap.column("diameter").to_numpy()[m]
    if len(x) == 0:
        return math.nan, math.nan, math.nan
    wall_gap = geom.wall_distance(x, y) - 0.5 * d
    lx, ly = geom.lower_side
    along = x * lx + y * ly
    across = -x * ly + y * lx
    return float(np.mean(wall_gap > d)), float(np.mean(along > 0)), float(np.std(across))


@dataclass
class LateralSpread:
    """Spread of the test-section particles over the pipe's cross-section, per
    snapshot and averaged (equal weight per snapshot) over a time window.

    The cross-section coordinates are ``along`` (towards the pipe's lower side,
    :attr:`PipeGeometry.lower_side`), ``across`` (perpendicular to it) and the
    radius ``r = hypot(x, y)``. Standard deviations are population standard
    deviations over the particles of one snapshot (NaN when it has none); the
    off-wall fraction counts particles whose surface is more than one own
    diameter from the pipe wall (``R - r - d/2 > d``; for an elliptic pipe the
    distance to the ellipse in place of ``R - r``).
    """

    time_s: np.ndarray
    count: np.ndarray
    radial_std_m: np.ndarray
    along_std_m: np.ndarray
    across_std_m: np.ndarray
    off_wall_fraction: np.ndarray
    window: Optional[tuple]  # (t0, t1) of the averages, None when all snapshots were used
    mean_radial_std_m: float
    mean_along_std_m: float
    mean_across_std_m: float
    mean_off_wall_fraction: float


def lateral_spread_series(run, geom: PipeGeometry, t_window: Optional[tuple] = None) -> LateralSpread:
    """Lateral spread across the pipe section for every snapshot of a run
    (:class:`LateralSpread`), averaged over ``t_window`` or, when it is None,
    over the steady window of :func:`detect_phases` (all snapshots when no
    steady window is found). The measure of the "chaoticness" the thesis
    misses at 75 and 90 degrees (section 7.1.2)."""
    snaps = _snapshots(run)
    rows = []
    lx, ly = geom.lower_side
    for t, s in snaps:
        m = in_test_section(s, geom)
        x, y = s.column("x").to_numpy()[m], s.column("y").to_numpy()[m]
        d = s.column("diameter").to_numpy()[m]
        if len(x) == 0:
            rows.append((t, 0, math.nan, math.nan, math.nan, math.nan))
            continue
        r = np.hypot(x, y)
        along = x * lx + y * ly
        across = -x * ly + y * lx
        off = float(np.mean(geom.wall_distance(x, y) - 0.5 * d > d))
        rows.append((t, len(x), float(np.std(r)), float(np.std(along)), float(np.std(across)), off))
    a = np.array(rows, dtype=float).reshape(-1, 6)
    window = t_window
    if window is None and len(snaps) > 1:
        t0, t1 = detect_phases(time_series(run, geom))
        if t0 is not None and t1 is not None and t1 > t0:
            window = (t0, t1)
    sel = np.ones(len(a), bool) if window is None else (a[:, 0] >= window[0]) & (a[:, 0] <= window[1])
    if not sel.any():
        sel = np.ones(len(a), bool)

    def mean(k: int) -> float:
        v = a[sel, k]
        v = v[np.isfinite(v)]
        return float(np.mean(v)) if len(v) else math.nan

    return LateralSpread(
        a[:, 0], a[:, 1].astype(int), a[:, 2], a[:, 3], a[:, 4], a[:, 5], window, mean(2), mean(3), mean(4), mean(5)
    )


def classify(run, geom: PipeGeometry, t_window: Optional[tuple] = None) -> FlowClass:
    """Flow classes after thesis table 6.1, from averages over the snapshots in ``t_window``:

    - **E** total chaos / vertical pipe: no preferred side (lower-side fraction below 0.65) and
      more than half of the particles more than one diameter off the wall;
    - **D** some chaos: more than 15% of the particles more than one diameter off the wall;
    - **B** two-layer flow with particles in suspension: 5-15% off the wall;
    - **A** two-layer flow: at most 5% off the wall;
    - **C** rock clusters (added to A, B or D): index of dispersion of the axial particle
      density above 2 (random placement gives about 1, an even lattice well below 1).

    The thresholds are this engine's documented reading of the thesis's visual classes,
    not values from the thesis.
    """
    snaps = _snapshots(run)
    if t_window is not None:
        snaps = [(t, s) for t, s in snaps if t_window[0] <= t <= t_window[1]] or snaps
    vals = np.array([lateral_spread(s, geom) for _, s in snaps])
    disp = np.array([cluster_stats(s, geom, t).dispersion_index for t, s in snaps])
    off, lower, lat = (float(np.nanmean(vals[:, k])) for k in range(3))
    di = float(np.nanmean(disp))
    if lower < 0.65 and off > 0.5:
        base = "E"
    elif off > 0.15:
        base = "D"
    elif off > 0.05:
        base = "B"
    else:
        base = "A"
    classes = base + (",C" if di > 2.0 and base != "E" else "")
    return FlowClass(classes, off, lower, lat, di)


__all__ = [
    "PipeGeometry",
    "has_pipe",
    "pipe_summary",
    "in_test_section",
    "in_pipe",
    "speed",
    "time_series",
    "detect_phases",
    "steady_state",
    "speed_bands",
    "clusters",
    "cluster_stats",
    "cluster_series",
    "lateral_spread",
    "lateral_spread_series",
    "LateralSpread",
    "classify",
    "mouth_outflow",
    "Outflow",
    "mouth_bursts",
    "Bursts",
    "slip_velocity",
    "speed_by_size",
    "Series",
    "SteadyState",
    "Cluster",
    "ClusterStats",
    "FlowClass",
]


def _size_range(groups: Sequence[Any]) -> tuple[float, float]:
    """The size range [m] of rock groups together (one group: its own; several: the smallest
    to the largest diameter any of them draws)."""
    ranges = [diameter_range(g["diameter"]) for g in groups]
    return min(r[0] for r in ranges), max(r[1] for r in ranges)


def _size_edges(scene) -> list[float]:
    """Four equal bins over the size range of all the scene's rock groups (the classes of
    :func:`speed_by_size` for a continuous gradation)."""
    lo, hi = _size_range(list(scene["particles"] or []) + list(scene["insertion"] or []))
    return np.linspace(lo, hi, 5).tolist() if hi > lo else [lo, lo]


def pipe_summary(scene, run_dir, test_length_m: Optional[float] = None, window_s: float = 0.1) -> dict:
    """The measurements of one inclined-fall-pipe run (thesis 5.5.2 and the
    cluster statistics): steady window, mean speed, production, particles in
    the test section, flow classes, lateral spread, clusters. ``run_dir`` is
    the Parquet directory of the run. In the steady window also: the rocks' mean axial slip
    against the water at them (:func:`slip_velocity`) and the bursts at the mouth
    (:func:`mouth_bursts`). ``test_length_m``: the test section (default: the lab's, see
    :meth:`PipeGeometry.of`); ``window_s``: the steady window's smoothing (:func:`detect_phases`;
    a pipe scaled from the lab's by Froude similarity scales it by the square root of the scale)."""

    geom = PipeGeometry.of(scene, test_length_m)
    run = read_series(run_dir)
    # the mean particle mass of the run as an equivalent diameter (polydisperse scenes too)
    d = run.column("diameter").to_numpy()
    d_p = float(np.mean(d**3) ** (1.0 / 3.0)) if d.size else math.nan
    series = time_series(run, geom)
    # a scene that inserts rocks during the run is production-fed
    fed = "insertion" in scene and bool(scene["insertion"])
    ss = steady_state(run, geom, series=series, fed=fed, d_p=d_p, window_s=window_s)
    window = (ss.t_start_s, ss.t_end_s) if ss.t_start_s is not None and ss.t_end_s is not None and ss.t_end_s > ss.t_start_s else None
    fc = classify(run, geom=geom, t_window=window)
    mouth = mouth_outflow(run, geom)
    outflow = mouth.mean_rate(window) if window is not None else math.nan
    cl = cluster_series(run, geom=geom)
    sel = [c for c in cl if window is None or window[0] <= c.time_s <= window[1]] or cl
    bursts = mouth_bursts(mouth, window) if window is not None else Bursts(0, math.nan, math.nan, math.nan)
    mean = lambda xs: float(sum(xs) / len(xs)) if xs else math.nan  # noqa: E731
    return {
        "t_steady_start_s": ss.t_start_s if ss.t_start_s is not None else math.nan,
        "t_steady_end_s": ss.t_end_s if ss.t_end_s is not None else math.nan,
        "mean_speed_m_s": ss.mean_speed_m_s,
        "production_kg_s": ss.production_kg_s,
        "outflow_kg_s": outflow,
        "n_test_section": ss.n_mean,
        "flow_class": fc.classes,
        "off_wall_fraction": fc.off_wall_fraction,
        "lateral_std_m": fc.lateral_std_m,
        "dispersion_index": fc.dispersion_index,
        "clusters": mean([c.n_clusters for c in sel]),
        "cluster_size": mean([c.mean_size for c in sel]),
        "cluster_length_m": mean([c.mean_length_m for c in sel]),
        "cluster_gap_m": mean([c.mean_gap_m for c in sel if not math.isnan(c.mean_gap_m)]),
        "slip_m_s": slip_velocity(run, geom, window) if window is not None else math.nan,
        # per size class: [smallest d, largest d, mean speed, rock-snapshots] (JSON)
        "speed_by_size": json.dumps(speed_by_size(run, geom, window, edges_m=_size_edges(scene))) if window is not None else "[]",
        "bursts": bursts.n_bursts,
        "burst_mass_kg": bursts.mean_mass_kg,
        "burst_max_kg": bursts.max_mass_kg,
        "outflow_cv": bursts.outflow_cv,
    }
