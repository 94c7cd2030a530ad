"""IFP analysis functions on synthetic snapshots with known answers."""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa
import pytest

from ifprs import Scene, SceneError, scenes
from ifprs import analysis as an

# the synthetic snapshots below are of the thesis's lab pipe (120 mm, mouth at z = 0, 14 mm rocks)
LAB = an.PipeGeometry.thesis()


def snap(z, x=None, y=None, w=None, d=0.014, t=0.0):
    z = np.asarray(z, float)
    n = len(z)
    x = np.full(n, -0.06 + 0.007) if x is None else np.asarray(x, float)
    y = np.zeros(n) if y is None else np.asarray(y, float)
    w = np.full(n, -0.5) if w is None else np.asarray(w, float)
    cols = {
        "id": pa.array(np.arange(n, dtype=np.uint64)),
        "x": x, "y": y, "z": z, "u": np.zeros(n), "v": np.zeros(n), "w": w,
        "diameter": np.full(n, d), "time_s": np.full(n, t),
    }
    return pa.table(cols)


def test_clusters_are_split_at_gaps_of_one_and_a_half_diameters():
    d = 0.014
    # three groups: 4 touching particles, a single, 3 touching particles
    z = [0.1, 0.1 + d, 0.1 + 2 * d, 0.1 + 3 * d, 0.5, 0.9, 0.9 + 1.2 * d, 0.9 + 2.4 * d]
    cl = an.clusters(snap(z), LAB)
    assert [c.n for c in cl] == [4, 1, 3]
    assert cl[0].length_m == pytest.approx(4 * d)
    st = an.cluster_stats(snap(z), LAB, min_size=3)
    assert st.n_clusters == 2 and st.n_singles == 1 and st.max_size == 4
    assert st.mean_gap_m == pytest.approx(0.9 - (0.1 + 3 * d))


def test_particles_outside_the_test_section_are_not_counted():
    s = snap([-0.05, 0.2, 1.43, 1.45, 2.5])
    assert an.in_test_section(s, LAB).tolist() == [False, True, True, False, False]


def test_dispersion_index_separates_even_random_and_clustered_layers():
    rng = np.random.default_rng(0)
    even = np.linspace(0.0, 1.44, 100, endpoint=False) + 0.007
    random = rng.uniform(0, 1.44, 100)
    clustered = np.concatenate([c + rng.uniform(0, 0.06, 20) for c in (0.1, 0.4, 0.7, 1.0, 1.3)])
    di = [an.cluster_stats(snap(z), LAB).dispersion_index for z in (even, random, clustered)]
    assert di[0] < 0.3 and 0.4 < di[1] < 2.0 and di[2] > 4.0


def test_phases_and_production_of_a_synthetic_run_match_the_construction():
    # N = 100 until t = 2 s then falls; mean speed ramps to 0.8 m/s by t = 0.5 s
    d, rho, L = 0.014, 2650.0, 1.44
    tables = []
    for t in np.arange(0.0, 3.0, 0.02):
        n = 100 if t <= 2.0 else max(0, int(100 - 100 * (t - 2.0)))
        v = 0.8 * min(1.0, t / 0.5)
        tables.append(snap(np.linspace(0.01, 1.43, n), w=np.full(n, -v), t=t))
    run = pa.concat_tables(tables)
    ss = an.steady_state(run, LAB, d_p=d, rho_p=rho)
    assert ss.t_start_s == pytest.approx(0.5, abs=0.03)
    assert ss.t_end_s == pytest.approx(2.0, abs=0.05)
    assert ss.mean_speed_m_s == pytest.approx(0.8, rel=1e-3)
    m_p = rho * math.pi / 6 * d**3
    assert ss.production_kg_s == pytest.approx(100 * 0.8 * m_p / L, rel=1e-3)


def test_flow_classes_follow_the_documented_thresholds():
    rng = np.random.default_rng(1)
    z = rng.uniform(0, 1.44, 200)
    wall = snap(z)  # all on the lower wall, random along the pipe
    assert an.classify(wall, LAB).classes == "A"
    clustered = snap(np.concatenate([c + rng.uniform(0, 0.05, 40) for c in (0.2, 0.6, 1.0, 1.35)]))
    assert an.classify(clustered, LAB).classes == "A,C"
    r = 0.045 * np.sqrt(rng.uniform(0, 1, 200))
    th = rng.uniform(0, 2 * np.pi, 200)
    chaos = snap(z, x=r * np.cos(th), y=r * np.sin(th))
    assert an.classify(chaos, LAB).classes == "E"


