"""The verification cases of the coupled engine (thesis section 5.2)."""

from __future__ import annotations

import math

import numpy as np

from .. import _core, scenes
from ..simulation import Simulation
from . import CaseResult, case, read_csv

WATER_RHO = 998.2
WATER_NU = 1.0035e-6
U_T_REF = 0.735774  # refdata a: d = 10 mm, M = 1


def _reference_history():
    """v(t) from rest of the 10 mm rock, Cd factor 1 (RK4, reference data a)."""
    header, rows = read_csv("velocity_history_d10mm.csv")
    t = np.array([r[0] for r in rows])
    v = np.array([r[1] for r in rows])
    return t, v


def settle(dx: float, gamma: float = 1.0, kernel: str = "gaussian_polynomial", end_s: float = 0.6, width: float = 0.3, dt: float = 1e-3, threads=None):
    """Runs the single-sphere settling scene; returns (t, |w|) sampled every 10 ms."""
    sc = scenes.settling_sphere(d_p=0.01, dx=dx, gamma=gamma, kernel=kernel, end_s=end_s, width_m=width, dt_s=dt)
    sim = Simulation(sc, threads=threads)
    ts, ws = [0.0], [0.0]

    def rec(s):
        ts.append(s.time)
        ws.append(-float(s.particles().column("w").to_numpy()[0]))

    sim.run(until=end_s, progress=False, callbacks=[rec], every=0.01)
    return np.array(ts), np.array(ws)


def settling_metrics(t, w):
    tr, vr = _reference_history()
    ref = np.interp(t, tr, vr)
    hist_err = float(np.max(np.abs(w - ref)) / U_T_REF)
    late = t >= t[-1] - 0.1
    u_term = float(np.mean(w[late]))
    return u_term, (u_term - U_T_REF) / U_T_REF, hist_err


@case("terminal_settling")
def terminal_settling(quick: bool = False) -> CaseResult:
    """Single 10 mm rock settling from rest (thesis table 5.1) against the ODE with the same drag and added mass."""
    dxs = [0.02, 0.01] if quick else [0.02, 0.01, 0.0067, 0.005]
    rows = []
    ok = True
    for dx in dxs:
        t, w = settle(dx)
        u, err, hist = settling_metrics(t, w)
        passed = abs(err) < 0.02
        ok &= passed
        rows.append([dx, 0.01 / dx, u, 100 * err, 100 * hist, passed])
    return CaseResult(
        "terminal_settling",
        "Terminal settling of a 10 mm rock (thesis table 5.1)",
        ["dx [m]", "d_p/dx", "u_t sim [m/s]", "error vs ODE u_t = 0.7358 [%]", "max history deviation [% of u_t]", "within 2%"],
        rows,
        ok,
        "terminal velocity within 2% of the independently integrated ODE (reference_data/velocity_history_d10mm.csv), gamma = 1, dt = 1e-3 s, 0.3 m wide closed box",
        notes=[
            "For contrast (issue 4): DPMFoam, which puts a particle in one cell and samples its own disturbed velocity, "
            "measured +0.9% at dx = 2 d_p, +41% at dx = d_p and a runaway particle at dx = 0.67 d_p on this case.",
        ],
        command="ifprs verify terminal_settling --write-docs",
    )


@case("distance_factor")
def distance_factor(quick: bool = False) -> CaseResult:
    """Distance-factor study (thesis figure 5.10): settling error against gamma d_p / dx at dx = d_p."""
    gammas = [0.5, 0.6] if quick else [0.3, 0.5, 0.6, 0.7, 0.8, 1.0, 3.0]
    rows = []

    threshold = _core.GAMMA_RATIO_THRESHOLD
    ok = True
    for g in gammas:
        t, w = settle(0.01, gamma=g, end_s=0.6)
        u, err, hist = settling_metrics(t, w)
        ratio = g * 0.01 / 0.01
        within = abs(err) < 0.02
        consistent = within == (ratio >= threshold)
        ok &= consistent
        rows.append([g, ratio, u, 100 * err, within, ratio >= threshold])
    return CaseResult(
        "distance_factor",
        "Distance factor gamma at dx = d_p (thesis figure 5.10)",
        ["gamma", "gamma d_p / dx", "u_t sim [m/s]", "error [%]", "within 2%", "above engine threshold"],
        rows,
        ok,
        f"the engine warns (and refuses in strict mode) below gamma d_p / dx = {threshold}; every run above the threshold is within 2% and every run below is not",
        command="ifprs verify distance_factor --write-docs",
    )


