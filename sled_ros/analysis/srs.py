"""Shock response spectrum (SRS) of an acceleration record, as test engineers read it
(MIL-STD-810 Method 516, ISO 18431-4): the peak absolute acceleration of a bank of
single-degree-of-freedom oscillators (natural frequency fn, quality factor Q, damping
zeta = 1 / (2 Q)) whose base moves with the record.

Each oscillator is the ramp-invariant digital filter of Smallwood (1981): exact for an input
that is linear between samples, with, for the sample interval h, w = 2 pi fn,
wd = w sqrt(1 - zeta^2), E = exp(-zeta w h), K = wd h, C = E cos K, S = E sin K, S' = S / K:

    y[n] = (1 - S') x[n] + 2 (S' - C) x[n-1] + (E^2 - S') x[n-2] + 2 C y[n-1] - E^2 y[n-2]

(x the base acceleration, y the oscillator's absolute acceleration). `positive` is the
largest y, `negative` the largest -y, `maximax` the larger of the two.

Conventions, as a test engineer reads a shock:
- The static part is not a shock. A record starts where it starts (a sled already at 8 g, an
  accelerometer reading 1 g of gravity): the oscillators start at rest in that first level,
  so no step at t = 0 is invented; the spectrum is of the record less its first value.
  `keep_static` adds the first value back to every response (the oscillators then read it,
  as the accelerometer does), still with no step.
- The residual counts: after the record the oscillators ring on, the base held at its last
  level, for one and a half periods of the lowest natural frequency, and their peaks there
  are part of the maximax (primary and residual together).
- Pseudo-velocity is maximax / (2 pi fn) [m/s], the quantity of a tripartite plot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Spectrum:
    frequencies_hz: np.ndarray
    positive: np.ndarray  # [units of the record], the largest response of each oscillator
    negative: np.ndarray  # the largest negative response, as a positive number
    q: float

    @property
    def maximax(self) -> np.ndarray:
        return np.maximum(self.positive, self.negative)

    @property
    def pseudo_velocity(self) -> np.ndarray:
        """maximax / (2 pi fn) [m/s for a record in m/s^2]."""
        return self.maximax / (2.0 * np.pi * self.frequencies_hz)


RESIDUAL_PERIODS = 1.5  # the free response after the record, in periods of the lowest frequency


def octave_frequencies(fmin: float, fmax: float, per_octave: int = 12) -> np.ndarray:
    """fmin, fmin 2^(1/N), fmin 2^(2/N), ... up to fmax (N = per_octave) [Hz]."""
    if not (0 < fmin <= fmax) or per_octave < 1:
        raise ValueError(f'need 0 < fmin <= fmax and per_octave >= 1 (got {fmin}, {fmax}, {per_octave})')
    n = int(np.floor(per_octave * np.log2(fmax / fmin) + 1e-9))
    return fmin * 2.0 ** (np.arange(n + 1) / per_octave)


def smallwood_coefficients(fn: float, fs: float, q: float) -> tuple[np.ndarray, np.ndarray]:
    """(b, a) of the ramp-invariant absolute-acceleration filter of an oscillator at fn [Hz],
    sampled at fs [Hz], for lfilter."""
    zeta = 1.0 / (2.0 * q)
    w = 2.0 * np.pi * fn
    h = 1.0 / fs
    e = np.exp(-zeta * w * h)
    k = w * np.sqrt(1.0 - zeta**2) * h
    c, s = e * np.cos(k), e * np.sin(k)
    sp = s / k
    return np.array([1.0 - sp, 2.0 * (sp - c), e**2 - sp]), np.array([1.0, -2.0 * c, e**2])


def shock_response_spectrum(accel, fs: float, frequencies_hz, q: float = 10.0, keep_static: bool = False) -> Spectrum:
    """The SRS of `accel` (sampled at fs [Hz]) at each natural frequency, by the module's
    conventions (no step at the start, the residual included). Oscillators above fs / 2
    cannot be represented; a fifth of fs is the usual upper end (ten samples a cycle keep the
    filter within a fraction of a percent).

    Parameters
    ----------
    accel : array of n >= 2
        The base acceleration [m/s^2].
    fs : float
        Its sample rate [Hz].
    frequencies_hz : array
        Natural frequencies, in (0, fs / 2) [Hz].
    q : float
        Quality factor, more than 0.5.
    keep_static : bool
        Count the record's first level (gravity, a steady acceleration) in the response.

    Returns
    -------
    Spectrum
        positive, negative, maximax and pseudo_velocity at each frequency.
    """
    x = np.asarray(accel, dtype=float)
    f = np.asarray(frequencies_hz, dtype=float)
    if x.ndim != 1 or len(x) < 2:
        raise ValueError('the record must be one signal of at least two samples')
    if not np.all(np.isfinite(x)):
        raise ValueError('the record has NaN or inf samples: no response of them is a number')
    if q <= 0.5:
        raise ValueError(f'Q must be more than 0.5 (an underdamped oscillator), not {q}')
    if f.size == 0 or f.min() <= 0 or f.max() >= fs / 2:
        raise ValueError(f'frequencies must lie in (0, fs/2) = (0, {fs / 2:g}) Hz')
    static = x[0]
    residual = int(np.ceil(RESIDUAL_PERIODS * fs / f.min()))
    dynamic = np.concatenate([x - static, np.full(residual, x[-1] - static)])  # from rest; the base held after
    offset = static if keep_static else 0.0
    b, a = np.array([smallwood_coefficients(fn, fs, q) for fn in f]).transpose(1, 0, 2)
    highest, lowest = extremes(b, a, dynamic)
    return Spectrum(f, np.maximum(highest + offset, 0.0), np.maximum(-(lowest + offset), 0.0), float(q))


def extremes(b: np.ndarray, a: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(the largest, the smallest) output of each second-order filter (b[i], a[i], a[i][0] = 1,
    as lfilter takes them) over the signal x, from rest: the compiled loop of srs_kernel
    (scipy.signal.lfilter would cost a command 0.7 s of scipy.signal's import)."""
    from .srs_kernel import compiled
    coefficients = np.ascontiguousarray(np.concatenate([b, -a[:, 1:]], axis=1).T)
    out = np.empty((2, len(b)))
    compiled()(coefficients, np.ascontiguousarray(x, dtype=float), np.empty((2, len(b))), out)
    return out[0], out[1]