def test_lateral_spread_series_measures_the_cross_section_spread_of_synthetic_snapshots():
    d, R = 0.014, 0.06
    # snapshot 1: all particles rolling on the lower wall (x = -(R - d/2)), none off the wall
    z = np.linspace(0.1, 1.3, 8)
    s1 = snap(z, t=0.0)
    # snapshot 2: half on the wall, half at the axis: r in {R - d/2, 0}
    x2 = np.where(np.arange(8) % 2 == 0, -(R - 0.5 * d), 0.0)
    s2 = snap(z, x=x2, t=0.1)
    # snapshot 3: a ring of radius 0.03 (surface 0.023 m = 1.6 d off the wall), evenly spaced in angle
    phi = np.linspace(0.0, 2 * math.pi, 8, endpoint=False)
    s3 = snap(z, x=0.03 * np.cos(phi), y=0.03 * np.sin(phi), t=0.2)
    # a particle above the test section does not count
    s4 = snap(np.append(z, 2.0), x=np.append(x2, 0.0), t=0.3)
    ls = an.lateral_spread_series([s1, s2, s3, s4], LAB, t_window=(0.0, 0.25))
    assert ls.time_s.tolist() == [0.0, 0.1, 0.2, 0.3]
    assert ls.count.tolist() == [8, 8, 8, 8]
    assert ls.off_wall_fraction.tolist() == [0.0, 0.5, 1.0, 0.5]
    assert ls.radial_std_m[0] == pytest.approx(0.0, abs=1e-15)
    assert ls.radial_std_m[1] == pytest.approx(0.5 * (R - 0.5 * d))
    assert ls.radial_std_m[2] == pytest.approx(0.0, abs=1e-15)
    # ring: along = 0.03 cos(phi + pi) has std 0.03 / sqrt(2), across likewise
    assert ls.along_std_m[2] == pytest.approx(0.03 / math.sqrt(2))
    assert ls.across_std_m[2] == pytest.approx(0.03 / math.sqrt(2))
    assert ls.along_std_m[1] == pytest.approx(0.5 * (R - 0.5 * d))
    assert ls.across_std_m[1] == pytest.approx(0.0, abs=1e-15)
    # window averages over the first three snapshots
    assert ls.window == (0.0, 0.25)
    assert ls.mean_off_wall_fraction == pytest.approx(0.5)
    assert ls.mean_radial_std_m == pytest.approx((0.5 * (R - 0.5 * d)) / 3)
    # an empty snapshot gives NaN and is left out of the means
    empty = snap([2.0], t=0.05)
    ls2 = an.lateral_spread_series([s1, empty, s2], LAB, t_window=(0.0, 1.0))
    assert ls2.count.tolist() == [8, 0, 8] and math.isnan(ls2.radial_std_m[1])
    assert ls2.mean_off_wall_fraction == pytest.approx(0.25)


def test_mouth_outflow_counts_the_mass_that_leaves_the_pipe_and_matches_n_u_m_over_l_in_a_steady_stream():
    """A uniform stream: rocks spaced 0.05 m along the axis moving down at 0.8 m/s, snapshots every 0.02 s;
    those below the mouth are dropped (removed) half the time. Mass out per second = 0.8 / 0.05 rocks x m_p,
    which is also N avg|u| m_p / L over the test section."""
    d, rho, v, gap = 0.014, 2650.0, 0.8, 0.05
    m_p = rho * math.pi / 6 * d**3
    tables = []
    z0 = np.arange(0.0, 2.88, gap) + 0.013
    for k, t in enumerate(np.arange(0.0, 1.0, 0.02)):
        z = np.concatenate([z0 - v * t, z0 + 2.88 - v * t])  # a second train follows from above
        keep = (z < 2.88) & ((z > -0.1) if k % 2 else (z > 0.0))
        tb = snap(z[keep], w=np.full(keep.sum(), -v), t=t)
        ids = np.concatenate([np.arange(len(z0)), 1000 + np.arange(len(z0))])[keep]
        tables.append(tb.set_column(0, "id", pa.array(ids.astype(np.uint64))))
    run = pa.concat_tables(tables)
    out = an.mouth_outflow(run, LAB, rho_p=rho)
    expected = v / gap * m_p
    assert out.mean_rate() == pytest.approx(expected, rel=0.03)
    assert out.cumulative_kg[-1] == pytest.approx(expected * 0.98, rel=0.05)
    ss_n = np.mean([an.in_test_section(t, LAB).sum() for t in tables])
    assert ss_n * v * m_p / an.TEST_SECTION_M == pytest.approx(expected, rel=0.03)


