"""A quantity's distribution over an ensemble of runs: mean, spread and quantiles, each with a
bootstrap 95 % interval, and how many more runs an interval needs (no ROS; numpy, scipy).

    stats = describe(peaks, seed=0)       # {'mean': {'value', 'ci95', 'se'}, 'std': ..., 'p95': ...}
    more = runs_needed(stats['p95'], len(peaks), 0.05)   # runs still to do for p95 within +-5 %

Nothing is assumed of the distribution's shape. The mean's and the standard deviation's
intervals are BCa bootstrap intervals (scipy.stats.bootstrap, BOOTSTRAP_RESAMPLES resamples
of the runs, seeded). A quantile's is the distribution-free one of order statistics: the
i-th and j-th smallest runs, i and j from the binomial distribution of the number of runs
below the quantile, so that it holds the true quantile with at least 95 % probability. A
bootstrap interval of a tail quantile holds it less often than it says at these ensemble
sizes (measured on a half-normal p95, 50 repetitions: 74 % to 92 % at 64 and 100 runs);
where there are too few runs to bound a quantile from above (p95 under about 120 runs, p99
under about 600), its interval reaches the largest run and says so (`open`).
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

STATISTICS = ('mean', 'std', 'p50', 'p95', 'p99')
QUANTILES = {'p50': 0.50, 'p95': 0.95, 'p99': 0.99}
BOOTSTRAP_RESAMPLES = 2000
CONFIDENCE = 0.95


def statistic(name: str, values: np.ndarray, axis: int = -1) -> np.ndarray:
    """One of STATISTICS of `values` along `axis` (the quantiles by numpy's default, linear)."""
    if name == 'mean':
        return np.mean(values, axis=axis)
    if name == 'std':
        return np.std(values, axis=axis, ddof=1)
    return np.quantile(values, QUANTILES[name], axis=axis)


def describe(values, seed: int = 0) -> dict[str, dict[str, Any]]:
    """{statistic: {'value', 'ci95': [lo, hi], 'se'}} of the finite values, for STATISTICS.

    With one finite value nothing is bounded: every interval is [nan, nan], `open`, and the
    standard deviation nan. With all values equal, an interval is the value itself and its
    standard error 0 (nothing varies to resample). Where the bootstrap cannot make an interval
    of a few runs, it is [nan, nan].
    """
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if len(x) < 2:
        value = float(x[0]) if len(x) else math.nan
        return {name: {'value': math.nan if name == 'std' else value, 'ci95': [math.nan, math.nan], 'se': math.nan,
                       'open': True} for name in STATISTICS}
    out = {}
    rng = np.random.default_rng(seed)
    degenerate = float(np.ptp(x)) == 0.0
    for name in STATISTICS:
        value = float(statistic(name, x))
        if degenerate:
            out[name] = {'value': value, 'ci95': [value, value], 'se': 0.0}
        elif name in QUANTILES:
            out[name] = {'value': value, **quantile_interval(np.sort(x), QUANTILES[name])}
        else:
            from scipy.stats import bootstrap
            with warnings.catch_warnings(), np.errstate(all='ignore'):  # a few runs: nan, said as such
                warnings.simplefilter('ignore')
                res = bootstrap((x,), lambda v, axis=-1, n=name: statistic(n, v, axis),
                                n_resamples=BOOTSTRAP_RESAMPLES, confidence_level=CONFIDENCE, method='BCa', rng=rng,
                                vectorized=True)
            out[name] = {'value': value, 'ci95': [float(res.confidence_interval.low),
                                                  float(res.confidence_interval.high)],
                         'se': float(res.standard_error)}
    return out


def quantile_interval(x_sorted: np.ndarray, q: float) -> dict[str, Any]:
    """The order-statistic interval of the q-quantile: {'ci95': [lo, hi], 'se', 'open'}; `se` is
    the interval's width over 2 x 1.96 (a normal's), `open` when too few runs bound it above
    (hi is then the largest run) or below."""
    from scipy.stats import binom
    n = len(x_sorted)
    alpha = 1 - CONFIDENCE
    low = int(binom.ppf(alpha / 2, n, q))  # the low-th smallest (1-based): P(fewer below) < alpha / 2
    high = int(binom.ppf(1 - alpha / 2, n, q)) + 1
    lo, hi = float(x_sorted[max(low, 1) - 1]), float(x_sorted[min(high, n) - 1])
    return {'ci95': [lo, hi], 'se': (hi - lo) / (2 * 1.959964), 'open': low < 1 or high > n}


def relative_half_width(stat: dict[str, Any]) -> float:
    """Half the interval's width relative to the value (inf for a value of 0 with a width)."""
    lo, hi = stat['ci95']
    half = (hi - lo) / 2
    if half == 0:
        return 0.0
    return half / abs(stat['value']) if stat['value'] else math.inf


def runs_needed(stat: dict[str, Any], runs: int, within: float) -> int | None:
    """Runs still needed, beyond `runs`, for the interval to come within +-`within` (relative)
    of its value, the interval narrowing as 1 / sqrt(runs); None where there is no interval
    to narrow (too few runs)."""
    if not all(math.isfinite(v) for v in stat['ci95']):
        return None
    width = relative_half_width(stat)
    if not math.isfinite(width):
        return -1 if runs else 0  # -1: no number of runs brings a width around 0 within a fraction of it
    total = math.ceil(runs * (width / within) ** 2)
    return max(0, total - runs)


def exceedance(values) -> tuple[np.ndarray, np.ndarray]:
    """(sorted values, probability of exceeding each): the empirical exceedance curve, the
    probability of the i-th smallest of n as 1 - i / (n + 1) (Weibull's plotting position)."""
    x = np.sort(np.asarray(values, dtype=float)[np.isfinite(values)])
    n = len(x)
    return x, 1.0 - np.arange(1, n + 1) / (n + 1)
