"""Coupling kernels: invariants as hypothesis properties (issue 4)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from ifprs import _core

KERNELS = ["gaussian_polynomial", "gaussian_exact", "trilinear", "centroid"]


@st.composite
def grids(draw):
    """A random rectilinear grid, possibly with solid cells and cut cells, possibly periodic or 2D."""
    two_d = draw(st.booleans())
    n = [draw(st.integers(4, 12)), 1 if two_d else draw(st.integers(4, 12)), draw(st.integers(4, 12))]
    faces = []
    for a in range(3):
        if two_d and a == 1:
            faces.append([0.0, 0.01])
            continue
        w = [draw(st.floats(0.004, 0.012)) for _ in range(n[a])]
        faces.append(list(np.concatenate([[0.0], np.cumsum(w)])))
    cells = n[0] * n[1] * n[2]
    kind = draw(st.sampled_from(["fluid", "wall", "random"]))
    kappa = np.ones(cells)
    if kind == "wall":
        # a solid floor of random height with a cut layer
        k_solid = draw(st.integers(0, n[2] // 2))
        k = np.arange(cells) // (n[0] * n[1])
        kappa[k < k_solid] = 0.0
        kappa[k == k_solid] = draw(st.floats(0.05, 1.0))
    elif kind == "random":
        rng = np.random.default_rng(draw(st.integers(0, 2**32)))
        m = rng.random(cells)
        kappa[m < 0.2] = 0.0
        kappa[(m >= 0.2) & (m < 0.35)] = rng.uniform(0.05, 1.0, ((m >= 0.2) & (m < 0.35)).sum())
    periodic = [draw(st.booleans()), False, draw(st.booleans())]
    return faces, list(kappa), periodic, two_d


def _point_in(faces, draw):
    return [draw(st.floats(f[0], f[-1])) for f in faces]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(g=grids(), data=st.data())
def test_weights_sum_to_one_over_fluid_cells_for_any_position_size_gamma_and_walls(g, data):
    faces, kappa, periodic, two_d = g
    assume(max(kappa) > 0)
    kernel = data.draw(st.sampled_from(KERNELS))
    d = data.draw(st.floats(0.004, 0.02))
    dx_max = max(np.diff(f).max() for a, f in enumerate(faces) if not (two_d and a == 1))
    gamma = data.draw(st.floats(max(0.8 * dx_max / d, 0.05), 3.0))
    pos = [data.draw(st.floats(f[0], f[-1])) for f in faces]
    # the particle centre must be near fluid (it cannot sit deep inside a wall)
    n = [len(f) - 1 for f in faces]
    i = [min(np.searchsorted(faces[a], pos[a], side="right") - 1, n[a] - 1) for a in range(3)]
    near = [kappa[(ii) + n[0] * ((jj) + n[1] * kk)] for ii in range(max(i[0] - 1, 0), min(i[0] + 2, n[0])) for jj in range(max(i[1] - 1, 0), min(i[1] + 2, n[1])) for kk in range(max(i[2] - 1, 0), min(i[2] + 2, n[2]))]
    assume(max(near) > 0)
    cells, w, scells, sw = _core.kernel_weights(tuple(faces), kappa, pos, d, kernel, gamma, periodic, two_d)
    assert math.isclose(sum(w), 1.0, rel_tol=0, abs_tol=1e-12)
    assert math.isclose(sum(sw), 1.0, rel_tol=0, abs_tol=1e-12)
    assert all(x >= 0 for x in w) and all(x >= 0 for x in sw)
    assert all(kappa[c] > 0 for c in cells), "spread onto a solid cell"
    assert all(kappa[c] > 0 for c in scells), "sampled a solid cell"
    assert len(set(cells)) == len(cells) and len(set(scells)) == len(scells)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(g=grids(), data=st.data())
def test_particle_volume_on_the_grid_equals_the_sum_of_particle_volumes(g, data):
    faces, kappa, periodic, two_d = g
    n = [len(f) - 1 for f in faces]
    kernel = data.draw(st.sampled_from(KERNELS))
    m = data.draw(st.integers(1, 40))
    # particles in fluid cells
    fluid = [c for c, k in enumerate(kappa) if k > 0]
    assume(fluid)
    xs, ys, zs, ds = [], [], [], []
    for _ in range(m):
        c = data.draw(st.sampled_from(fluid))
        i, j, k = c % n[0], (c // n[0]) % n[1], c // (n[0] * n[1])
        xs.append(data.draw(st.floats(faces[0][i], faces[0][i + 1])))
        ys.append(data.draw(st.floats(faces[1][j], faces[1][j + 1])))
        zs.append(data.draw(st.floats(faces[2][k], faces[2][k + 1])))
        ds.append(data.draw(st.floats(0.003, 0.015)))
    gamma = data.draw(st.floats(0.8, 3.0))
    alpha_p, total = _core.spread_volume(tuple(faces), kappa, xs, ys, zs, ds, kernel, gamma, periodic, two_d)
    exact = sum(math.pi / 6 * d**3 for d in ds)
    assert abs(total - exact) <= 1e-12 * exact
    assert all(a >= 0 for a in alpha_p)
    assert all(a == 0 for a, k in zip(alpha_p, kappa) if k == 0), "volume put in a solid cell"


@settings(max_examples=40, deadline=None)
@given(shift=st.tuples(*[st.floats(-5.0, 5.0)] * 3), data=st.data())
def test_spreading_is_invariant_under_translation_of_grid_and_particles(shift, data):
    """Translating grid and particle together leaves every weight unchanged (to round-off).

    Cells exactly at the support radius can enter or leave under rounding; the
    polynomial kernel gives them zero weight, so compare weights per cell with
    missing cells counted as zero. The undisturbed sampling weights (r^2 V) are
    largest at the support radius, so a cell centre within round-off of it
    changes the normalisation: those measure-zero positions (e.g. a particle on
    a cell centre with the support radius a whole number of cells) are left out."""
    n = 10
    base = [list(np.linspace(0, 0.1, n + 1))] * 3
    moved = [list(np.array(f) + s) for f, s in zip(base, shift)]
    kappa = [1.0] * n**3
    pos = [data.draw(st.floats(0.01, 0.09)) for _ in range(3)]
    centres = np.linspace(0.005, 0.095, n)
    gx, gy, gz = np.meshgrid(centres - pos[0], centres - pos[1], centres - pos[2], indexing="ij")
    radius = 3.0 * 1.0 * 0.01  # the support of gamma = 1, d_p = 0.01 m (3 gamma d_p)
    assume(np.min(np.abs(np.sqrt(gx**2 + gy**2 + gz**2) - radius)) > 1e-9)
    c0, w0, sc0, s0 = _core.kernel_weights(tuple(base), kappa, pos, 0.01, "gaussian_polynomial", 1.0)
    c1, w1, sc1, s1 = _core.kernel_weights(tuple(moved), kappa, [p + s for p, s in zip(pos, shift)], 0.01, "gaussian_polynomial", 1.0)
    for (ca, wa), (cb, wb) in (((c0, w0), (c1, w1)), ((sc0, s0), (sc1, s1))):
        da, db = dict(zip(ca, wa)), dict(zip(cb, wb))
        for c in set(da) | set(db):
            assert abs(da.get(c, 0.0) - db.get(c, 0.0)) < 1e-8
