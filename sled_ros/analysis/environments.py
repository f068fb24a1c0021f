"""A station's environment from an ensemble's shock response spectra, as the handbooks define it
(NASA-HDBK-7005, NASA-STD-7003A): the maximum predicted environment (MPE, P95/50) and P95/90 as
normal tolerance limits on the log of the spectra, beside the plain sample percentiles; a test
specification as the MPE plus a margin, and a straight-line envelope of it a lab can run. No ROS.

    env = environment(spectra)              # spectra: (runs, frequencies) maximax [m/s^2]
    env['mpe'], env['p95_90'], env['p50']   # one value a frequency each
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

MPE = (0.95, 0.50)  # P95/50: the 95th percentile, at 50 % confidence
HIGH = (0.95, 0.90)  # P95/90, where more margin is wanted
PERCENTILES = {'p2_5': 2.5, 'p50': 50.0, 'p95': 95.0, 'p97_5': 97.5}  # the sample's own
ENVELOPE_BREAKPOINTS = 5  # a spec's straight-line envelope: this many corners at most
# A run's spectrum is outside an ensemble's band when more than this fraction of its natural
# frequencies are: at any one frequency a new run of the same sled lies outside the P2.5-P97.5
# of 40 runs about 10 % of the time, so a spectrum of 65 frequencies nearly always has some.
SPECTRUM_OUTSIDE = 0.25


def tolerance_factor(n: int, p: float, confidence: float) -> float:
    """The one-sided normal tolerance factor k: with `confidence`, a fraction `p` of a normal
    population lies below mean + k sd of a sample of n, k = nct.ppf(confidence, n - 1,
    z_p sqrt(n)) / sqrt(n) (the noncentral t; NASA-HDBK-7005, 5.2.2)."""
    from scipy.stats import nct, norm
    if n < 2:
        raise ValueError(f'a tolerance limit needs 2 runs at least, not {n}')
    return float(nct.ppf(confidence, n - 1, norm.ppf(p) * math.sqrt(n)) / math.sqrt(n))


def tolerance_limit(spectra: np.ndarray, p: float, confidence: float) -> np.ndarray:
    """The normal tolerance limit of log10 of the spectra ((runs, frequencies), > 0), back in
    their unit: 10^(mean + k sd), each frequency on its own."""
    logs = np.log10(spectra)
    k = tolerance_factor(len(logs), p, confidence)
    return 10.0 ** (logs.mean(axis=0) + k * logs.std(axis=0, ddof=1))


def environment(spectra: np.ndarray) -> dict[str, np.ndarray]:
    """The environment of an ensemble's spectra ((runs, frequencies), each run's maximax):
    ``p2_5``, ``p50``, ``p95``, ``p97_5`` (sample percentiles, linear interpolation);
    ``log_mean`` (P50/50: the mean of the logs), ``mpe`` (P95/50) and ``p95_90`` (normal
    tolerance limits on the logs)."""
    spectra = np.asarray(spectra, dtype=float)
    out = {name: np.percentile(spectra, q, axis=0) for name, q in PERCENTILES.items()}
    out['log_mean'] = 10.0 ** np.log10(spectra).mean(axis=0)
    out['mpe'] = tolerance_limit(spectra, *MPE)
    out['p95_90'] = tolerance_limit(spectra, *HIGH)
    return out


def with_margin(level: np.ndarray, margin_db: float) -> np.ndarray:
    """A level raised by `margin_db` decibels (20 log10, as for an acceleration)."""
    return np.asarray(level, dtype=float) * 10.0 ** (margin_db / 20.0)


def envelope(frequencies_hz: np.ndarray, level: np.ndarray,
             breakpoints: int = ENVELOPE_BREAKPOINTS) -> tuple[np.ndarray, np.ndarray]:
    """A straight-line envelope, in log-log, of `level` over `frequencies_hz`: (corner
    frequencies [Hz], corner levels), at most `breakpoints` corners, the first and the last
    frequency among them. The corners are picked from the vertices of the upper hull of the
    log-log points (where the spectrum peaks and bends), one at a time, each the one that
    lowers the envelope most; for given corners the levels are those of the lowest envelope
    (the least mean log level over the frequencies, by linear programming) that encloses
    `level` at every frequency."""
    f, y = np.log10(np.asarray(frequencies_hz, float)), np.log10(np.asarray(level, float))
    candidates = _upper_hull(f, y)
    chosen = [candidates[0], candidates[-1]]
    best = _lowest_levels(f, y, f[chosen])
    while len(chosen) < min(breakpoints, len(candidates)):
        trials = [(c, _lowest_levels(f, y, f[sorted(chosen + [c])])) for c in candidates if c not in chosen]
        pick, levels = min(trials, key=lambda trial: trial[1][1])
        if levels[1] >= best[1] - 1e-12:
            break  # no corner lowers it further
        chosen, best = sorted(chosen + [pick]), levels
    corners = f[chosen]
    return 10.0 ** corners, 10.0 ** best[0] * (1.0 + 1e-12)  # (the logs' round trip: above, never a ulp below)


def _upper_hull(x: np.ndarray, y: np.ndarray) -> list[int]:
    """The indices of the upper convex hull's vertices of the points (x ascending)."""
    hull: list[int] = []
    for i in range(len(x)):
        while len(hull) >= 2 and ((x[hull[-1]] - x[hull[-2]]) * (y[i] - y[hull[-2]])
                                  - (y[hull[-1]] - y[hull[-2]]) * (x[i] - x[hull[-2]])) >= 0:
            hull.pop()
        hull.append(i)
    return hull