# --------------------------------------------------------------------------
# Hindered settling (thesis table 5.5)

HINDERED_V1 = {0.027: 0.691907, 0.1: 0.580428, 0.21: 0.431671, 0.31: 0.316078}  # reference_data/hindered_settling_d10mm.csv, V1


def hindered_scene(phi: float, width: float = 0.2, height: float = 1.2, seed: int = 7):
    d = 0.01
    return {
        "name": f"hindered_phi{phi}",
        "seed": seed,
        "materials": [{"name": "rock", "density_kg_m3": 2650.0, "youngs_modulus_pa": 6e7, "restitution": 0.5, "sliding_friction": 0.3}],
        "particles": [
            {
                "material": "rock",
                "placement": "lattice" if phi > 0.15 else "random",
                "volume_fraction": phi,
                "region": {"shape": "box", "lower_m": [0.0, 0.0, 0.0], "upper_m": [width, width, height]},
                "diameter": {"kind": "constant", "diameter_m": d},
            }
        ],
        "fluid": {
            "density_kg_m3": 998.2,
            "kinematic_viscosity_m2_s": 1.0034e-6,
            "grid": {
                "lower_m": [0.0, 0.0, 0.0],
                "upper_m": [width, width, height],
                "spacing_m": 0.01,
                "boundaries": {"x_lo": "free_slip", "x_hi": "free_slip", "y_lo": "free_slip", "y_hi": "free_slip"},
            },
        },
        "dem": {"collision_resolution_steps": 20, "walls": [{"shape": "box", "lower_m": [0.0, 0.0, 0.0], "upper_m": [width, width, height]}]},
        "coupling": {"gamma": 1.0},
        "time": {"dt_s": 2e-3, "adaptive": True},
    }


def hindered_core_speed(sim: Simulation, until: float, from_s: float = 0.3, every: float = 0.02) -> float:
    """Runs a batch-settling scene to ``until`` [s] and returns its mean settling speed
    [m/s] in the homogeneous core from ``from_s`` on: the middle third between the top
    of the sediment (particles at rest) and the suspension's top interface."""
    speeds = []

    def rec(s):
        if s.time < from_s:
            return
        t = s.particles()
        z = t.column("z").to_numpy()
        w = t.column("w").to_numpy()
        resting = np.abs(w) < 0.05
        z_bed = float(np.quantile(z[resting], 0.9)) if resting.sum() > 10 else 0.0
        z_top = float(np.quantile(z, 0.99))
        lo, hi = z_bed + (z_top - z_bed) / 3, z_top - (z_top - z_bed) / 3
        sel = (z > lo) & (z < hi) & ~resting
        if hi - lo > 0.1 and sel.sum() > 20:
            speeds.append(-float(np.mean(w[sel])))

    sim.run(until=until, progress=False, callbacks=[rec], every=every)
    return float(np.mean(speeds)) if speeds else float("nan")


