"""The joint fits of an identification: where they start, and each start's fit taken to its
optimum, its windows' states fitted again between passes (run on the sweep engine; no ROS)."""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from .windows import WindowModel, contact_sides, model_of

JOINT_NFEV = 100  # evaluations of a joint fit's pass at most: a start that has not settled by then wanders
FIRST_PASSES = 1  # joint fits of each start
POLISH_PASSES = 4  # joint fits more, at most, for the starts that end near the best (POLISH_WITHIN times its cost)
POLISH_WITHIN = 1.5
SETTLED = 1e-4  # a pass that lowers the cost by less than this fraction ends a fit
LOW, HIGH = 0.75, 1.3  # the joint fit starts from the nominal values and from these times them (start_points)


def start_points(p: int) -> list[np.ndarray]:
    """Where the joint fit starts, as factors on the nominal values: the nominal itself, all
    LOW, all HIGH, the first half LOW and the rest HIGH and the reverse (for the default fit:
    plays against stiffnesses), alternating LOW and HIGH and the reverse (inner play against
    outer, front beam against rear)."""
    half = np.arange(p) < p / 2
    odd = np.arange(p) % 2 == 1
    points = [np.ones(p), np.full(p, LOW), np.full(p, HIGH), np.where(half, LOW, HIGH), np.where(half, HIGH, LOW),
              np.where(odd, HIGH, LOW), np.where(odd, LOW, HIGH)]
    unique = []
    for point in points:
        if not any(np.array_equal(point, u) for u in unique):
            unique.append(point)
    return unique


def fit_from(problem: Mapping[str, Any], theta0: Sequence[float]) -> dict[str, Any]:
    """One joint fit from the parameters `theta0` (run by a worker), its windows' states fitted
    first: the optimum's x, cost, Jacobian and residuals."""
    model = model_of(problem)
    theta0 = np.asarray(theta0, dtype=float)
    return _joint(model, model.unknowns(theta0, model.fit_states(theta0)), FIRST_PASSES)


def polish(problem: Mapping[str, Any], x: np.ndarray) -> dict[str, Any]:
    """A fit of fit_from taken on from its optimum `x` until its windows' states settle."""
    return _joint(model_of(problem), np.asarray(x, dtype=float), POLISH_PASSES)


def _joint(model: WindowModel, x: np.ndarray, passes: int) -> dict[str, Any]:
    """Up to `passes` joint fits from x, each after the first from every window's state fitted
    again from its candidates (WindowModel.fit_states); they stop when that no longer lowers
    the cost."""
    from scipy.optimize import least_squares

    def joint(x):
        return least_squares(model.residual, x, jac_sparsity=model.sparsity(), method='trf', x_scale='jac',
                             max_nfev=JOINT_NFEV)
    found = joint(x)
    for _ in range(passes - 1):
        theta = found.x[:len(model.fit)]
        x = model.unknowns(theta, model.fit_states(theta, model.states(found.x)))
        if 0.5 * np.sum(model.residual(x) ** 2) >= found.cost * (1 - SETTLED):
            break
        found = joint(x)
    return {'x': found.x, 'cost': float(found.cost), 'jac': found.jac.toarray(), 'residual': found.fun,
            'evaluations': model.evaluations, 'contacts': contact_sides(model, found.x)}
