"""The shock response spectrum against single-degree-of-freedom oscillators integrated by
scipy, and against the known shape of a half-sine pulse's SRS."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sled_ros.analysis.srs import octave_frequencies, shock_response_spectrum

PEAK, DURATION, FS = 100.0, 0.011, 20000.0  # a 100 m/s^2, 11 ms half-sine sampled at 20 kHz


def half_sine(record_s=0.2):
    t = np.arange(int(record_s * FS)) / FS  # zeros after the pulse: the residual response counts
    return t, np.where(t <= DURATION, PEAK * np.sin(np.pi * t / DURATION), 0.0)


def oscillator_peaks(fn, q, t_eval):
    """(largest, most negative) absolute acceleration of an oscillator at fn under the pulse,
    by solve_ivp on z'' + 2 zeta w z' + w^2 z = -base'' (z relative to the base), at t_eval."""
    zeta, w = 1 / (2 * q), 2 * np.pi * fn

    def rhs(t, s):
        base = PEAK * np.sin(np.pi * t / DURATION) if t <= DURATION else 0.0
        return [s[1], -base - 2 * zeta * w * s[1] - w**2 * s[0]]

    pulse = solve_ivp(rhs, (0, DURATION), [0, 0], method='DOP853', rtol=1e-11, atol=1e-14, dense_output=True)
    free = solve_ivp(rhs, (DURATION, t_eval[-1]), pulse.y[:, -1], method='DOP853', rtol=1e-11, atol=1e-14,
                     dense_output=True)
    z = np.where(t_eval <= DURATION, pulse.sol(np.minimum(t_eval, DURATION)), free.sol(np.maximum(t_eval, DURATION)))
    absolute = -(2 * zeta * w * z[1] + w**2 * z[0])
    return absolute.max(), absolute.min()


@pytest.mark.parametrize('fn', [5.0, 20.0, 60.0, 91.0, 150.0, 400.0, 1000.0, 3000.0])
def test_each_oscillator_agrees_with_an_independent_integration(fn):
    t, pulse = half_sine()
    spectrum = shock_response_spectrum(pulse, FS, [fn], q=10.0)
    # at the same instants (peaks between samples are not the point), the record and the
    # free response after it: 1.5 periods of the oscillator, the docs' residual
    t = np.arange(len(t) + int(np.ceil(1.5 * FS / fn))) / FS
    high, low = oscillator_peaks(fn, 10.0, t)
    assert spectrum.positive[0] == pytest.approx(high, rel=2e-3)
    assert spectrum.negative[0] == pytest.approx(-low, rel=2e-3)


def test_the_half_sine_spectrum_has_its_known_shape():
    """Q 10: the peak, about 1.6 to 1.8 times the pulse's, lies near 1 / T; far above, the
    oscillators follow the base (the SRS tends to the pulse's peak); far below, the response
    grows with frequency (about 4 peak fn T: the velocity change times w)."""
    t, pulse = half_sine()
    frequencies = octave_frequencies(2.0, FS / 5, 12)
    spectrum = shock_response_spectrum(pulse, FS, frequencies, q=10.0)
    at_inverse_t = np.interp(1 / DURATION, frequencies, spectrum.maximax)
    assert 1.5 * PEAK < at_inverse_t < 1.8 * PEAK
    assert 1.6 * PEAK < spectrum.maximax.max() < 1.8 * PEAK
    assert 0.5 / DURATION < frequencies[np.argmax(spectrum.maximax)] < 1.2 / DURATION
    assert spectrum.maximax[-1] == pytest.approx(PEAK, rel=0.03)
    low = frequencies[0]
    assert spectrum.maximax[0] == pytest.approx(4 * PEAK * low * DURATION, rel=0.1)


def test_the_spectrum_is_linear_and_its_sides_swap_with_the_sign():
    t, pulse = half_sine()
    frequencies = [10.0, 100.0, 1000.0]
    one = shock_response_spectrum(pulse, FS, frequencies)
    assert shock_response_spectrum(3 * pulse, FS, frequencies).maximax == pytest.approx(3 * one.maximax, rel=1e-12)
    flipped = shock_response_spectrum(-pulse, FS, frequencies)
    assert flipped.positive == pytest.approx(one.negative, rel=1e-12)
    assert flipped.negative == pytest.approx(one.positive, rel=1e-12)


def test_twelfth_octave_frequencies():
    f = octave_frequencies(5.0, 200.0, 12)
    assert f[0] == 5.0
    assert f[-1] <= 200.0 < f[-1] * 2 ** (1 / 12)
    assert np.diff(np.log2(f)) == pytest.approx(np.full(len(f) - 1, 1 / 12))
    assert len(f) == 64


@pytest.mark.parametrize('bad, reason', [(dict(frequencies_hz=[0.0]), 'frequencies must lie in'),
                                         (dict(frequencies_hz=[FS / 2]), 'frequencies must lie in'),
                                         (dict(q=0.5), 'Q must be more than 0.5'),
                                         (dict(frequencies_hz=[]), 'frequencies must lie in'),
                                         (dict(accel=np.ones(1)), 'at least two samples'),
                                         (dict(accel=np.array([0.0, np.nan, 1.0])), 'NaN or inf')])
def test_bad_input_is_refused_with_a_reason(bad, reason):
    args = dict(accel=np.ones(10), fs=FS, frequencies_hz=[100.0], q=10.0) | bad
    with pytest.raises(ValueError, match=reason):
        shock_response_spectrum(**args)


def test_a_record_that_starts_in_a_steady_acceleration_gets_no_step():
    """A sled already at 8 g when the record begins: the steady 78.5 m/s^2 is not a shock, so
    the spectrum is that of the vibration on top of it; with keep_static the oscillators read
    the steady level too, still without a step (far above the vibration: 78.5 + its amplitude)."""
    t = np.arange(int(0.5 * FS)) / FS
    vibration = 5.0 * np.sin(2 * np.pi * 40.0 * t)
    frequencies = [10.0, 40.0, 400.0, 3000.0]
    alone = shock_response_spectrum(vibration, FS, frequencies)
    riding = shock_response_spectrum(78.5 + vibration, FS, frequencies)
    assert riding.maximax == pytest.approx(alone.maximax, rel=1e-9)
    kept = shock_response_spectrum(78.5 + vibration, FS, frequencies, keep_static=True)
    assert kept.positive[-1] == pytest.approx(78.5 + 5.0, rel=0.01)
    assert kept.negative[-1] == 0.0  # never below zero: 78.5 - 5 at the least


def test_the_residual_after_a_record_counts():
    """A record that ends with its pulse: a 5-Hz oscillator has barely moved by then; its
    peak comes in the free response after, which the independent integration finds too."""
    t, pulse = half_sine(record_s=DURATION + 2 / FS)  # the last sample is the pulse's end, 0
    spectrum = shock_response_spectrum(pulse, FS, [5.0])
    after = np.arange(len(t) + int(np.ceil(1.5 * FS / 5.0))) / FS
    high, low = oscillator_peaks(5.0, 10.0, after)
    assert spectrum.maximax[0] == pytest.approx(max(high, -low), rel=2e-3)
    within_high, within_low = oscillator_peaks(5.0, 10.0, t)
    assert spectrum.maximax[0] > 2 * max(within_high, -within_low)  # most of it is the residual


def test_pseudo_velocity_is_the_maximax_over_omega():
    t, pulse = half_sine()
    spectrum = shock_response_spectrum(pulse, FS, [10.0, 100.0])
    assert spectrum.pseudo_velocity == pytest.approx(spectrum.maximax / (2 * np.pi * np.array([10.0, 100.0])))