def test_mouth_outflow_counts_a_rock_that_re_enters_the_pipe_back():
    z_series = [0.05, -0.02, 0.01, -0.03]  # out, back in, out again: net one rock out
    tables = [snap([z], w=[-0.5], t=0.1 * k) for k, z in enumerate(z_series)]
    out = an.mouth_outflow(pa.concat_tables(tables), LAB)
    m_p = 2650.0 * math.pi / 6 * 0.014**3
    assert out.cumulative_kg.tolist() == pytest.approx([m_p, 0.0, m_p])


def test_bursts_at_the_mouth_are_counted_with_their_mass_and_a_steady_stream_has_a_small_spread():
    dt = 0.05
    t = np.arange(40) * dt + 0.5 * dt
    # a cluster every 0.5 s: two intervals at 2 kg/s, then eight with nothing (mean 0.4 kg/s)
    clustered = np.tile([2.0, 2.0] + [0.0] * 8, 4)
    b = an.mouth_bursts(an.Outflow(t, clustered, np.cumsum(clustered * dt)))
    assert b.n_bursts == 4
    assert b.mean_mass_kg == pytest.approx(2 * 2.0 * dt) and b.max_mass_kg == pytest.approx(0.2)
    assert b.outflow_cv == pytest.approx(2.0)  # std 0.8 / mean 0.4
    # a steady stream with +-5 % ripple: many small bursts, a small spread
    steady = 0.4 * (1.0 + 0.05 * np.sin(np.arange(40) * 2.1))
    s_b = an.mouth_bursts(an.Outflow(t, steady, np.cumsum(steady * dt)))
    assert s_b.outflow_cv < 0.05 and s_b.max_mass_kg < 0.5 * b.max_mass_kg
    assert s_b.mean_mass_kg < 0.5 * b.mean_mass_kg
    # only the window's intervals count; no interval: no burst
    w = an.mouth_bursts(an.Outflow(t, clustered, np.cumsum(clustered * dt)), (0.5, 1.0))
    assert w.n_bursts == 1 and w.mean_mass_kg == pytest.approx(0.2)
    assert an.mouth_bursts(an.Outflow(t, clustered, clustered), (5.0, 6.0)).n_bursts == 0


def test_slip_velocity_is_the_fluid_minus_the_rock_velocity_along_the_axis_in_the_test_section():
    z = np.array([0.2, 0.6, 1.0, 2.0])  # the last is above the 1.44 m test section
    tb = snap(z, w=np.array([-0.8, -0.9, -1.0, -5.0]), t=0.1)
    tb = tb.append_column("w_f", pa.array([-0.1, -0.2, -0.3, 0.0])).append_column("u_f", pa.array(np.zeros(4))).append_column("v_f", pa.array(np.zeros(4)))
    assert an.slip_velocity(tb, LAB) == pytest.approx(0.7)
    later = snap(z, w=np.array([-0.5, -0.5, -0.5, -0.5]), t=0.2)
    later = later.append_column("w_f", pa.array(np.zeros(4))).append_column("u_f", pa.array(np.zeros(4))).append_column("v_f", pa.array(np.zeros(4)))
    run = pa.concat_tables([tb, later])
    # averaged over every rock of every snapshot in the window
    assert an.slip_velocity(run, LAB) == pytest.approx((3 * 0.7 + 3 * 0.5) / 6)
    assert an.slip_velocity(run, LAB, (0.15, 0.25)) == pytest.approx(0.5)
    # a DEM-only run has no fluid velocity at the rocks
    assert math.isnan(an.slip_velocity(snap(z, t=0.1), LAB))


def test_the_steady_window_of_a_production_fed_run_starts_after_the_head_has_left():
    """Synthetic production-fed run: the test section fills linearly to a head of 120 rocks at 5 s, the head
    leaves by 5.15 s, then N fluctuates by +-10 % about 80; the mean speed is 0.75 m/s throughout. The
    all-at-once detection puts the window around the head; the fed one from just after it to the end."""
    rng = np.random.default_rng(3)
    tables = []
    for t in np.arange(0.0, 8.0001, 0.05):
        if t < 2.5:
            n = 0
        elif t <= 5.0:
            n = int(120 * (t - 2.5) / 2.5)
        elif t < 5.15:
            n = 100
        else:
            n = int(80 * (1 + rng.uniform(-0.1, 0.1)))
        tables.append(snap(np.linspace(0.01, 1.43, n), w=np.full(n, -0.75), t=round(t, 9)))
    s = an.time_series(pa.concat_tables(tables), LAB)
    t0, t1 = an.detect_phases(s, fed=True)
    assert t0 == pytest.approx(5.2, abs=0.051) and t1 == pytest.approx(8.0)
    ss = an.steady_state(None, LAB, series=s, fed=True)
    assert ss.n_mean == pytest.approx(80, rel=0.05)
    # a run that ends before the plateau has no window
    short = an.time_series(pa.concat_tables(tables[:90]), LAB)
    assert an.detect_phases(short, fed=True)[0] is None