def _lowest_levels(f: np.ndarray, y: np.ndarray, corners: np.ndarray) -> tuple[np.ndarray, float]:
    """(the corners' log levels, the envelope's mean log level) of the lowest straight-line
    envelope through `corners` above every (f, y), in logs."""
    from scipy.optimize import linprog
    segment = np.clip(np.searchsorted(corners, f, side='right') - 1, 0, len(corners) - 2)
    w = (f - corners[segment]) / (corners[segment + 1] - corners[segment])
    rows = np.zeros((len(f), len(corners)))  # the envelope at each frequency, from the corners' levels
    rows[np.arange(len(f)), segment] = 1.0 - w
    rows[np.arange(len(f)), segment + 1] += w
    found = linprog(rows.mean(axis=0), A_ub=-rows, b_ub=-y, bounds=[(None, None)] * len(corners), method='highs')
    if not found.success:
        raise ValueError(f'no envelope found: {found.message}')
    levels = found.x + max(0.0, float(np.max(y - rows @ found.x)))  # (the solver's tolerance, closed)
    return levels, float(np.mean(rows @ levels))


def at(frequencies_hz: np.ndarray, corners_hz: np.ndarray, levels: np.ndarray) -> np.ndarray:
    """The straight-line (log-log) envelope through (corners_hz, levels) at frequencies_hz."""
    return 10.0 ** np.interp(np.log10(frequencies_hz), np.log10(corners_hz), np.log10(levels))


def axes_environments(spectra: np.ndarray, axes: Sequence[str], frequencies_hz: np.ndarray,
                      margin_db: float | None = None) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """A station's environment on each axis from its spectra ((runs, axes, frequencies)):
    ({axis: {statistic: [...]}, and with a margin `<axis>_envelope`: {corners_hz, levels}},
    the columns of its table: frequency_hz, then `<axis>.<statistic>`, with a margin also
    `<axis>.spec` (the MPE plus the margin) and `<axis>.envelope` (its envelope there))."""
    per: dict[str, Any] = {}
    columns: dict[str, np.ndarray] = {'frequency_hz': np.asarray(frequencies_hz)}
    for j, axis in enumerate(axes):
        env = environment(spectra[:, j])
        if margin_db is not None:
            env['spec'] = with_margin(env['mpe'], margin_db)
            corners, levels = envelope(frequencies_hz, env['spec'])
            env['envelope'] = at(frequencies_hz, corners, levels)
            per[f'{axis}_envelope'] = {'corners_hz': corners.tolist(), 'levels': levels.tolist()}
        per[axis] = {name: values.tolist() for name, values in env.items()}
        columns.update({f'{axis}.{name}': values for name, values in env.items()})
    return per, columns


def outside(spectrum: np.ndarray, low: np.ndarray, high: np.ndarray) -> dict[str, Any]:
    """Where a run's spectrum leaves the band [low, high]: the fraction of frequencies outside,
    the indices above and below, and whether that is more than SPECTRUM_OUTSIDE."""
    spectrum = np.asarray(spectrum, dtype=float)
    above, below = np.nonzero(spectrum > high)[0], np.nonzero(spectrum < low)[0]
    fraction = (len(above) + len(below)) / max(len(spectrum), 1)
    return {'fraction': fraction, 'above': above, 'below': below, 'outside': fraction > SPECTRUM_OUTSIDE}