@case("hindered_settling")
def hindered_settling(quick: bool = False) -> CaseResult:
    """Batch settling of 10 mm rocks at alpha_p = 0.027-0.31 (thesis table 5.5) against Di Felice (same drag law and exponent)."""
    phis = [0.1] if quick else [0.027, 0.1, 0.21, 0.31]
    _, rz = read_csv("hindered_settling_d10mm.csv")
    rz_rowe = {round(r[0], 3): r[8] for r in rz}
    rows = []
    ok = True
    for phi in phis:
        sim = Simulation(hindered_scene(phi, width=0.1 if quick else 0.2, height=0.8 if quick else 1.2))
        u = hindered_core_speed(sim, until=0.6 if quick else 0.7)
        ref = HINDERED_V1[phi]
        err = (u - ref) / ref
        passed = abs(err) < 0.05
        ok &= passed
        rows.append([phi, u, ref, 100 * err, rz_rowe.get(round(phi, 3), float("nan")), passed])
    return CaseResult(
        "hindered_settling",
        "Hindered settling of 10 mm rocks (thesis table 5.5)",
        ["alpha_p", "u sim [m/s]", "Di Felice V1 [m/s]", "error [%]", "Richardson-Zaki (Rowe n) [m/s]", "within 5%"],
        rows,
        ok,
        "mean particle velocity in the homogeneous core (the middle third between the sediment top and the suspension's top interface, t = 0.3-0.7 s) of a batch-settling suspension in a closed 0.2 x 0.2 x 1.2 m box within 5% of the Di Felice (1994) equilibrium with Brown & Lawler drag and mixture buoyancy (reference_data/hindered_settling_d10mm.csv, convention V1)",
        command="ifprs verify hindered_settling --write-docs",
    )


# --------------------------------------------------------------------------
# Zero forcing


@case("zero_forcing")
def zero_forcing(quick: bool = False) -> CaseResult:
    """A particle of the fluid's density at rest in still water stays at rest (no net force above round-off)."""
    sc = scenes.settling_sphere(d_p=0.014, rho_p=998.2, dx=0.01, width_m=0.2, height_m=0.3, end_s=0.2)
    sim = Simulation(sc)
    sim.run(until=0.05 if quick else 0.2, progress=False)
    t = sim.particles()
    v = max(abs(float(t.column(c).to_numpy()[0])) for c in ("u", "v", "w"))
    f = sim.fields()
    vf = max(float(np.max(np.abs(f.column(c).to_numpy()))) for c in ("u", "v", "w"))
    ok = v < 1e-10 and vf < 1e-8
    return CaseResult(
        "zero_forcing",
        "Zero forcing: neutrally buoyant particle at rest in still water",
        ["simulated [s]", "max particle speed [m/s]", "max fluid speed [m/s]", "pass"],
        [[sim.time, v, vf, ok]],
        ok,
        "particle speed below 1e-10 m/s and fluid speed below 1e-8 m/s",
        command="ifprs verify zero_forcing --write-docs",
    )


# --------------------------------------------------------------------------
# Wet collisions (thesis tables 5.2-5.4) and the Gondret bounce

OIL_RHO = 935.0
OIL_NU = 1.06952e-5  # mu = 0.0100 Pa s (RV10; thesis table 5.2)
STEEL = {"name": "steel", "density_kg_m3": 7800.0, "youngs_modulus_pa": 60e9, "poisson_ratio": 0.3, "restitution": 0.97, "sliding_friction": 0.0}


def _legendre(stokes_am: float) -> float:
    return math.exp(-35.0 / stokes_am)


def _collision_scene(d: float, u_in: float, pair: bool, gamma: float = 3.0) -> dict:
    """A steel sphere (or two) in silicone oil; gravity off so the impact speed is the given one."""
    dx = d
    span = 24.0 * d
    half = 0.5 * span
    mu = OIL_RHO * OIL_NU
    tau_p = 7800.0 * d * d / (18.0 * mu)
    dt = min(2e-4, tau_p / 400.0)
    gap = 0.4 * d
    if pair:
        pos = [half, half, half - 0.5 * d - 0.5 * gap, half, half, half + 0.5 * d + 0.5 * gap]
        vel_groups = [(pos[:3], [0.0, 0.0, 0.5 * u_in]), (pos[3:], [0.0, 0.0, -0.5 * u_in])]
    else:
        pos = [half, half, 0.5 * d + gap]
        vel_groups = [(pos, [0.0, 0.0, -u_in])]
    particles = [
        {"material": "steel", "placement": "explicit", "positions_m": p, "diameters_m": [d], "velocity_m_s": v} for p, v in vel_groups
    ]
    return {
        "name": f"wet_{'pair' if pair else 'wall'}_d{d * 1e3:g}mm",
        "gravity_m_s2": [0.0, 0.0, 0.0],
        "materials": [STEEL],
        "particles": particles,
        "fluid": {"density_kg_m3": OIL_RHO, "kinematic_viscosity_m2_s": OIL_NU, "grid": {"lower_m": [0.0, 0.0, 0.0], "upper_m": [span, span, span], "spacing_m": dx}},
        "dem": {"collision_resolution_steps": 12, "impact_velocity_m_s": u_in, "wet_restitution": "on", "walls": [{"shape": "box", "lower_m": [0.0, 0.0, 0.0], "upper_m": [span, span, span]}]},
        "coupling": {"gamma": gamma},
        "time": {"dt_s": dt, "adaptive": True},
    }


