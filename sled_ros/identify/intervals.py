"""The 95 % intervals of an identification: the cost's curvature and the windows' sandwich at an
optimum, the residual variance, and the profile likelihood where the curvature says nothing (no ROS)."""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from .starts import JOINT_NFEV
from .windows import PLAYS, model_of

PROFILE_STEP = 0.02  # a profiled interval's first step from the optimum, in theta (2 %)
PROFILE_HALVINGS = 3
CHI2_95 = {1: 3.841, 2: 5.991, 3: 7.815, 4: 9.488, 5: 11.07, 6: 12.59, 7: 14.07, 8: 15.51}  # chi-square 95 % points
Z95 = 1.959964
MAX_LOG_REACH = math.log(1e3)  # intervals reach at most a thousandfold either side


def correlation_factor(residual: np.ndarray, columns: int, max_lag: int = 50) -> float:
    """How many times fewer independent samples the residuals hold than their count (1 + twice
    the sum of their autocorrelation up to its first zero crossing): filtered noise is
    correlated over a few samples, and the curvature's variance has to say so."""
    r = residual.reshape(-1, columns)
    r = r - r.mean(axis=0)
    var = float(np.mean(r**2))
    if var <= 0:
        return 1.0
    total = 1.0
    for lag in range(1, max_lag):
        rho = float(np.mean(r[lag:] * r[:-lag])) / var
        if rho <= 0:
            break
        total += 2.0 * rho
    return total


def covariances(fit: Mapping[str, Any], variance: float, windows: int) -> tuple[np.ndarray, np.ndarray]:
    """The unknowns' covariance at one optimum two ways: from the curvature of the cost and the
    residual variance, variance (J^T J)^-1; and clustered by window (the sandwich
    (J^T J)^-1 (sum over windows of g g^T) (J^T J)^-1 times w / (w - 1), g = J_w^T r_w, a
    window's gradient), which holds where the residual is not the noise alone: on rails not
    known the roughness the model leaves out moves the windows' gradients more than noise does."""
    jac, residual = fit['jac'], fit['residual']
    try:
        inverse = np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        inverse = np.linalg.pinv(jac.T @ jac)
    rows = len(residual) // windows
    gradients = np.stack([jac[w * rows:(w + 1) * rows].T @ residual[w * rows:(w + 1) * rows] for w in range(windows)])
    meat = gradients.T @ gradients * (windows / max(1, windows - 1))
    return variance * inverse, inverse @ meat @ inverse


def sd_along(fit: Mapping[str, Any], variance: float, windows: int, directions: np.ndarray) -> np.ndarray:
    """The standard deviation of each row of `directions` (combinations of the unknowns): the
    larger of the two covariances' (covariances)."""
    spreads = [np.einsum('ij,jk,ik->i', directions, c, directions) for c in covariances(fit, variance, windows)]
    return np.sqrt(np.clip(np.maximum(*spreads), 0.0, None))


def correlation_at(fit: Mapping[str, Any], variance: float, windows: int, p: int) -> np.ndarray:
    """The first p unknowns' correlation at one optimum: that of the wider of the two covariances
    (covariances; the larger determinant), as the intervals take the larger spread. An unknown
    the data do not move is correlated with none."""
    c = max((c[:p, :p] for c in covariances(fit, variance, windows)), key=lambda c: np.linalg.slogdet(c)[1])
    sd = np.sqrt(np.clip(np.diag(c), 0.0, None))
    known = sd > 0
    r = np.zeros((p, p))
    r[np.ix_(known, known)] = c[np.ix_(known, known)] / np.outer(sd[known], sd[known])
    r = np.clip(r, -1.0, 1.0)
    np.fill_diagonal(r, 1.0)
    return r


def intervals_at(fit: Mapping[str, Any], variance: float, windows: int) -> tuple[np.ndarray, np.ndarray]:
    """(theta, the standard deviation of each unknown) at one optimum."""
    return fit['x'], sd_along(fit, variance, windows, np.eye(len(fit['x'])))


def residual_variance(problem: Mapping[str, Any], best: Mapping[str, Any]) -> float:
    """The residual variance per independent sample at the best fit [(m/s^2)^2]: measured from
    the residuals, times their correlation time (correlation_factor)."""
    residual = best['residual']
    dof = max(1, len(residual) - len(best['x']))
    return float(residual @ residual) / dof * correlation_factor(residual, len(problem['stations']))


def even_split(problem: Mapping[str, Any], best: Mapping[str, Any], variance: float) -> tuple[int, int] | None:
    """The indices of the two plays if both are fitted and the curvature interval of their
    split (half the difference of their logarithms) reaches across equal plays. Near equal
    plays the model is even in the split (on straight rails exactly: exchanging the plays
    changes nothing), so the cost is flat there to first order and the curvature interval
    means nothing; the plays' intervals are then profiled (profile_bound)."""
    fit = problem['fit']
    if not set(PLAYS) <= set(fit):
        return None
    i, o = (fit.index(name) for name in PLAYS)
    direction = np.zeros(len(best['x']))
    direction[i], direction[o] = 0.5, -0.5
    split = float(direction @ best['x'])
    sd = float(sd_along(best, variance, len(problem['starts']), direction[None, :])[0])
    return (i, o) if abs(split) < Z95 * sd else None


def profile_bound(problem: Mapping[str, Any], x: np.ndarray, k: int, side: float, target: float
                  ) -> tuple[float, int]:
    """(the end of unknown k's profile-likelihood interval on `side` (-1 below, +1 above) of the
    optimum x, in theta; the model evaluations it took). The end is where the cost, with
    unknown k held and every other fitted again (from the previous point's), reaches `target`:
    steps out from PROFILE_STEP, doubling, then PROFILE_HALVINGS bisections; the end reported
    is the outer one, never inside the interval."""
    from scipy.optimize import least_squares
    model = model_of(problem)
    x = np.asarray(x, dtype=float)
    free = np.arange(len(x)) != k
    sparsity = model.sparsity().tocsc()[:, free]

    def profiled(value, guess):
        def residual(z):
            full = x.copy()
            full[k], full[free] = value, z
            return model.residual(full)
        found = least_squares(residual, guess, jac_sparsity=sparsity, method='trf', x_scale='jac',
                              max_nfev=JOINT_NFEV)
        return found.cost, found.x
    inside, guess, step = x[k], x[free], PROFILE_STEP
    while True:
        outside = x[k] + side * step
        cost, z = profiled(outside, guess)
        if cost >= target:
            break
        if step >= MAX_LOG_REACH:
            return outside, model.evaluations
        inside, guess, step = outside, z, min(2 * step, MAX_LOG_REACH)
    for _ in range(PROFILE_HALVINGS):
        middle = 0.5 * (inside + outside)
        cost, z = profiled(middle, guess)
        if cost >= target:
            outside = middle
        else:
            inside, guess = middle, z
    return outside, model.evaluations
