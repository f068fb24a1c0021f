"""How far a run can be trusted: a twin run from a state changed at 1e-9, its finite-time
Lyapunov exponent and predictability horizon (no ROS; imports the model only).

    p = predictability(cfg, 'both', 1000.0)          # runs the reference and its twin
    p = predictability(cfg, 'both', 1000.0, reference=channels_of_the_run)   # the twin only
    p.lyapunov_per_s, p.horizon_s, p.beyond_horizon

The twin starts from the run's initial state with the lateral offset y and the vertical
offset z changed by RELATIVE_CHANGE times the motion's length scale (the larger slipper
play, at least 1 mm). Its separation from the run, channel by channel relative to that
channel's peak over the run and the largest over the analysed channels, is d(t). The horizon
is the first time d passes HORIZON_FRACTION of the peak (the whole run if it never does),
the exponent (1 / T) ln(d(T) / RELATIVE_CHANGE) over that time T, d(T) the largest
separation in the last ENVELOPE_S before T (a separation passes through zero as the two
runs oscillate). A regular run keeps d near the change it started from: an exponent near 0.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Mapping

import numpy as np

from . import channels

RELATIVE_CHANGE = 1e-9  # the twin's change of the initial state, relative to LENGTH_SCALE
HORIZON_FRACTION = 1e-3  # beyond the horizon the twin differs by this much of a channel's peak
MIN_LENGTH_SCALE = 1e-3  # m: the length scale where the plays are smaller (or zero)
ENVELOPE_S = 0.1  # s: the separation at T is the largest within this long before T
METHOD = 'twin run, initial y and z changed by 1e-9 of the play'


@dataclass(frozen=True)
class Predictability:
    """A run's predictability: `lyapunov_per_s` [1/s], `horizon_s` [s], `duration_s` [s] (the
    run's), `method`; `beyond_horizon` when the run lasts longer than its horizon."""
    lyapunov_per_s: float
    horizon_s: float
    duration_s: float
    method: str = METHOD

    @property
    def beyond_horizon(self) -> bool:
        return self.horizon_s < self.duration_s

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), 'beyond_horizon': self.beyond_horizon}


def length_scale(cfg: Mapping[str, Any]) -> float:
    """The motion's length scale [m]: the larger play, at least MIN_LENGTH_SCALE."""
    return max(cfg['slipper.play_inner'], cfg['slipper.play_outer'], MIN_LENGTH_SCALE)


def twin(cfg: Mapping[str, Any], model: str, rate_hz: float):
    """The twin Simulation: the run's, its initial y and z changed by RELATIVE_CHANGE x the
    length scale."""
    from .simulation import Simulation
    sim = Simulation(cfg, model=model, rate_hz=rate_hz)
    change = RELATIVE_CHANGE * length_scale(sim.cfg)
    sim.lateral_state[0] += change
    sim.vertical_state[0] += change
    return sim


def analysed_channels(model: str) -> tuple[str, ...]:
    """The simulation channels whose separation counts: those the analysis reports."""
    return tuple(channels.simulation_channel(key) for key in channels.analysed_for(model).values())


def separation(reference: Mapping[str, np.ndarray], other: Mapping[str, np.ndarray]) -> np.ndarray:
    """d(t): the largest over the channels of |other - reference| / the channel's peak |reference|
    (channels that stay at zero left out), over the samples both runs have."""
    n = min(min(len(v) for v in reference.values()), min(len(v) for v in other.values()))
    d = np.zeros(n)
    for name, ref in reference.items():
        peak = float(np.max(np.abs(ref))) if len(ref) else 0.0
        if peak > 0 and math.isfinite(peak):
            np.maximum(d, np.abs(np.asarray(other[name][:n]) - ref[:n]) / peak, out=d)
    return d


def from_separation(d: np.ndarray, rate_hz: float) -> Predictability:
    """Exponent and horizon of a separation d(t) sampled at rate_hz (sample k at k / rate_hz)."""
    n = len(d)
    duration = (n - 1) / rate_hz if n else 0.0
    past = np.flatnonzero(d > HORIZON_FRACTION)
    end = int(past[0]) if len(past) else n - 1
    horizon = end / rate_hz if len(past) else duration
    if end <= 0:
        return Predictability(0.0, horizon, duration)
    window = d[max(0, end - max(1, int(round(ENVELOPE_S * rate_hz)))):end + 1]
    grown = float(np.max(window))
    if grown <= 0:  # the twin never differed: a perturbation that no channel feels
        return Predictability(0.0, horizon, duration)
    return Predictability(math.log(grown / RELATIVE_CHANGE) / (end / rate_hz), horizon, duration)


def predictability(cfg: Mapping[str, Any], model: str, rate_hz: float,
                   reference: Mapping[str, np.ndarray] | None = None) -> Predictability:
    """The predictability of the run of `cfg` (a resolved configuration).

    Parameters
    ----------
    cfg : mapping
        A resolved configuration (`parameters.resolve`).
    model : {'lateral', 'vertical', 'both'}
    rate_hz : float
        Sample rate [Hz].
    reference : mapping, optional
        The run's own samples of `analysed_channels(model)` ({channel: array}); without it the
        run is integrated here too (twice the cost).

    Returns
    -------
    Predictability
    """
    from .simulation import Simulation
    names = analysed_channels(model)
    if reference is None:
        reference = Simulation(cfg, model=model, rate_hz=rate_hz).run_channels(names)
    other = twin(cfg, model, rate_hz).run_channels(names)
    return from_separation(separation({k: reference[k] for k in names}, other), rate_hz)


def as_values(p: Predictability) -> dict[str, Any]:
    """The key-values of a diagnostic status (the simulator's /diagnostics)."""
    return {'lyapunov_per_s': p.lyapunov_per_s, 'horizon_s': p.horizon_s, 'run_duration_s': p.duration_s,
            'predictability_method': p.method}


def from_values(values: Mapping[str, Any]) -> Predictability | None:
    """as_values' inverse (values as strings, as a status carries them); None without them."""
    try:
        return Predictability(float(values['lyapunov_per_s']), float(values['horizon_s']),
                              float(values['run_duration_s']), str(values['predictability_method']))
    except (KeyError, ValueError):
        return None
