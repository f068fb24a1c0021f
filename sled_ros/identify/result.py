"""The result of an identification: estimates with their intervals, the fit's NRMSE and the
warnings where the data do not constrain a parameter (no ROS)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..model.parameters import spec_of
from .intervals import CHI2_95, MAX_LOG_REACH, Z95, correlation_at, intervals_at, sd_along
from .rails import gauge_variation, straight
from .windows import PLAYS

PLAY_SUM = 'play_inner + play_outer'  # derived: on rails not known the fit pins the sum down, not the split
NOISE_EXCESS = 4.0  # a fit whose residual variance passes the noise's by this factor is suspect
LOOSE = 0.5  # a 95 % interval wider than this fraction of the estimate: not constrained


@dataclass
class Estimate:
    name: str
    value: float
    ci95: tuple[float, float]
    nominal: float
    unit: str


# A fit whose residual's RMS is more than this fraction of the measured signal's does not explain
# the record (a good one leaves a few percent or less: docs/identification.md): no estimates.
NRMSE_LIMIT = 0.5


@dataclass
class Identification:
    parameters: dict[str, Estimate]
    nrmse: float  # RMS residual / RMS measured signal, over the fitted windows
    seconds: float
    evaluations: int  # model evaluations (every window once), all starts together
    warnings: list[str] = field(default_factory=list)
    windows: list[float] = field(default_factory=list)  # the fitted windows' start times [s]
    derived: dict[str, Estimate] = field(default_factory=dict)  # PLAY_SUM where both plays are fitted
    fitted: dict = field(default_factory=dict, repr=False)  # the problem and the best fit, for plot_data
    correlation: list[list[float]] = field(default_factory=list)  # the estimates', in the order of parameters

    @property
    def explains(self) -> bool:
        """The fit explains the record (NRMSE at most NRMSE_LIMIT): its values are estimates."""
        return self.nrmse <= NRMSE_LIMIT

    def as_dict(self) -> dict[str, Any]:
        """The JSON of `sled identify --json`."""
        def entry(e: Estimate) -> dict[str, Any]:
            return {'value': e.value, 'ci95': list(e.ci95), 'nominal': e.nominal, 'unit': e.unit}
        return {'parameters': {name: entry(e) for name, e in self.parameters.items()},
                'derived': {name: entry(e) for name, e in self.derived.items()},
                'fit': {'nrmse': self.nrmse, 'nrmse_limit': NRMSE_LIMIT, 'explains': self.explains,
                        'seconds': self.seconds, 'evaluations': self.evaluations, 'windows_s': self.windows},
                'correlation': [list(row) for row in self.correlation], 'warnings': list(self.warnings)}


def result_of(problem, best, fits, variance, profiled, seconds) -> Identification:
    """Estimates from the best fit; each 95 % interval spans the interval (sd_along) of every
    optimum the data cannot tell from the best (its cost within the chi-square 95 % point of
    the best's, in units of the residual variance), so that two explanations of the data
    equally good (the two plays on straight rails) both lie inside it; or, for the unknowns in
    `profiled` ({index: (low, high) theta}), is their profile-likelihood interval."""
    fit, cfg = problem['fit'], problem['cfg']
    p = len(fit)
    residual = best['residual']
    threshold = 0.5 * CHI2_95.get(p, p + 2 * math.sqrt(2 * p)) * variance  # in cost (half the sum of squares)
    plausible = [f for f in fits if f['cost'] <= best['cost'] + threshold]
    nominal = np.array([cfg[name] for name in fit])
    value = nominal * np.exp(best['x'][:p])
    low, high = np.full(p, np.inf), np.full(p, -np.inf)
    for f in plausible:
        theta, sd = intervals_at(f, variance, len(problem['starts']))
        reach = np.minimum(Z95 * sd[:p], MAX_LOG_REACH)  # an unconstrained parameter: a finite, very wide interval
        low = np.minimum(low, nominal * np.exp(theta[:p] - reach))
        high = np.maximum(high, nominal * np.exp(theta[:p] + reach))
    correlation = correlation_at(best, variance, len(problem['starts']), p)
    for k, (lo, hi) in profiled.items():
        low[k], high[k] = nominal[k] * np.exp(lo), nominal[k] * np.exp(hi)
        correlation[k, :] = correlation[:, k] = 0.0  # (the curvature says nothing of it: correlated with none)
        correlation[k, k] = 1.0
    plays_trade = straight(cfg) and set(PLAYS) <= set(fit)
    if plays_trade:
        # on straight rails (the model's, so on rails not known too) a beam's two slippers see one
        # displacement, and the plays exchanged explain the run as well: only the yaw's (D/2) sin psi
        # terms tell them apart, far below the noise, or on unknown rails the rails' spread, which
        # the run's own realisation may tell the other way. Each play's interval spans both plays'.
        i, o = (fit.index(name) for name in PLAYS)
        low[i] = low[o] = min(low[i], low[o])
        high[i] = high[o] = max(high[i], high[o])
    warnings = []
    estimates = {}
    for i, name in enumerate(fit):
        estimates[name] = Estimate(name, float(value[i]), (float(low[i]), float(high[i])), float(nominal[i]),
                                   spec_of(name).unit)
        if best['contacts'].get(name, 1) == 0:
            warnings.append(f'{name}: no slipper closes this gap in the fitted windows: the data do not constrain it')
        elif not high[i] - low[i] < LOOSE * value[i]:
            warnings.append(f'{name}: the data constrain it poorly (95 % interval {low[i]:.4g} to {high[i]:.4g})')
    if plays_trade:
        warnings.append('on straight rails, or rails not known, a beam\'s two slippers move together, so the inner '
                        'and the outer play may trade places: each play\'s interval spans both plays\'')
    elif len(plausible) > 1 and any(not np.allclose(f['x'][:p], best['x'][:p], rtol=0, atol=0.01) for f in plausible):
        warnings.append(f'{len(plausible)} fits, from different starts, explain the data equally well: each '
                        'interval spans them')
    if problem['unknown_rail']:
        warnings.append('the nominal file\'s rail is generated (rail.seed), not this track\'s: fitted on straight '
                        'rails with the slipper forces averaged over the rails\' RMS, the rest of the roughness left '
                        'as a disturbance; such a fit pins the sum of the plays down, their split only to about '
                        f'the gauge\'s variation ({1e3 * gauge_variation(problem["blur"]):.3g} mm RMS on the nominal '
                        'file\'s rails: a gauge offset and a shift of the split look the same), and a survey of the '
                        'rails (rail.file) would pin each play down')
    if problem.get('nonfinite'):
        warnings.append(f'{problem["nonfinite"]}: left out of the fit with the windows that hold them')
    excess = float(np.mean(residual**2)) / problem['noise_variance']
    if excess > NOISE_EXCESS:
        warnings.append(f'the fit leaves {excess:.1f} times the noise\'s variance: a '
                        'local optimum, or a model that does not match this run (another rail?); the estimates may '
                        'be off by more than their intervals')
    signal = problem['measured'][np.concatenate([np.arange(k, k + problem['length']) for k in problem['starts']])]
    nrmse = float(np.sqrt(np.mean(residual**2)) / np.sqrt(np.mean(signal**2)))
    derived = {PLAY_SUM: play_sum(problem, best, plausible, variance)} if set(PLAYS) <= set(fit) else {}
    return Identification(estimates, nrmse, seconds, sum(f['evaluations'] for f in fits), warnings,
                          [k / problem['rate_hz'] for k in problem['starts']], derived,
                          {'problem': problem, 'best': best}, correlation.tolist())


def play_sum(problem, best, plausible, variance) -> Estimate:
    """The two plays' sum with its 95 % interval, spanning every plausible optimum's as the
    parameters' do. Exchanging the plays leaves it as it is, and on rails not known it is far
    better determined than the split (docs/identification.md, unknown rails)."""
    fit, cfg = problem['fit'], problem['cfg']
    at = [fit.index(name) for name in PLAYS]
    nominal = np.array([cfg[name] for name in PLAYS])
    low, high = math.inf, -math.inf
    for f in plausible:
        plays = nominal * np.exp(f['x'][at])
        direction = np.zeros((1, len(f['x'])))
        direction[0, at] = plays / plays.sum()  # d log(sum) / d theta
        reach = min(Z95 * float(sd_along(f, variance, len(problem['starts']), direction)[0]), MAX_LOG_REACH)
        low, high = min(low, plays.sum() * math.exp(-reach)), max(high, plays.sum() * math.exp(reach))
    value = float((nominal * np.exp(best['x'][at])).sum())
    return Estimate(PLAY_SUM, value, (low, high), float(nominal.sum()), spec_of(PLAYS[0]).unit)