def test_the_geometry_comes_from_the_runs_scene_and_a_scene_without_a_pipe_is_refused():
    # another pipe: 200 mm, 1 m long, 10 mm rocks of 2400 kg/m^3, tilted towards +y
    sc = scenes.inclined_fall_pipe(angle_deg=45, pipe_diameter_m=0.2, pipe_length_m=1.0, d_p=0.01, rho_p=2400.0, n_particles=50)
    d = sc.to_dict()
    d["gravity_m_s2"] = [0.0, 9.81 / 2**0.5, -9.81 / 2**0.5]
    g = an.PipeGeometry.of(Scene(d))
    assert (g.radius_m, g.mouth_z_m, g.test_length_m) == (0.1, 0.0, 1.0)  # the whole pipe when shorter than 1.44 m
    assert (g.rock_diameter_m, g.rock_density_kg_m3) == (0.01, 2400.0)
    assert g.lower_side == pytest.approx((0.0, 1.0))
    assert an.PipeGeometry.of(scenes.inclined_fall_pipe()).test_length_m == an.TEST_SECTION_M
    # a rock at r = 0.08 m is inside this pipe, outside the thesis's
    s = snap([0.5], x=[0.08])
    assert an.in_pipe(s, g).tolist() == [True] and an.in_pipe(s, LAB).tolist() == [False]
    # the settling sphere has no pipe: refused, not measured as the thesis's pipe
    assert not an.has_pipe(scenes.settling_sphere())
    with pytest.raises(SceneError, match="no pipe wall") as e:
        an.PipeGeometry.of(scenes.settling_sphere())
    assert e.value.key == "dem.walls"


def test_speed_by_size_gives_each_of_a_few_sizes_its_mean_speed_and_splits_a_gradation_in_four():
    z = np.array([0.2, 0.4, 0.6, 0.8, 1.0, 1.2])
    d = np.array([0.010, 0.014, 0.018, 0.010, 0.014, 0.018])
    w = -np.array([0.6, 0.8, 1.0, 0.7, 0.9, 1.1])
    tb = snap(z, w=w, d=d, t=0.1)
    got = an.speed_by_size(tb, LAB)
    assert [(lo, n) for lo, _, _, n in got] == [(0.010, 2), (0.014, 2), (0.018, 2)]
    assert [v for _, _, v, _ in got] == pytest.approx([0.65, 0.85, 1.05])
    # a continuous gradation: four classes of equal counts, smallest first
    rng = np.random.default_rng(3)
    dd = rng.uniform(0.010, 0.018, 40)
    zz = np.linspace(0.05, 1.4, 40)
    tb = snap(zz, w=-10.0 * dd, d=dd, t=0.1)
    four = an.speed_by_size(tb, LAB)
    assert len(four) == 4 and all(n == 10 for *_, n in four)
    assert all(a[1] <= b[0] for a, b in zip(four, four[1:]))
    assert [v for _, _, v, _ in four] == pytest.approx([10.0 * np.sort(dd)[10 * k : 10 * k + 10].mean() for k in range(4)])
    assert an.speed_by_size(snap([2.0], t=0.1), LAB) == []  # nobody in the test section


def test_a_rock_that_leaves_through_the_wall_is_not_production_at_the_mouth():
    m_p = 2650.0 * math.pi / 6 * 0.014**3
    # rock 0 leaves through the mouth; rock 1 goes out through a hole 2 m up (outside the radius), rock 2
    # vanishes there (removed in the hole's channel); rock 3 is removed just after passing the mouth
    t0 = snap([0.02, 2.0, 2.0, 0.01], x=[-0.053, 0.05, 0.05, -0.053], w=[-0.5] * 4, t=0.0)
    t1 = snap([-0.01, 2.0], x=[-0.053, 0.09], w=[-0.5, 0.0], t=0.05)
    t1 = t1.set_column(0, "id", pa.array(np.array([0, 1], dtype=np.uint64)))
    out = an.mouth_outflow(pa.concat_tables([t0, t1]), LAB)
    assert out.cumulative_kg.tolist() == pytest.approx([2 * m_p])  # rocks 0 and 3 only
