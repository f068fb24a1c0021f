"""What `sled analyze` and `sled demo` report about a recorded run."""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from ..model.profile import COAST_THRESHOLD, PHASE_NAMES, thrust_surplus
from .linear import lateral_analysis
from .modal import vertical_modes
from .srs import octave_frequencies, shock_response_spectrum
from .summary import sample_rate, summarize, summarize_by_phase

SRS_FMIN_HZ = 5.0


def phases_from_accel(accel: np.ndarray) -> np.ndarray:
    """Phase codes from the recorded dU/dt: accelerate, coast, brake (as for measured profiles)."""
    return np.where(accel > COAST_THRESHOLD, 0, np.where(accel < -COAST_THRESHOLD, 2, 1))


def predicted(cfg: Mapping, speed: float, accel: float) -> dict[str, Any]:
    thrust = thrust_surplus(cfg, speed, accel)
    result = lateral_analysis(cfg, speed, thrust)
    return {'speed': speed, 'thrust': thrust, 'stable': result.stable, 'reason': result.reason,
            'modes': [{'frequency_hz': m.frequency_hz, 'damping_per_s': m.damping_per_s} for m in result.modes]}


def analyze(run) -> dict[str, Any]:
    """Per channel the dominant frequency, peak and RMS, overall and per phase, and the
    linear predictions of the recorded configuration at each phase's mean speed and thrust."""
    tel, cfg = run.telemetry, run.config
    accel = tel.get('accel', np.zeros(len(tel['t'])))
    phase = phases_from_accel(np.nan_to_num(accel))
    report = {'bag': str(run.path), 'complete': run.complete, 'model': run.model, 'rate_hz': run.rate_hz,
              'samples': len(tel['t']), 'duration_s': float(tel['t'][-1] - tel['t'][0]) if len(tel['t']) else 0.0,
              'configurations': len(run.configs), 'channels': summarize(tel, run.rate_hz),
              'phases': summarize_by_phase(tel, phase, run.rate_hz), 'predicted': {}}
    if 'u' in tel:
        for code, name in enumerate(PHASE_NAMES[:3]):
            mask = phase == code
            if mask.any():
                report['predicted'][name] = predicted(cfg, float(np.nanmean(tel['u'][mask])),
                                                      float(np.nanmean(accel[mask])))
    report['predicted']['vertical_modes_hz'] = [m.frequency_hz for m in vertical_modes(cfg)]
    report['stations'] = {name: station_spectra(t, accel) for name, (t, accel) in run.stations.items() if len(t) > 2}
    return report


def station_spectra(t: np.ndarray, accel: np.ndarray, q: float = 10.0, per_octave: int = 12) -> dict[str, Any]:
    """A station's maximax SRS on its lateral and vertical axes (Q 10, 1/12 octave, 5 Hz to a
    fifth of the sample rate), each with its peak and where it is."""
    fs = sample_rate(t)
    frequencies = octave_frequencies(SRS_FMIN_HZ, fs / 5, per_octave)
    out: dict[str, Any] = {'q': q}
    for axis, column in (('lateral', 1), ('vertical', 2)):
        maximax = shock_response_spectrum(accel[:, column], fs, frequencies, q).maximax
        top = int(np.argmax(maximax))
        out[axis] = {'frequencies_hz': frequencies.tolist(), 'maximax': maximax.tolist(),
                     'peak': float(maximax[top]), 'peak_hz': float(frequencies[top])}
    return out


def format_channels(channels: Mapping[str, Mapping[str, float]]) -> str:
    """The per-channel table of dominant frequency, peak and RMS."""
    lines = [f'  {"channel":<15}{"dominant [Hz]":>14}{"peak":>14}{"rms":>14}']
    for name, stats in channels.items():
        unit = 'rad' if name in ('yaw', 'pitch') else 'N'
        lines.append(f'  {name:<15}{stats["dominant_hz"]:>14.3f}{stats["peak"]:>10.4g} {unit:<3}{stats["rms"]:>10.4g} {unit}')
    return '\n'.join(lines)


def format_report(report: Mapping[str, Any]) -> str:
    lines = [f'{report["bag"]}: {report["samples"]} samples, {report["duration_s"]:.2f} s at {report["rate_hz"]:g} Hz, '
             f'model {report["model"]}' + ('' if report['complete'] else ' (cut short: read as far as it goes)'),
             'overall', format_channels(report['channels'])]
    for phase, channels in report['phases'].items():
        lines += [f'{phase}: dominant frequency [Hz] per channel',
                  '  ' + ', '.join(f'{name} {stats["dominant_hz"]:.2f}' for name, stats in channels.items())]
    for phase, pred in report['predicted'].items():
        if phase == 'vertical_modes_hz':
            lines.append('vertical natural frequencies [Hz]: ' + ', '.join(f'{f:.2f}' for f in pred))
        else:
            modes = ', '.join(f'{m["frequency_hz"]:.2f} Hz ({m["damping_per_s"]:.3f} 1/s)' for m in pred['modes'])
            state = 'stable' if pred['stable'] else f'UNSTABLE ({pred["reason"]})'
            lines.append(f'linear prediction, {phase} (U {pred["speed"]:.1f} m/s, T* {pred["thrust"]:.0f} N): {modes}; {state}')
    for name, srs in report.get('stations', {}).items():
        lines.append(f'station {name}: maximax SRS (Q {srs["q"]:g}) peaks, lateral {srs["lateral"]["peak"]:.4g} m/s^2 '
                     f'at {srs["lateral"]["peak_hz"]:.3g} Hz, vertical {srs["vertical"]["peak"]:.4g} m/s^2 at '
                     f'{srs["vertical"]["peak_hz"]:.3g} Hz')
    return '\n'.join(lines)