def measure_restitution(d: float, u_in: float, pair: bool):
    """Runs one wet collision; returns (Stokes number with added mass, measured e_wet/e_dry, u_in measured)."""
    sim = Simulation(_collision_scene(d, u_in, pair))
    dt = sim.scene["time"]["dt_s"]
    hist = []  # (time, gap, relative normal velocity)
    touched = False
    for _ in range(20000):
        sim.step(1)
        t = sim.particles()
        z = t.column("z").to_numpy()
        w = t.column("w").to_numpy()
        if pair:
            gap, un = z[1] - z[0] - d, w[1] - w[0]
        else:
            gap, un = z[0] - 0.5 * d, w[0]
        hist.append((sim.time, gap, un))
        touched |= gap < 0.05 * d or un >= 0
        if un > 0 and gap > 0.3 * d:
            break
        if touched and abs(un) < 1e-4 * u_in:
            break  # a fully damped collision: the sphere has stopped at the wall
    ts = np.array([h[0] for h in hist])
    gaps = np.array([h[1] for h in hist])
    uns = np.array([h[2] for h in hist])
    # The collision lasts microseconds, far less than a fluid step: find the step
    # where the normal velocity reverses, and extrapolate the free flight on both
    # sides (linear fits over up to 4 steps) to the contact instant.
    flipped = np.nonzero(uns >= 0)[0]
    if len(flipped) == 0 or flipped[0] < 2:
        raise RuntimeError("the collision did not happen")
    k = int(flipped[0])
    t_c = ts[k - 1] + gaps[k - 1] / max(-uns[k - 1], 1e-12)
    pre = slice(max(k - 4, 0), k)
    post = slice(k, min(k + 4, len(ts)))

    def at_contact(sl):
        if sl.stop - sl.start < 2:
            return float(uns[sl.start])
        a, b = np.polyfit(ts[sl], uns[sl], 1)
        return float(a * t_c + b)

    u_before = -at_contact(pre)
    # a sphere that stays at the wall (St* ~ 1: e_wet ~ 0) has no free flight after contact
    u_after = max(at_contact(post), 0.0) if uns[min(k + 1, len(uns) - 1)] > 1e-4 * u_in else 0.0
    m = 7800.0 * math.pi / 6 * d**3
    m_am = m + 0.5 * OIL_RHO * math.pi / 6 * d**3
    r = 0.5 * d
    if pair:
        m_star, r_star = 0.5 * m_am, 0.5 * r
    else:
        m_star, r_star = m_am, r
    mu = OIL_RHO * OIL_NU
    st = m_star * u_before / (6 * math.pi * mu * r_star**2)
    return st, (u_after / u_before) / 0.97, u_before, dt


