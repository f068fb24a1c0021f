"""Grids of runs over any parameters, on every core (no ROS, no bags).

    axes = parse_axis('slipper.play_inner=0:0.002:5'), ...
    for row in run_grid(base_cfg, grid(axes), model='lateral'): ...

Each case is a complete run of the profile; its row holds the varied values and, per
analysed channel, the dominant frequency in the coast phase and the peak and RMS over the
whole run (the quantities of the 1961 paper's Figs. 15, 16, 20 and 21).
"""

from __future__ import annotations

import itertools
import math
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

import numpy as np

from .model.parameters import ConfigError, check_value, resolve, spec_of


@dataclass(frozen=True)
class Axis:
    name: str  # the first parameter: the axis' label
    values: tuple
    names: tuple = ()  # every parameter set to the axis' value (default: just `name`)

    @property
    def parameters(self) -> tuple:
        return self.names or (self.name,)


def parse_axis(text: str) -> Axis:
    """NAME=START:STOP:COUNT (COUNT values from START to STOP inclusive) or NAME=V1,V2,...;
    NAME may list parameters that take the same value: slipper.play_inner,slipper.play_outer=..."""
    name, sep, spec = text.partition('=')
    names = tuple(n.strip() for n in name.split(',') if n.strip())
    if not sep or not names or not spec:
        raise ConfigError(f'--set {text!r}: expected NAME=START:STOP:COUNT or NAME=V1,V2,...')
    for n in names:
        if spec_of(n) is None:
            raise ConfigError(f'--set {text!r}: unknown parameter {n!r}')
    name = names[0]
    kind = spec_of(name).kind
    try:
        if ':' in spec:
            start, stop, count = spec.split(':')
            start, stop, count = float(start), float(stop), int(count)
        else:
            values = [float(v) for v in spec.split(',') if v.strip()]
    except ValueError:
        raise ConfigError(f'--set {text!r}: cannot read the numbers') from None
    if ':' in spec:
        if count < 1:
            raise ConfigError(f'--set {text!r}: COUNT must be at least 1 (an empty grid)')
        values = np.linspace(start, stop, count).tolist()
    if not values:
        raise ConfigError(f'--set {text!r}: no values (an empty grid)')
    if kind is int:
        values = [int(round(v)) for v in values]
    for value in values:
        for n in names:
            reason = check_value(n, value)
            if reason:
                raise ConfigError(f'--set {text!r}: {n}: {reason}')
    return Axis(name, tuple(values), names if len(names) > 1 else ())


def grid(axes: Sequence[Axis]) -> list[dict[str, Any]]:
    """Every combination of the axes' values, the last axis varying fastest."""
    cases = []
    for combo in itertools.product(*(a.values for a in axes)):
        cases.append({name: value for axis, value in zip(axes, combo) for name in axis.parameters})
    return cases


SUMMARY_CHANNELS = {  # analysed channel -> simulation channel, per model
    'lateral': {'front_beam': 's_front', 'rear_beam': 's_rear', 'front_left': 's1', 'front_right': 's2',
                'rear_left': 's3', 'rear_right': 's4', 'yaw': 'psi'},
    'vertical': {'front_vertical': 'contact1', 'rear_vertical': 'contact2', 'pitch': 'theta'},
}
DOMINANT = ('front_beam', 'rear_beam', 'yaw', 'front_vertical', 'pitch')  # the frequencies a sweep reports


def run_case(base: Mapping[str, Any], overrides: Mapping[str, Any], model: str, rate_hz: float) -> dict[str, Any]:
    """One run, summarized: the overrides, status, per channel the whole-run peak and RMS,
    and the dominant frequency [Hz] of the beams, yaw and pitch in the coast phase (where
    the paper's periodic motion is established; the whole run if it has no 2-s coast)."""
    from .analysis.spectrum import dominant_frequency, peak, rms
    from .model.profile import COAST
    from .model.simulation import Simulation

    row: dict[str, Any] = dict(overrides)
    try:
        sim = Simulation({**base, **overrides}, model=model, rate_hz=rate_hz)
    except (ConfigError, ValueError) as exc:
        return {**row, 'status': 'invalid', 'reason': str(exc)}
    wanted = {}
    for part in (('lateral', 'vertical') if model == 'both' else (model,)):
        wanted.update(SUMMARY_CHANNELS[part])
    data = sim.run_channels(('phase', *wanted.values()))
    row.update(status=sim.status, reason=sim.reason, samples=len(data['phase']), contact_changes=sim.contact_changes)
    coast = data['phase'] == COAST
    window = coast if coast.sum() >= 2 * rate_hz else slice(None)
    for channel, source in wanted.items():
        signal = data[source]
        row[f'{channel}.peak'] = peak(signal)
        row[f'{channel}.rms'] = rms(signal)
        if channel in DOMINANT:
            row[f'{channel}.dominant_hz'] = dominant_frequency(signal[window], rate_hz)
    return row


def _run_packed(args):
    return run_case(*args)


def run_grid(base: Mapping[str, Any], cases: Sequence[Mapping[str, Any]], model: str = 'lateral',
             rate_hz: float = 1000.0, workers: int | None = None,
             progress: Callable[[int, int], None] | None = None) -> Iterator[dict[str, Any]]:
    """Rows of run_case for every case, in order, computed on `workers` processes (default:
    every core). `progress(done, total)` is called as rows arrive."""
    base = resolve(base)
    workers = workers or os.cpu_count() or 1
    total = len(cases)
    jobs = [(base, case, model, rate_hz) for case in cases]
    if workers == 1 or total == 1:
        for i, job in enumerate(jobs, 1):
            row = _run_packed(job)
            if progress:
                progress(i, total)
            yield row
        return
    # spawn: workers must not inherit threads (a DDS participant in the caller, say)
    context = multiprocessing.get_context('spawn')
    chunk = max(1, min(16, math.ceil(total / (workers * 8))))
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        for i, row in enumerate(pool.map(_run_packed, jobs, chunksize=chunk), 1):
            if progress:
                progress(i, total)
            yield row


def iter_axes(texts: Iterable[str]) -> list[Axis]:
    axes = [parse_axis(t) for t in texts]
    names = [n for a in axes for n in a.parameters]
    if len(set(names)) != len(names):
        raise ConfigError(f'--set: a parameter is given twice ({", ".join(n for n in names if names.count(n) > 1)})')
    return axes
