"""What `sled analyze` and `sled demo` report about a recorded run."""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

import json

from ..model.channels import MOVED_AXES
from ..model.profile import COAST_THRESHOLD, PHASE_NAMES, VelocityProfile, thrust_surplus
from ..telemetry.completeness import WHOLE, describe_interruption
from ..telemetry.topics import INTERRUPTED_KEY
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
              'phases': summarize_by_phase(tel, phase, run.rate_hz), 'predicted': {},
              'missing': {topic: entry['missing'] for topic, entry in run.gaps.items() if entry['missing']},
              'gaps_checked': bool(run.gaps), 'cut_short': run.cut_short}
    if run.faults:  # injected telemetry faults: what the bag's telemetry suffered (/sled/faults)
        report['faults'] = fault_summary(run.faults)
    if INTERRUPTED_KEY in run.custom_data:  # the recording ended before the run: say how far it goes
        report['interrupted'] = {**json.loads(run.custom_data[INTERRUPTED_KEY]), 'run_s': _run_length(cfg)}
    if 'u' in tel:
        for code, name in enumerate(PHASE_NAMES[:3]):
            mask = phase == code
            speed, thrust_accel = tel['u'][mask], accel[mask]
            speed, thrust_accel = speed[np.isfinite(speed)], thrust_accel[np.isfinite(thrust_accel)]
            if len(speed) and len(thrust_accel):  # (a phase whose odometry or acceleration never came: none)
                report['predicted'][name] = predicted(cfg, float(speed.mean()), float(thrust_accel.mean()))
    if run.model != 'lateral':  # a run without the vertical model has no vertical motion to speak of
        report['predicted']['vertical_modes_hz'] = [m.frequency_hz for m in vertical_modes(cfg)]
    axes = MOVED_AXES[run.model]
    report['stations'] = {name: station_spectra(t, accel, axes=axes) for name, (t, accel) in run.stations.items()
                          if len(t) > 2}
    return report


def _run_length(cfg: Mapping) -> float | None:
    """The configured run's length [s] (None: its profile file is not on this machine)."""
    try:
        return VelocityProfile.from_config(cfg).duration
    except (OSError, ValueError):
        return None


def station_spectra(t: np.ndarray, accel: np.ndarray, q: float = 10.0, per_octave: int = 12,
                    axes: tuple[str, ...] = ('lateral', 'vertical')) -> dict[str, Any]:
    """A station's maximax SRS on its `axes` (Q 10, 1/12 octave, 5 Hz to a fifth of the sample
    rate), each with its peak and where it is."""
    fs = sample_rate(t)
    frequencies = octave_frequencies(SRS_FMIN_HZ, fs / 5, per_octave)
    out: dict[str, Any] = {'q': q}
    # a recording with gaps: each stretch between two gaps from rest, the maximax over them all
    stretches = [piece for piece in np.split(accel, np.flatnonzero(np.diff(t) > 1.5 / fs) + 1) if len(piece) > 2]
    for axis, column in (('lateral', 1), ('vertical', 2)):
        if axis not in axes:
            continue
        maximax = np.max([shock_response_spectrum(piece[:, column], fs, frequencies, q).maximax for piece in stretches],
                         axis=0)
        top = int(np.argmax(maximax))
        out[axis] = {'frequencies_hz': frequencies.tolist(), 'maximax': maximax.tolist(),
                     'peak': float(maximax[top]), 'peak_hz': float(frequencies[top])}
    return out


def format_channels(channels: Mapping[str, Mapping[str, float]]) -> str:
    """The per-channel table of dominant frequency, peak and RMS."""
    lines = [f'  {"channel":<15}{"dominant [Hz]":>14}{"peak":>14}{"rms":>14}']
    for name, stats in channels.items():
        unit = _unit(name)
        if stats['peak'] == 0:  # a slipper that never touched its rail: no frequency to give
            lines.append(f'  {name:<15}{"none":>14}{0:>10} {unit:<3}{0:>10} {unit}  '
                         + ('(no contact)' if unit == 'N' else '(no motion)'))
            continue
        lines.append(f'  {name:<15}{stats["dominant_hz"]:>14.3f}{stats["peak"]:>10.4g} {unit:<3}{stats["rms"]:>10.4g} {unit}')
    return '\n'.join(lines)