@case("wet_restitution")
def wet_restitution(quick: bool = False) -> CaseResult:
    """Particle-wall and particle-particle collisions in silicone oil (thesis tables 5.3-5.4) against Legendre's exp(-35/St)."""
    wall = [(0.0005, 0.069), (0.001, 0.18), (0.003, 0.57), (0.030, 2.61)]
    pair = [(0.001, 0.049), (0.001, 0.22), (0.003, 0.64), (0.030, 2.85)]
    if quick:
        wall, pair = wall[2:3], pair[2:3]
    rows, ok = [], True
    for kind, cases_ in (("wall", wall), ("pair", pair)):
        for d, u in cases_:
            st, ratio, u_meas, dt = measure_restitution(d, u, kind == "pair")
            ref = _legendre(st)
            passed = abs(ratio - ref) < 0.05
            ok &= passed
            rows.append([kind, d * 1e3, u, u_meas, st, ratio, ref, passed])
    return CaseResult(
        "wet_restitution",
        "Wet restitution: steel spheres in silicone oil (thesis tables 5.2-5.4)",
        ["collision", "d [mm]", "u_in set [m/s]", "u_in measured [m/s]", "St* (with added mass)", "e_wet/e_dry sim", "exp(-35/St*)", "within 0.05"],
        rows,
        ok,
        "measured e_wet/e_dry within 0.05 of Legendre et al. (2006), St* = m*_AM |u_n| / (6 pi mu R*^2) (= (rho_p + rho_f/2) d u / (9 mu) for a wall); e_dry = 0.97, E = 60 GPa, 12 DEM sub-steps per collision, gamma = 3",
        notes=["Velocities before and after contact are extrapolated from the free flight to the contact instant, so the fluid drag during the approach does not count as collision loss."],
        command="ifprs verify wet_restitution --write-docs",
    )


@case("gondret_bounce")
def gondret_bounce(quick: bool = False) -> CaseResult:
    """A 3 mm steel sphere bouncing on a wall in silicone oil (St ~ 152), gap over time against Gondret et al. (2002)."""
    d = 0.003
    span = 24 * d
    release = 12 * d if not quick else 8 * d
    scene = {
        "name": "gondret_st152",
        "materials": [STEEL],
        "particles": [{"material": "steel", "placement": "explicit", "positions_m": [0.5 * span, 0.5 * span, release + 0.5 * d], "diameters_m": [d]}],
        "fluid": {"density_kg_m3": OIL_RHO, "kinematic_viscosity_m2_s": OIL_NU, "grid": {"lower_m": [0.0, 0.0, 0.0], "upper_m": [span, span, 2 * span], "spacing_m": d}},
        "dem": {"collision_resolution_steps": 12, "impact_velocity_m_s": 0.6, "wet_restitution": "on", "walls": [{"shape": "box", "lower_m": [0.0, 0.0, 0.0], "upper_m": [span, span, 2 * span]}]},
        "coupling": {"gamma": 3.0},
        "time": {"dt_s": 2e-4, "adaptive": True},
    }
    sim = Simulation(scene)
    ts, gaps = [], []

    def rec(s):
        ts.append(s.time)
        gaps.append(float(s.particles().column("z").to_numpy()[0]) - 0.5 * d)

    sim.run(until=0.35 if not quick else 0.2, progress=False, callbacks=[rec], every=5e-4)
    ts, gaps = np.array(ts), np.array(gaps)
    first = int(np.argmax(gaps <= 1e-5))
    t0 = ts[first]
    tt = ts - t0
    # apexes after the first contact
    apex = []
    for i in range(first + 1, len(gaps) - 1):
        if gaps[i] >= gaps[i - 1] and gaps[i] > gaps[i + 1] and gaps[i] > 2e-5:
            apex.append((tt[i], gaps[i] / d))
    _, ref = read_csv("gondret_bounce_summary.csv")
    ref_apex = [(r[2], r[4]) for r in ref if r[0] == "St152" and r[1] == "apex"][:3]
    rows, ok = [], True
    n = 1 if quick else 3
    for k in range(n):
        if k >= len(apex):
            rows.append([k + 1, ref_apex[k][0], float("nan"), ref_apex[k][1], float("nan"), False])
            ok = False
            continue
        (t_s, h_s), (t_r, h_r) = apex[k], ref_apex[k]
        passed = abs(h_s - h_r) / ref_apex[0][1] < 0.25 and abs(t_s - t_r) / ref_apex[0][0] < 0.25
        ok &= passed
        rows.append([k + 1, t_r, t_s, h_r, h_s, passed])
    return CaseResult(
        "gondret_bounce",
        "Gondret et al. (2002) bounce of a 3 mm steel sphere in silicone oil (St ~ 152)",
        ["bounce", "apex time exp. [s]", "apex time sim [s]", "apex gap/D exp.", "apex gap/D sim", "within 25% of the first bounce"],
        rows,
        ok,
        "apex heights and times of the first three bounces within 25% of the first bounce's height and time (validation against digitized experiments, reference_data/gondret_bounce_summary.csv; DIGITIZED data carry a few % uncertainty)",
        command="ifprs verify gondret_bounce --write-docs",
    )


