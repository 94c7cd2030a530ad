"""Seed-to-seed statistics of a study: the mean of a measure over seeds and its confidence interval.

A run of a chaotic granular flow is one draw: another seed (another random placement, another
feeder sequence) gives another mean speed, production or dispersion index. With ``n`` seeds of
one case, :func:`mean_interval` gives the mean, the sample standard deviation ``s`` and the
half-width ``t_{(1+level)/2, n-1} s / sqrt(n)`` of the two-sided confidence interval of the mean
(Student's t, the seeds taken as independent draws of a normal spread). :func:`exceeds_spread`
says whether a difference between two cases is larger than what the seeds alone give.

Student's t distribution function is evaluated in closed form for integer degrees of freedom
(Abramowitz and Stegun 1964, equations 26.7.3 and 26.7.4), and its quantile by bisection on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Optional


def t_two_sided(t: float, df: int) -> float:
    """``A(t | df) = P(|T| <= t)`` for Student's t with ``df`` (a positive integer) degrees of
    freedom (Abramowitz and Stegun 26.7.3 for odd, 26.7.4 for even ``df``)."""
    if int(df) != df or df < 1:
        raise ValueError(f"t_two_sided: df must be a positive integer, got {df!r}")
    df = int(df)
    if t <= 0.0:
        return 0.0
    theta = math.atan(t / math.sqrt(df))
    c2 = math.cos(theta) ** 2
    if df % 2 == 1:
        # (2/pi) [theta + sin(theta) (cos + 2/3 cos^3 + ... + (2 4 ... (df-3))/(1 3 ... (df-2)) cos^(df-2))]
        if df == 1:
            return 2.0 * theta / math.pi
        term = math.cos(theta)
        total = term
        for k in range(1, (df - 1) // 2):
            term *= c2 * (2 * k) / (2 * k + 1)
            total += term
        return 2.0 / math.pi * (theta + math.sin(theta) * total)
    # sin(theta) [1 + 1/2 cos^2 + (1 3)/(2 4) cos^4 + ... + (1 3 ... (df-3))/(2 4 ... (df-2)) cos^(df-2)]
    term = 1.0
    total = 1.0
    for k in range(1, df // 2):
        term *= c2 * (2 * k - 1) / (2 * k)
        total += term
    return math.sin(theta) * total


def t_quantile(p: float, df: int) -> float:
    """The ``p``-quantile (``0.5 <= p < 1``) of Student's t with ``df`` degrees of freedom: the
    ``x`` with ``P(T <= x) = p`` (for p = 0.975, the factor of a two-sided 95 % interval)."""
    if not 0.5 <= p < 1.0:
        raise ValueError(f"t_quantile: p must lie in [0.5, 1), got {p!r}")
    target = 2.0 * p - 1.0  # P(|T| <= x)
    lo, hi = 0.0, 1.0
    while t_two_sided(hi, df) < target:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if t_two_sided(mid, df) < target:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-13 * hi:
            break
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class MeanInterval:
    """The mean of one measure over ``n`` seeds, its sample standard deviation ``std`` and the
    half-width ``half_width`` of its two-sided ``level`` confidence interval (NaN below two seeds).
    ``n_missing`` counts the seeds whose value was NaN (e.g. no steady window found)."""

    mean: float
    half_width: float
    std: float
    n: int
    n_missing: int = 0
    level: float = 0.95

    @property
    def low(self) -> float:
        return self.mean - self.half_width

    @property
    def high(self) -> float:
        return self.mean + self.half_width

    def text(self, spec: str = ".3f", std: bool = False, empty: str = "-", missing: str = "without a steady window") -> str:
        """The interval for a table: ``mean ± half-width`` (and ``(s std)`` with ``std``),
        ``mean (1 seed)`` for one value, ``empty`` for none, and how many values were missing
        (``missing`` says why; only missing values: ``none`` and that reason)."""
        miss = f"; {self.n_missing} {missing}" if self.n_missing else ""
        if self.n == 0:
            return f"none: {self.n_missing} {missing}" if self.n_missing else empty
        if self.n == 1:
            return f"{format(self.mean, spec)} (1 seed{miss})"
        sd = f"s {format(self.std, spec)}" if std else ""
        tail = f" ({sd}{miss})" if sd else (f" ({miss[2:]})" if miss else "")
        return f"{format(self.mean, spec)} ± {format(self.half_width, spec)}{tail}"

    def contains(self, x: float) -> bool:
        """Whether ``x`` lies inside the interval (False while it is undefined)."""
        return not math.isnan(self.half_width) and self.low <= x <= self.high


def mean_interval(values: Iterable[Optional[float]], level: float = 0.95) -> MeanInterval:
    """Mean, standard deviation and ``level`` confidence interval of the mean of ``values`` (one
    per seed; None and NaN are left out and counted in ``n_missing``)."""
    if not 0.0 < level < 1.0:
        raise ValueError(f"mean_interval: level must lie in (0, 1), got {level!r}")
    vals, missing = [], 0
    for v in values:
        if v is None or math.isnan(float(v)):
            missing += 1
        else:
            vals.append(float(v))
    n = len(vals)
    if n == 0:
        return MeanInterval(math.nan, math.nan, math.nan, 0, missing, level)
    mean = math.fsum(vals) / n
    if n < 2:
        return MeanInterval(mean, math.nan, math.nan, 1, missing, level)
    std = math.sqrt(math.fsum((v - mean) ** 2 for v in vals) / (n - 1))
    half = t_quantile(0.5 + 0.5 * level, n - 1) * std / math.sqrt(n)
    return MeanInterval(mean, half, std, n, missing, level)


def exceeds_spread(difference: float, spread: MeanInterval, runs_a: int = 1, runs_b: int = 1) -> Optional[bool]:
    """Whether a difference between the means of two cases, run with ``runs_a`` and ``runs_b``
    seeds, is larger than the seeds alone explain: ``|difference| > t s sqrt(1/runs_a + 1/runs_b)``
    with the seed-to-seed standard deviation ``s`` and the t factor of ``spread`` (its level and
    ``n - 1`` degrees of freedom; the two cases taken to share that spread). None while
    ``spread`` has fewer than two seeds."""
    if spread.n < 2 or math.isnan(spread.std):
        return None
    t = t_quantile(0.5 + 0.5 * spread.level, spread.n - 1)
    return abs(difference) > t * spread.std * math.sqrt(1.0 / runs_a + 1.0 / runs_b)


__all__ = ["t_two_sided", "t_quantile", "MeanInterval", "mean_interval", "exceeds_spread"]