def fault_summary(events) -> dict[str, dict[str, dict]]:
    """{kind: {topic: {"count", "samples", "first_s"}}} of a run's /sled/faults events."""
    out: dict[str, dict[str, dict]] = {}
    for e in events:
        entry = out.setdefault(e['kind'], {}).setdefault(e['topic'], {'count': 0, 'samples': 0, 'first_s': None})
        entry['count'] += 1
        entry['samples'] += e['samples']
        first = e['start_ns'] / 1e9
        entry['first_s'] = first if entry['first_s'] is None else min(entry['first_s'], first)
    return out


def format_faults(summary: Mapping[str, Mapping[str, Mapping]]) -> str:
    """'faults injected (/sled/faults): dropout /sled/imu/nose 12 (340 samples, from 0.52 s); ...'"""
    parts = [f'{kind} {topic} {e["count"]} ({e["samples"]} samples, from {e["first_s"]:.3f} s)'
             for kind, by_topic in sorted(summary.items()) for topic, e in sorted(by_topic.items())]
    return ('faults injected (/sled/faults): ' + '; '.join(parts) + '; every figure is over the samples the bag '
            'holds, none bridged')


def format_missing(missing: Mapping[str, int], samples: int, checked: bool = False) -> list[str]:
    """The line that says a recording has gaps, and what the statistics are over; or, where its
    stamps were checked, that it is whole (completeness.verdict's words)."""
    if not missing:
        return [f'recorded: {WHOLE}'] if checked else []
    counts = ', '.join(f'{n} on {topic}' for topic, n in sorted(missing.items()))
    return [f'missing samples: {counts} (of {samples}); every figure below is over the samples present '
            '(sled bag info lists the gaps)']


def format_report(report: Mapping[str, Any]) -> str:
    lines = [f'{report["bag"]}: {report["samples"]} samples, {report["duration_s"]:.2f} s at {report["rate_hz"]:g} Hz, '
             f'model {report["model"]}' + ('' if report['complete'] else ' (cut short: read as far as it goes)'),
             *format_missing(report.get('missing', {}), report['samples'], report.get('gaps_checked', False))]
    if 'faults' in report:
        lines.append(format_faults(report['faults']))
    if 'interrupted' in report:
        lines.append(describe_interruption(report['interrupted'], report['interrupted']['run_s'])
                     + '; every figure below is of that part')
    lines += ['overall', format_channels(report['channels'])]
    for phase, channels in report['phases'].items():
        lines += [f'{phase}: dominant frequency [Hz] per channel',
                  '  ' + ', '.join(f'{name} {stats["dominant_hz"]:.2f}' if stats['peak'] else f'{name} none'
                                   for name, stats in channels.items())]
    for phase, pred in report['predicted'].items():
        if phase == 'vertical_modes_hz':
            lines.append('vertical natural frequencies [Hz]: ' + ', '.join(f'{f:.2f}' for f in pred))
        else:
            modes = ', '.join(f'{m["frequency_hz"]:.2f} Hz ({m["damping_per_s"]:.3f} 1/s)' for m in pred['modes'])
            state = 'stable' if pred['stable'] else f'UNSTABLE ({pred["reason"]})'
            lines.append(f'linear prediction, {phase} (U {pred["speed"]:.1f} m/s, T* {pred["thrust"]:.0f} N): {modes}; {state}')
    for name, srs in report.get('stations', {}).items():
        peaks = ', '.join(f'{axis} {srs[axis]["peak"]:.4g} m/s^2 at {srs[axis]["peak_hz"]:.3g} Hz'
                          for axis in ('lateral', 'vertical') if axis in srs)
        lines.append(f'station {name}: maximax SRS (Q {srs["q"]:g}) peaks, {peaks}')
    if 'predictability' in report:
        lines.append(format_predictability(report['predictability']))
    if 'ensemble' in report:
        lines.append(format_draw(report['channels'], report['ensemble']))
    elif report.get('predictability', {}).get('beyond_horizon'):
        lines.append('peaks: this run is one draw of a spread; their distribution: sled analyze --ensemble 64, '
                     'or sled ensemble --config FILE')
    return '\n'.join(lines)