# --------------------------------------------------------------------------
# Stability of the d(alpha_c)/dt term with moving particles (issue: continuity)


def dense_bed_scene(width: float = 0.08, fill_m: float = 0.15, height: float = 0.3, seed: int = 3) -> dict:
    """Rocks of 10 mm on a lattice (alpha_p = 0.3) in the lower part of a closed box, settling into a bed of alpha_p ~ 0.55."""
    box = {"shape": "box", "lower_m": [0.0, 0.0, 0.0], "upper_m": [width, width, height]}
    return {
        "name": "dense_settling_bed",
        "seed": seed,
        "materials": [{"name": "rock", "density_kg_m3": 2650.0, "youngs_modulus_pa": 6e7, "restitution": 0.5, "sliding_friction": 0.5}],
        "particles": [
            {
                "material": "rock",
                "placement": "lattice",
                "volume_fraction": 0.3,
                "region": {"shape": "box", "lower_m": [0.0, 0.0, 0.0], "upper_m": [width, width, fill_m]},
                "diameter": {"kind": "constant", "diameter_m": 0.01},
            }
        ],
        "fluid": {"density_kg_m3": WATER_RHO, "kinematic_viscosity_m2_s": WATER_NU, "grid": {"lower_m": [0.0, 0.0, 0.0], "upper_m": [width, width, height], "spacing_m": 0.01}},
        "dem": {"walls": [box]},
        "coupling": {"gamma": 1.0},
        "time": {"dt_s": 2e-3, "adaptive": True},
    }


def sliding_layer_scene(angle_deg: float = 60.0, production_kg_s: float = 0.32) -> dict:
    """A short production-fed inclined fall pipe (0.6 m, 15 mm cells): a sliding layer on the lower wall, fed at the top and leaving at the mouth."""
    return scenes.inclined_fall_pipe(
        angle_deg=angle_deg,
        production_kg_s=production_kg_s,
        pipe_length_m=0.6,
        dx_pipe=0.015,
        dx_tank=0.045,
        tank_width_m=0.27,
        tank_below_m=0.27,
        tank_above_m=0.09,
    ).to_dict()


