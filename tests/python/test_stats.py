"""Seed statistics (ifprs.stats) against published t tables and by their coverage."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ifprs import stats

# NIST/SEMATECH e-Handbook of Statistical Methods, section 1.3.6.7.2 (critical values of
# Student's t), upper-tail areas 0.025 and 0.05, printed to three decimals.
NIST_T = {
    1: (12.706, 6.314),
    2: (4.303, 2.920),
    3: (3.182, 2.353),
    4: (2.776, 2.132),
    5: (2.571, 2.015),
    6: (2.447, 1.943),
    8: (2.306, 1.860),
    10: (2.228, 1.812),
    15: (2.131, 1.753),
    20: (2.086, 1.725),
    30: (2.042, 1.697),
    100: (1.984, 1.660),
}


@pytest.mark.parametrize("df", sorted(NIST_T))
def test_t_quantiles_match_the_published_table(df):
    q975, q95 = NIST_T[df]
    # the table is rounded to three decimals: half a unit of its last place
    assert stats.t_quantile(0.975, df) == pytest.approx(q975, abs=5e-4)
    assert stats.t_quantile(0.95, df) == pytest.approx(q95, abs=5e-4)


def test_t_distribution_function_has_its_closed_forms_at_one_and_two_degrees():
    # df = 1 is the Cauchy distribution, df = 2 has A(t) = t / sqrt(2 + t^2)
    for t in (0.1, 1.0, 3.7, 40.0):
        assert stats.t_two_sided(t, 1) == pytest.approx(2.0 / math.pi * math.atan(t), rel=1e-14)
        assert stats.t_two_sided(t, 2) == pytest.approx(t / math.sqrt(2.0 + t * t), rel=1e-14)


def test_t_distribution_approaches_the_normal_one_for_many_degrees():
    # P(|Z| <= 1.959964) = 0.95 for the standard normal
    assert stats.t_two_sided(1.959964, 2000) == pytest.approx(0.95, abs=2e-4)


def test_interval_of_normal_samples_covers_the_true_mean_ninety_five_times_in_a_hundred():
    rng = np.random.default_rng(7)
    trials, n = 4000, 5
    hits = 0
    for _ in range(trials):
        iv = stats.mean_interval(rng.normal(3.0, 0.2, n))
        hits += iv.contains(3.0)
    # binomial standard error of the coverage at 0.95 over 4000 trials: 0.0034; 4 of them
    assert abs(hits / trials - 0.95) < 4 * math.sqrt(0.95 * 0.05 / trials)


def test_interval_leaves_out_missing_seeds_and_is_undefined_below_two():
    iv = stats.mean_interval([1.0, None, float("nan"), 3.0])
    assert (iv.n, iv.n_missing, iv.mean) == (2, 2, 2.0)
    assert iv.std == pytest.approx(math.sqrt(2.0))
    assert iv.half_width == pytest.approx(12.706 * math.sqrt(2.0) / math.sqrt(2.0), rel=1e-4)
    one = stats.mean_interval([5.0])
    assert one.mean == 5.0 and math.isnan(one.half_width) and not one.contains(5.0)
    assert stats.mean_interval([]).n == 0
    assert stats.exceeds_spread(1.0, one) is None


def test_bad_arguments_are_refused_with_the_argument_named():
    with pytest.raises(ValueError, match="df"):
        stats.t_quantile(0.975, 0)
    with pytest.raises(ValueError, match="p must"):
        stats.t_quantile(1.0, 3)
    with pytest.raises(ValueError, match="level"):
        stats.mean_interval([1.0, 2.0], level=95)


def test_a_difference_exceeds_the_spread_only_beyond_t_s_sqrt2():
    iv = stats.mean_interval([0.80, 0.84, 0.82, 0.86, 0.78])
    bound = stats.t_quantile(0.975, 4) * iv.std * math.sqrt(2.0)
    assert stats.exceeds_spread(1.01 * bound, iv) is True
    assert stats.exceeds_spread(-0.99 * bound, iv) is False
    # five seeds against five: the bound shrinks by sqrt(5)
    assert stats.exceeds_spread(1.01 * bound / math.sqrt(5.0), iv, 5, 5) is True


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=2, max_size=12),
    st.floats(-1e3, 1e3, allow_nan=False),
    st.floats(0.01, 100.0),
)
def test_interval_moves_and_scales_with_the_values(xs, shift, scale):
    a = stats.mean_interval(xs)
    b = stats.mean_interval([shift + scale * x for x in xs])
    tol = 1e-9 * (1.0 + abs(shift) + scale * max(abs(x) for x in xs))
    assert b.mean == pytest.approx(shift + scale * a.mean, abs=tol)
    assert b.half_width == pytest.approx(scale * a.half_width, abs=tol)
    assert a.low <= a.mean <= a.high


def test_an_interval_reads_as_mean_plus_minus_half_width_and_says_what_is_missing():
    iv = stats.mean_interval([1.0, 2.0, 3.0, None])
    half = stats.t_quantile(0.975, 2) * 1.0 / math.sqrt(3.0)
    assert iv.text(".2f") == f"2.00 ± {half:.2f} (1 without a steady window)"
    assert iv.text(".2f", std=True) == f"2.00 ± {half:.2f} (s 1.00; 1 without a steady window)"
    assert stats.mean_interval([4.0]).text(".1f") == "4.0 (1 seed)"
    assert stats.mean_interval([]).text(empty="not run") == "not run"
    assert stats.mean_interval([None]).text() == "none: 1 without a steady window"
    assert stats.mean_interval([1.0, None]).text(".1f", missing="without a burst") == "1.0 (1 seed; 1 without a burst)"
