"""A station's shock response spectrum from a bag: its record read and checked (the axis the run
has, enough samples, a band below Nyquist, no NaN), the spectrum, where the bag is cut short, and
the plot (no ROS).

    result = station_srs('bags/run', 'payload', 'vertical')     # what `sled srs --json` prints
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..bag import Bag
from ..model.channels import STATION_AXES as SRS_AXES
from ..model.units import ConfigError
from ..outputs import PLOT_SUFFIXES, check_output
from .recorded import read_station, recorded_model
from .srs import octave_frequencies, shock_response_spectrum
from .srs_conventions import FMAX_OF_RATE, FMIN_HZ, MAX_PER_OCTAVE, PER_OCTAVE, Q
from .summary import sample_rate



def station_srs(bag: str | Path, station: str, axis: str = 'lateral', q: float = Q, fmin: float = FMIN_HZ,
                fmax: float | None = None, per_octave: int = PER_OCTAVE, plot: str | Path | None = None,
                keep_static: bool = False, pseudo_velocity: bool = False) -> dict[str, Any]:
    """sled_ros.api.srs: its parameters and result."""

    if axis not in SRS_AXES:
        raise ConfigError(f'axis must be one of {", ".join(SRS_AXES)}, not {axis!r}')
    if plot:
        check_output(plot, PLOT_SUFFIXES, 'plot')
    t, accel = read_station(bag, station)
    model = recorded_model(bag)
    if (axis, model) in (('vertical', 'lateral'), ('lateral', 'vertical')):
        raise ConfigError(f'{bag}: the run is of model {model}: it has no {axis} motion to take an SRS of')
    spectrum, fs = record_srs(t, accel, axis, f'{bag}: /sled/imu/{station}', q, fmin, fmax, per_octave, keep_static)
    result = {'station': station, 'axis': axis, 'q': q, 'samples': len(t), 'rate_hz': fs, 'keep_static': keep_static,
              'cut_short': Bag(bag).cut_short(),
              'frequencies_hz': spectrum.frequencies_hz.tolist(), 'maximax': spectrum.maximax.tolist(),
              'positive': spectrum.positive.tolist(), 'negative': spectrum.negative.tolist()}
    if pseudo_velocity:
        result['pseudo_velocity'] = spectrum.pseudo_velocity.tolist()
    if plot:
        from . import plot as plots
        title = f'{bag}: shock response spectrum, Q {q:g}, 1/{per_octave} octave'
        draw = plots.plot_tripartite if pseudo_velocity else plots.plot_srs
        result['plot'] = str(draw({f'{station}, {axis}': spectrum}, plot, title))
    return result


def record_srs(t: np.ndarray, accel: np.ndarray, axis: str, source: str, q: float = Q, fmin: float = FMIN_HZ,
               fmax: float | None = None, per_octave: int = PER_OCTAVE, keep_static: bool = False):
    """(the SRS, the sample rate [Hz]) of one axis of a station's record (t [s], accel (n, 3)
    in body axes), checked as `sled srs` checks it; ConfigError naming `source` for a record or
    an argument it cannot be taken of."""
    if len(t) < 3:
        raise ConfigError(f'{source} has {len(t)} samples; an SRS needs more')
    fs = sample_rate(t)
    fmax = fmax if fmax is not None else fs * FMAX_OF_RATE
    if not (0 < fmin <= fmax < fs / 2):
        raise ConfigError(f'need 0 < fmin ({fmin:g}) <= fmax ({fmax:g}) < half the sample rate ({fs / 2:g} Hz)')
    if not q > 0.5:
        raise ConfigError(f'q must be more than 0.5, not {q:g}')
    if not 1 <= per_octave <= MAX_PER_OCTAVE:
        raise ConfigError(f'per_octave must be from 1 to {MAX_PER_OCTAVE}, not {per_octave}')
    signal = accel[:, SRS_AXES.index(axis)]
    bad = ~np.isfinite(signal)
    if bad.any():  # a filter's response carries a NaN into every later output
        raise ConfigError(f'{source}: {int(bad.sum())} of {len(t)} {axis} samples are NaN or inf (the '
                          f'first at {t[np.argmax(bad)]:.6f} s): an SRS needs every sample')
    return shock_response_spectrum(signal, fs, octave_frequencies(fmin, fmax, per_octave), q,
                                   keep_static=keep_static), fs


def spectrum_frequencies(rate_hz: float) -> np.ndarray:
    """The natural frequencies [Hz] of `sled srs`'s defaults for a record at rate_hz."""
    return octave_frequencies(FMIN_HZ, rate_hz * FMAX_OF_RATE, PER_OCTAVE)


def run_spectra(stamps_ns: np.ndarray, outputs: dict[str, np.ndarray], axes: tuple[str, ...]
                ) -> tuple[np.ndarray, np.ndarray]:
    """The maximax spectra of a run's stations as `sled srs` gives them from its bag, with its
    defaults (record_srs): (natural frequencies [Hz], (stations, axes, frequencies) [m/s^2]),
    from the stamps [ns] and each station's accelerometer output ((n, 3), body axes); NaN for a
    record `sled srs` refuses (too short, NaN)."""
    t = np.asarray(stamps_ns) / 1e9
    frequencies = spectrum_frequencies(sample_rate(t)) if len(t) >= 3 else np.zeros(0)
    out = np.full((len(outputs), len(axes), len(frequencies)), np.nan)
    for i, (station, accel) in enumerate(outputs.items()):
        for j, axis in enumerate(axes):
            try:
                out[i, j] = record_srs(t, accel, axis, station)[0].maximax
            except ConfigError:
                pass  # (left NaN: not a spectrum an environment is made of)
    return frequencies, out