def continuity_history(scene: dict, steps: int, every: int = 10):
    """Steps a scene `steps` times with the d(alpha_c)/dt term on, recording every
    `every` steps: time, max |u_f| over fluid cells, the spatial standard deviation of
    the dynamic pressure over fluid cells, max alpha_p, the continuity residual and the
    particle count. Returns a dict of numpy arrays; stops early on a non-finite value."""
    sim = Simulation(scene)
    rec = {k: [] for k in ("t", "u_max", "p_std", "alpha_p_max", "residual", "particles")}
    for _ in range(steps // every):
        sim.step(every)
        r = sim.last_report
        f = sim.fields()
        fluid = ~f.column("solid").to_numpy(zero_copy_only=False).astype(bool)
        u = np.sqrt(sum(f.column(c).to_numpy()[fluid] ** 2 for c in ("u", "v", "w")))
        p = f.column("p_dyn").to_numpy()[fluid]
        rec["t"].append(sim.time)
        rec["u_max"].append(float(u.max()))
        rec["p_std"].append(float(p.std()))
        rec["alpha_p_max"].append(float(r["max_alpha_p"]))
        rec["residual"].append(float(r["continuity_residual"]))
        rec["particles"].append(int(r["particles"]))
        if not all(np.isfinite(rec[k][-1]) for k in ("u_max", "p_std", "residual")):
            break
    return {k: np.asarray(v) for k, v in rec.items()}


def growth_ratio(x, steady_from: float = 0.2) -> float:
    """median of `x` over the last fifth of the record / median over the window from
    `steady_from` to `steady_from` + 1/5 of the record (after start-up). Medians, so
    that isolated spikes (a rock inserted, a contact rearrangement in a bed) do not
    count as growth; a growing oscillation raises the whole late window."""
    n = len(x)
    a = int(steady_from * n)
    b = a + max(1, n // 5)
    ref = float(np.median(x[a:b]))
    return float(np.median(x[-max(1, n // 5):])) / max(ref, 1e-300)


def bounded_ratio(x, steady_from: float = 0.2) -> float:
    """max of `x` over the last fifth / max over everything before `steady_from` + 1/5
    (start-up included): late values stay within the amplitude the run has already had."""
    n = len(x)
    b = int(steady_from * n) + max(1, n // 5)
    return float(np.max(x[-max(1, n // 5):])) / max(float(np.max(x[:b])), 1e-300)


# A growing instability of the d(alpha_c)/dt term amplifies by orders of magnitude
# over 10^4 steps; statistically steady flow keeps the late level at the early one.
STABILITY_MAX_GROWTH = 2.0
RESIDUAL_FLOOR = 1e-6


@case("continuity_stability")
def continuity_stability(quick: bool = False) -> CaseResult:
    """d(alpha_c)/dt stays on and stable: a dense settling bed and an IFP-like sliding layer over 10^4 steps."""
    steps = 1000 if quick else 10_000
    # the window after start-up: 20-40 % of 10^4 steps (0.4 s of flow at least), or
    # 50-70 % of the quick run's 10^3 steps (the sliding layer forms in about 1 s)
    start = 0.5 if quick else 0.2
    rows, ok = [], True
    for name, scene in (("dense settling bed (10 mm, alpha_p 0.3 -> bed)", dense_bed_scene()), ("sliding layer, 0.6 m pipe at 60 deg, 0.32 kg/s", sliding_layer_scene())):
        h = continuity_history(scene, steps)
        finite = len(h["t"]) == steps // 10 and all(np.all(np.isfinite(h[k])) for k in ("u_max", "p_std", "residual"))
        gu = growth_ratio(h["u_max"], start) if finite else float("inf")
        gp = growth_ratio(h["p_std"], start) if finite else float("inf")
        # residuals below the solver's reach (1e-6 of the velocity scale) count as converged
        res = np.maximum(h["residual"], RESIDUAL_FLOOR)
        gr = growth_ratio(res, start) if finite else float("inf")
        bnd = max(bounded_ratio(x, start) for x in (h["u_max"], h["p_std"], res)) if finite else float("inf")
        passed = finite and max(gu, gp, gr) <= STABILITY_MAX_GROWTH and bnd <= 1.0
        ok &= passed
        rows.append([name, steps, float(np.max(h["alpha_p_max"])), float(np.max(h["u_max"])), gu, gp, float(np.max(h["residual"])), gr, bnd, passed])
    return CaseResult(
        "continuity_stability",
        "Stability of the d(alpha_c)/dt continuity term with moving particles",
        ["scene", "steps", "max alpha_p", "max |u_f| [m/s]", "growth of max |u_f|", "growth of std p_dyn", "max continuity residual", "growth of the residual", "late max / early max", "stable"],
        rows,
        ok,
        f"every value finite; the medians of max|u_f|, of the spatial std of the dynamic pressure and of the continuity residual (after the projection, relative to the velocity scale, floored at 1e-6: values below count as converged) over the last fifth of the run at most {STABILITY_MAX_GROWTH}x their medians over the fifth after start-up (20-40 % of the run; 50-70 % in the quick 10^3-step version), and their late maxima no larger than their maxima up to the end of that window (start-up included): no growing oscillation. Inserted and removed rocks are no volume source (docs/formulation.md); before engine commit 4453e41 the residual peaked at ~1e-3 at the steps where the sliding-layer scene inserted a rock",
        command="ifprs verify continuity_stability --write-docs",
    )