def _unit(channel: str) -> str:
    return 'rad' if channel in ('yaw', 'pitch') else 'N'


def _interval(entry: Mapping[str, Any], name: str) -> str:
    lo, hi = entry[f'{name}_ci95']
    if math.isnan(lo) or math.isnan(hi):
        return f' {entry[name]:.4g} [no interval]'
    return f' {entry[name]:.4g} [{lo:.4g}, {hi:.4g}{"+" if entry.get(f"{name}_ci95_open") else ""}]'


def format_ensemble(result: Mapping[str, Any]) -> str:
    """Per channel the peak's p50, p95 and p99 with their 95 % intervals, its mean and standard
    deviation, the RMS's p50 and the dominant frequency's p50, and the runs its p95 still needs
    ('+' after an interval: too few runs to bound it above, it reaches the largest run)."""
    within = result.get('p95_within', 0.05)
    lines = [f'  {"channel":<15}{"peak p50 [95 % interval]":>32}{"p95":>32}{"p99":>32}{"mean":>11}{"std":>11}'
             f'{"rms p50":>11}{"f p50 [Hz]":>11}  p95 within +-{within:.0%}']
    for channel, per in result['channels'].items():
        peak = per['peak']
        needs = peak['p95_runs_needed']
        needs_text = ('too few runs' if needs is None else 'yes' if needs == 0 else
                      f'{needs} more runs' if needs > 0 else 'p95 is 0')
        freq = f'{per["dominant_hz"]["p50"]:>11.2f}' if 'dominant_hz' in per else f'{"":>11}'
        lines.append(f'  {channel:<15}{_interval(peak, "p50"):>32}{_interval(peak, "p95"):>32}'
                     f'{_interval(peak, "p99"):>32}{peak["mean"]:>11.4g}{peak["std"]:>11.4g}'
                     f'{per["rms"]["p50"]:>11.4g}{freq}  {needs_text} ({_unit(channel)})')
    return '\n'.join(lines)


def format_predictability(p: Mapping[str, Any]) -> str:
    """One line: the exponent, the horizon, and whether the run outlasts it."""
    start = f'predictability: Lyapunov exponent {p["lyapunov_per_s"]:.2f} 1/s, '
    if p['beyond_horizon']:
        return start + (f'horizon {p["horizon_s"]:.2f} s of the run\'s {p["duration_s"]:.2f} s: past it the peaks '
                        'are one draw of a spread')
    return start + f'horizon the whole run ({p["horizon_s"]:.2f} s): its numbers are the sled\'s'


def format_draw(channels: Mapping[str, Mapping[str, float]], ensemble: Mapping[str, Any]) -> str:
    """This run's peaks as one draw, beside the ensemble's p50 and p95 with their intervals."""
    lines = [f'peaks: this run is one draw; the ensemble of {ensemble["runs"]} perturbed runs '
             f'(seed {ensemble["seed"]}) gives',
             f'  {"channel":<15}{"this run":>12}{"ensemble p50 [95 % interval]":>32}{"p95":>32}']
    for channel, per in ensemble['channels'].items():
        if channel not in channels:
            continue
        lines.append(f'  {channel:<15}{channels[channel]["peak"]:>8.4g} {_unit(channel):<3}'
                     f'{_interval(per["peak"], "p50"):>32}{_interval(per["peak"], "p95"):>32}')
    return '\n'.join(lines)
