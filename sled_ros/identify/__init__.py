"""Identifying a sled from its payload accelerometers: slipper play and beam stiffness fitted to
a run's station records (no ROS; docs/identification.md says how and how well).

    records = {'nose': (t, accel), 'payload': (t, accel)}      # what read_station gives
    result = identify(records, nominal_cfg)                     # play and stiffness by default
    result.parameters['slipper.front.stiffness'].value, .ci95

The method: windows with the state estimated. The record is cut into WINDOW_S windows; the
MAX_WINDOWS consecutive ones with the most motion are fitted, each from an initial lateral state
(y, psi and their rates) of its own (a window at t = 0 from the run's known initial state), all
with one set of parameters, to the stations' lateral specific force through the nominal file's
sensor filter. A whole run is too sensitive to be fitted in one piece (on a rough rail it is
chaotic); a tenth of a second from a fitted state is not. Window states start from the previous
window's end, and the joint fit (scipy's least_squares, a sparse Jacobian: each window's
residuals depend on its own state and the parameters) starts from several parameter guesses,
run on the sweep engine (every core, or a Dask cluster); the starts that end near the best go
on, each window's state fitted again before each pass, and the lowest cost wins. The 95 %
intervals come from the cost's curvature at the optimum, with the residual variance and its
correlation (the filter's) measured from the residuals, or from the windows' own spread (a
sandwich) where that is wider; they span every optimum the data cannot tell from the best, and
near equal plays, where the curvature says nothing, they are profiled.

The rails: a surveyed rail (`rail.file`) is the run's; a generated one (`rail.seed`) is one
realisation of the nominal file's statistics, not the track's, so by default the fit is on
straight rails with each slipper's force the one expected over its rail's offsets (the dead
zone blurred by the rail's RMS, `rail_blur`), the rest of the roughness left as a disturbance
(`rail_from_seed` says the generated rail is the run's: a run of this emulator from the same
file). Fitting another realisation adds a wrong forcing as large as the true one.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..model.parameters import files_of, resolve
from .intervals import CHI2_95, covariances, even_split, profile_bound, residual_variance
from .plot_data import plot_data
from .rails import rail_blur, rail_unknown
from .result import NRMSE_LIMIT, Estimate, Identification, result_of
from .starts import POLISH_WITHIN, fit_from, polish, start_points
from .windows import FIT_DEFAULT, WINDOW_S, WindowModel, choose_windows, model_of, nonfinite_samples, problem_of

__all__ = ['FIT_DEFAULT', 'NRMSE_LIMIT', 'ROUNDS', 'WINDOW_S', 'Estimate', 'Identification', 'WindowModel',
           'choose_windows', 'covariances', 'identify', 'model_of', 'nonfinite_samples', 'plot_data', 'problem_of',
           'rail_blur', 'rail_unknown']

ROUNDS = ('starts', 'best starts polished', 'intervals profiled')  # what each round of fits does


def identify(records: Mapping[str, tuple[np.ndarray, np.ndarray]], cfg: Mapping[str, Any],
             fit: Sequence[str] = FIT_DEFAULT, workers: int | None = None, scheduler: str | None = None,
             progress: Callable[[int, int, int, int], None] | None = None,
             rail_from_seed: bool = False) -> Identification:
    """Fit `fit` of the nominal configuration `cfg` to the stations' records.

    Parameters
    ----------
    records : {station: (t [s], acceleration (n, 3) [m/s^2], body axes along, lateral, vertical)}
        Each station's accelerometer record (sled_ros.analysis.recorded.read_station), placed
        by `cfg` (instruments.<station>.x, .y).
    cfg : mapping
        The nominal configuration: speed profile, geometry, rails, wind, sensor filter, and the
        starting values of the fitted parameters.
    fit : parameter names
        Positive parameters of the lateral model to fit (default: both plays, both stiffnesses).
    workers, scheduler
        Where the starts run: this machine's `workers` processes (default every core) or the
        Dask cluster at `scheduler` (tcp://HOST:PORT).
    progress : callable, optional
        ``progress(done, total, round, rounds)`` as fits finish: `done` of the `total` fits of
        round `round` of `rounds` (ROUNDS: the starts, those taken on, the profiles' walks; the
        last only for parameters whose curvature interval is not to be trusted).
    rail_from_seed : bool
        The nominal file's generated rail (`rail.seed`) is the run's (a run of this emulator from
        the same file). Otherwise a generated rail is not taken for the track's: the fit is on
        straight rails, each slipper's force averaged over its rail's RMS offset (`rail_blur`).
        A surveyed rail (`rail.file`) is always used.

    Returns
    -------
    Identification
        Per parameter its estimate, 95 % interval and nominal value [SI]; the fit's NRMSE,
        wall time and model evaluations; warnings where the data do not constrain a parameter.
        ConfigError for records it cannot use (no station, a station `cfg` does not place, too
        little of the run, an unknown or non-positive parameter).
    """
    began = time.monotonic()
    cfg = resolve(cfg)
    problem = problem_of(records, cfg, fit, rail_from_seed)
    starts = [np.log(point) for point in start_points(len(problem['fit']))]
    from ..engine import Rounds

    def round_of(number: int):
        return (lambda d, t: progress(d, t, number, len(ROUNDS))) if progress else None
    with Rounds(workers, scheduler, files_of(cfg)) as rounds:
        fits = rounds.run(fit_from, [(problem, s) for s in starts], round_of(1))
        # a window's state can stay in a local optimum of its own through a start's joint fit: the
        # starts that end near the best go on, their windows' states fitted again between passes
        lowest = min(f['cost'] for f in fits)
        near = [i for i, f in enumerate(fits) if f['cost'] <= POLISH_WITHIN * lowest]
        polished = rounds.run(polish, [(problem, fits[i]['x']) for i in near], round_of(2))
        for i, f in zip(near, polished):
            f['evaluations'] += fits[i]['evaluations']
            fits[i] = f
        best = min(fits, key=lambda f: f['cost'])
        variance = residual_variance(problem, best)
        profiled = {}
        split = even_split(problem, best, variance)
        if split:
            target = best['cost'] + 0.5 * CHI2_95[1] * variance
            tasks = [(problem, best['x'], k, side, target) for k in split for side in (-1.0, 1.0)]
            ends = rounds.run(profile_bound, tasks, round_of(3))
            profiled = {k: (ends[2 * n][0], ends[2 * n + 1][0]) for n, k in enumerate(split)}
            best['evaluations'] += sum(e[1] for e in ends)
    return result_of(problem, best, fits, variance, profiled, time.monotonic() - began)
