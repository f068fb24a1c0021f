"""Frequency content of sampled signals: dominant frequency, RMS and peak, spectrogram."""

from __future__ import annotations

import functools

import numpy as np

ZERO_PAD = 4  # FFT length >= 4 x the window: the peak is then well inside a parabola


def dominant_frequency(signal: np.ndarray, rate_hz: float, f_min: float | None = None,
                       f_max: float | None = None) -> float:
    """Frequency [Hz] of the largest spectral peak of `signal` sampled at `rate_hz`.

    The signal is detrended (linear) and Hann-windowed; the peak of its zero-padded
    spectrum is refined by a parabola through the log magnitudes of the three bins around
    it (sub-bin accuracy: within 0.02 Hz on a 2-s window of a clean sinusoid). Frequencies
    below f_min (default: two resolution bins, 2 rate / N) are ignored; a maximum at an edge of
    that band (a spectrum falling from below f_min) is that edge's bin, unrefined, so the result
    is never outside the band. NaN for a signal with no variation or fewer than 4 samples.
    """
    x = np.asarray(signal, dtype=float)
    n = len(x)
    if n < 4:
        return float('nan')
    t = np.arange(n) - (n - 1) / 2.0  # least-squares line through the samples, removed
    x = x - x.mean() - t * (t @ x) / (t @ t)
    if not np.any(np.abs(x) > 1e-12 * max(1.0, np.abs(signal).max())):
        return float('nan')
    nfft = 1 << int(np.ceil(np.log2(n * ZERO_PAD)))
    mag = np.abs(np.fft.rfft(x * _hann(n), nfft))
    df = rate_hz / nfft
    lo = int(np.ceil((2 * rate_hz / n if f_min is None else f_min) / df))
    hi = len(mag) - 1 if f_max is None else min(len(mag) - 1, int(f_max / df))
    if hi - lo < 2:
        return float('nan')
    k = lo + int(np.argmax(mag[lo:hi + 1]))
    if k <= lo or k >= hi or mag[k] == 0:  # at the band's edge: a slope into it, not a peak to refine
        return float(k * df)
    a, b, c = np.log(np.maximum(mag[k - 1:k + 2], 1e-300))
    denom = a - 2 * b + c
    delta = min(max(0.5 * (a - c) / denom, -0.5), 0.5) if denom < 0 else 0.0  # within its own bin
    return float((k + delta) * df)


@functools.lru_cache(maxsize=16)
def _hann(n: int) -> np.ndarray:
    return np.hanning(n)


def rms(signal: np.ndarray) -> float:
    x = np.asarray(signal, dtype=float)
    return float(np.sqrt(np.mean(x**2))) if len(x) else float('nan')


def peak(signal: np.ndarray) -> float:
    """Largest absolute value."""
    x = np.asarray(signal, dtype=float)
    return float(np.max(np.abs(x))) if len(x) else float('nan')


def channel_stats(signal: np.ndarray, rate_hz: float, settled: np.ndarray | None = None) -> dict[str, float]:
    """dominant_hz [Hz], peak and rms of a channel. The dominant frequency is taken over the
    `settled` samples only (a boolean mask: the record without its start-up transient; all
    of it if None); peak and RMS over the whole signal. Missing samples (NaN: a recording with
    gaps) are left out: peak and RMS over the samples present, the dominant frequency over the
    longest stretch without a gap (a spectrum needs evenly spaced samples; none are invented)."""
    x = np.asarray(signal, dtype=float)
    steady = x if settled is None else x[settled]
    present = np.isfinite(x)
    if not present.all():
        x, steady = x[present], longest_stretch(steady)
    return {'dominant_hz': dominant_frequency(steady, rate_hz), 'peak': peak(x), 'rms': rms(x)}


def longest_stretch(signal: np.ndarray) -> np.ndarray:
    """The longest run of consecutive finite samples of `signal` (empty if it has none)."""
    finite = np.concatenate([[False], np.isfinite(signal), [False]])
    edges = np.flatnonzero(np.diff(finite.astype(np.int8)))
    if not len(edges):
        return signal[:0]
    starts, ends = edges[::2], edges[1::2]
    i = int(np.argmax(ends - starts))
    return signal[starts[i]:ends[i]]


def spectrogram(signal: np.ndarray, rate_hz: float, segment: int, step: int
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(frequencies [Hz], segment centre times [s] from the first sample, power (frequencies x
    segments) [signal units^2]) of Hann-windowed, mean-removed segments of `segment` samples
    every `step`: each bin the power of a sinusoid at its frequency (amplitude^2 / 2), for a plot
    (numpy's FFT: scipy.signal's import costs more than the plot)."""
    x = np.asarray(signal, dtype=float)
    starts = np.arange(0, max(len(x) - segment, 0) + 1, step)
    frames = np.stack([x[s:s + segment] for s in starts]) if len(x) >= segment else x[None, :]
    frames = frames - frames.mean(axis=1, keepdims=True)
    window = np.hanning(frames.shape[1])
    spectra = np.abs(np.fft.rfft(frames * window, axis=1)) ** 2 * (2.0 / window.sum() ** 2)
    spectra[:, 0] /= 2.0
    return (np.fft.rfftfreq(frames.shape[1], 1.0 / rate_hz), (starts + frames.shape[1] / 2) / rate_hz,
            spectra.T)
