"""What the identification plot shows: measured against identified accelerations over the fitted
windows, and the cost around the estimate (no ROS; the plot itself: analysis/plot.py)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .result import Identification
from .windows import model_of


def plot_data(result: Identification, span: float = 0.2, points: int = 9) -> dict[str, Any]:
    """What the identification plot shows: the fitted stretch's time, each station's measured
    and identified lateral specific force [m/s^2], the residual; and the cost (half the sum of
    squares) over a grid of the plays (both together) against the stiffnesses (both together)
    within +-`span` of the estimate, each window's state held at its fitted value."""
    problem, best = result.fitted['problem'], result.fitted['best']
    model = model_of(problem)
    p = len(model.fit)
    x = best['x'].copy()
    model.set_parameters(x[:p])
    states = model.states(x)
    predicted = np.vstack([model.simulate(k, state)[0] for k, state in zip(model.starts, states)])
    samples = np.concatenate([np.arange(k, k + model.length) for k in model.starts])
    plays = [i for i, name in enumerate(model.fit) if 'play' in name]
    stiff = [i for i, name in enumerate(model.fit) if 'stiffness' in name]
    factors = np.linspace(1 - span, 1 + span, points)
    cost = np.full((points, points), np.nan)
    if plays and stiff:
        for a, fa in enumerate(factors):
            for b, fb in enumerate(factors):
                trial = x.copy()
                trial[plays] += math.log(fa)
                trial[stiff] += math.log(fb)
                cost[a, b] = 0.5 * float(np.sum(model.residual(trial) ** 2))
    return {'t': samples / problem['rate_hz'], 'stations': problem['stations'],
            'measured': problem['measured'][samples], 'predicted': predicted, 'rate_hz': problem['rate_hz'],
            'play_factors': factors, 'stiffness_factors': factors, 'cost': cost}
