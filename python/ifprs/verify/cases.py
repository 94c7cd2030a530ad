"""The verification cases of the coupled engine (thesis section 5.2)."""

from __future__ import annotations

import math

import numpy as np

from .. import scenes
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
    gammas = [0.3, 0.5, 1.0] if quick else [0.3, 0.5, 0.8, 1.0, 3.0]
    rows = []
    from ifprs import _core  # noqa: F401

    threshold = 0.5  # ifprs_coupling::step::GAMMA_RATIO_THRESHOLD
    ok = True
    for g in gammas:
        t, w = settle(0.01, gamma=g, end_s=0.5)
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
