"""Dominant frequency, RMS and peak of sampled signals."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sled_ros.analysis.spectrum import channel_stats, dominant_frequency, peak, rms


@settings(max_examples=60, deadline=None)
@given(freq=st.floats(2.0, 200.0), phase=st.floats(0, 2 * np.pi), amplitude=st.floats(1e-6, 1e6),
       offset=st.floats(-10, 10))
def test_clean_sinusoid_on_a_2s_window_within_0_02_hz(freq, phase, amplitude, offset):
    t = np.arange(2000) / 1000.0
    signal = offset * amplitude + amplitude * np.sin(2 * np.pi * freq * t + phase)
    assert dominant_frequency(signal, 1000.0) == pytest.approx(freq, abs=0.02)


def test_strongest_of_two_tones_and_a_trend_wins():
    t = np.arange(4000) / 1000.0
    signal = 3 * np.sin(2 * np.pi * 15.9 * t) + np.sin(2 * np.pi * 23.4 * t) + 50 * t
    assert dominant_frequency(signal, 1000.0) == pytest.approx(15.9, abs=0.02)


def test_band_limits():
    t = np.arange(4000) / 1000.0
    signal = 3 * np.sin(2 * np.pi * 15.9 * t) + np.sin(2 * np.pi * 140.0 * t)
    assert dominant_frequency(signal, 1000.0, f_min=100.0) == pytest.approx(140.0, abs=0.02)


def test_flat_or_too_short_signals_have_no_frequency():
    assert np.isnan(dominant_frequency(np.zeros(1000), 1000.0))
    assert np.isnan(dominant_frequency(np.full(1000, 5.0), 1000.0))
    assert np.isnan(dominant_frequency(np.ones(3), 1000.0))


def test_rms_and_peak():
    t = np.arange(10000) / 1000.0
    signal = 2.0 * np.sin(2 * np.pi * 10 * t)
    assert rms(signal) == pytest.approx(2.0 / np.sqrt(2), rel=1e-3)
    assert peak(-signal) == pytest.approx(2.0, rel=1e-6)
    assert set(channel_stats(signal, 1000.0)) == {'dominant_hz', 'peak', 'rms'}


def test_the_spectrogram_puts_a_sinusoids_power_at_its_frequency():
    """A 40-Hz sinusoid of amplitude 3: its bin holds 3^2 / 2 in every segment (Hann window)."""
    from sled_ros.analysis.spectrum import spectrogram
    t = np.arange(5000) / 1000.0
    freqs, _, power = spectrogram(3.0 * np.sin(2 * np.pi * 40.0 * t), 1000.0, 1000, 250)
    assert power[np.argmin(np.abs(freqs - 40.0))] == pytest.approx(np.full(power.shape[1], 4.5), rel=1e-3)


@pytest.mark.parametrize('n', [301, 400, 1001])
@pytest.mark.parametrize('power', [2, 3, 4])
def test_a_spectrum_falling_from_below_the_band_gives_its_edge_never_less(n, power):
    """A slow drift (a 2-s run's yaw, say): the largest magnitude in the band is at its lower edge,
    2 rate / N; the refinement once moved it below the band, to negative frequencies too."""
    rate = 200.0
    t = np.arange(n) / rate
    assert dominant_frequency(t ** power, rate) >= 2 * rate / n
