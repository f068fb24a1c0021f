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

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .model.parameters import ConfigError, resolve, spec_of
from .model.simulation import Simulation

FIT_DEFAULT = ('slipper.play_inner', 'slipper.play_outer', 'slipper.front.stiffness', 'slipper.rear.stiffness')
WINDOW_S = 0.1  # length of a fitted window [s]
SETTLE_S = 0.01  # the start of each window left out of the residual: the sensor filter settling [s]
MAX_WINDOWS = 24  # consecutive windows fitted: the 2.4 s of the run with the most motion
MOTION_FACTOR = 2.0  # a window is fitted if its RMS exceeds the noise's by this factor
MIN_WINDOWS = 2
JOINT_NFEV = 100  # evaluations of a joint fit's pass at most: a start that has not settled by then wanders
FIRST_PASSES = 1  # joint fits of each start
POLISH_PASSES = 4  # joint fits more, at most, for the starts that end near the best (POLISH_WITHIN times its cost)
POLISH_WITHIN = 1.5
SETTLED = 1e-4  # a pass that lowers the cost by less than this fraction ends a fit
PROFILE_STEP = 0.02  # a profiled interval's first step from the optimum, in theta (2 %)
PROFILE_HALVINGS = 3
LOW, HIGH = 0.75, 1.3  # the joint fit starts from the nominal values and from these times them (start_points)
CHI2_95 = {1: 3.841, 2: 5.991, 3: 7.815, 4: 9.488, 5: 11.07, 6: 12.59, 7: 14.07, 8: 15.51}  # chi-square 95 % points
NOISE_EXCESS = 4.0  # a fit whose residual variance passes the noise's by this factor is suspect
STATE_SCALE = np.array([1e-3, 1e-3, 1e-2, 1e-2])
Z95 = 1.959964
LOOSE = 0.5  # a 95 % interval wider than this fraction of the estimate: not constrained
MAX_LOG_REACH = math.log(1e3)  # intervals reach at most a thousandfold either side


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
    fitted: dict = field(default_factory=dict, repr=False)  # the problem and the best fit, for plot_data

    @property
    def explains(self) -> bool:
        """The fit explains the record (NRMSE at most NRMSE_LIMIT): its values are estimates."""
        return self.nrmse <= NRMSE_LIMIT

    def as_dict(self) -> dict[str, Any]:
        """The JSON of `sled identify --json`."""
        return {'parameters': {name: {'value': e.value, 'ci95': list(e.ci95), 'nominal': e.nominal, 'unit': e.unit}
                               for name, e in self.parameters.items()},
                'fit': {'nrmse': self.nrmse, 'nrmse_limit': NRMSE_LIMIT, 'explains': self.explains,
                        'seconds': self.seconds, 'evaluations': self.evaluations, 'windows_s': self.windows},
                'warnings': list(self.warnings)}


class WindowModel:
    """The fitted windows of a record and the lateral model that predicts them.

    `measured`: (n, stations) lateral specific force [m/s^2] sampled at `rate_hz` from t = 0;
    `positions`: each station's (x, y) in body axes [m]; `cfg`: the nominal configuration.
    """

    def __init__(self, cfg: Mapping[str, Any], measured: np.ndarray, positions: np.ndarray, rate_hz: float,
                 fit: Sequence[str], starts: Sequence[int] | None = None, blur: tuple[float, float] = (0.0, 0.0)):
        self.cfg, self.fit = resolve(cfg), list(fit)
        self.measured, self.positions, self.rate_hz = measured, positions, rate_hz
        self.length, self.settle = int(round(WINDOW_S * rate_hz)), int(round(SETTLE_S * rate_hz))
        self.starts = list(starts) if starts is not None else choose_windows(measured, self.length)
        self.sim = Simulation(self.cfg, model='lateral', rate_hz=rate_hz, contact_blur=blur)
        self._rest = self.sim.snapshot()
        # a window at t = 0 starts from the run's initial state, known: the one absolute position
        # of a run on straight rails (there a common shift of y and both plays changes nothing else)
        self.anchored = bool(self.starts) and self.starts[0] == 0
        self.nominal = np.array([self.cfg[name] for name in self.fit])
        self.evaluations = 0
        bandwidth = self.cfg['instruments.bandwidth_hz']
        self._sos = self._zi = None
        if bandwidth > 0:
            from scipy.signal import butter, sosfilt_zi
            from .model.instruments import FILTER_ORDER
            self._sos = butter(FILTER_ORDER, bandwidth, fs=rate_hz, output='sos')
            self._zi = sosfilt_zi(self._sos)[:, :, None]

    def set_parameters(self, theta: np.ndarray) -> None:
        """theta: log of each fitted parameter over its nominal value."""
        self.sim.set_parameters({name: float(v) for name, v in zip(self.fit, self.nominal * np.exp(theta))})

    def block(self, k0: int, state: np.ndarray):
        """The model's samples over the window from sample k0, from `state` (y, psi, rates)."""
        _, vertical, _, counts, control, _, _ = self._rest
        control = control.copy()
        control[0] = self.cfg['integration.step']  # the step controller starts afresh, as at a run's start
        self.sim.restore((np.array(state, dtype=float), vertical, k0, counts, control, 'running', ''))
        self.evaluations += 1
        return self.sim.advance(self.length)

    def simulate(self, k0: int, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(the stations' predicted lateral specific force over the window from sample k0,
        the lateral state at its end) for the current parameters, from `state`."""
        block = self.block(k0, state)
        psi, rate, accel = block['psi'], block['psi_rate'], block['psi_accel']
        # the lateral axis of the station's specific force (instruments.specific_force with no pitch)
        lateral_cg = -np.sin(psi) * block['accel'] + np.cos(psi) * block['y_accel']
        out = lateral_cg[:, None] + accel[:, None] * self.positions[:, 0] - rate[:, None] ** 2 * self.positions[:, 1]
        if self._sos is not None and len(out):
            from scipy.signal import sosfilt
            out = sosfilt(self._sos, out, axis=0, zi=self._zi * out[0][None, None, :])[0]
        return out, self.sim.lateral_state.copy()

    def window_residual(self, j: int, state: np.ndarray) -> np.ndarray:
        """Predicted less measured over window j (its settling samples left out)."""
        k0 = self.starts[j]
        predicted, _ = self.simulate(k0, state)
        n = len(predicted)
        if n < self.length:  # the run diverged inside the window: a large, finite residual
            predicted = np.vstack([predicted, np.full((self.length - n, predicted.shape[1]), 1e3)])
        return (predicted[self.settle:] - self.measured[k0 + self.settle:k0 + self.length]).ravel()

    def states(self, x: np.ndarray) -> np.ndarray:
        """Every window's initial state [SI] from the unknowns x (the parameters' theta, then
        each free window's state over STATE_SCALE; an anchored first window's is the run's)."""
        free = x[len(self.fit):].reshape(-1, 4) * STATE_SCALE
        return np.vstack([self._rest[0][None, :], free]) if self.anchored else free

    def unknowns(self, theta: np.ndarray, states: np.ndarray) -> np.ndarray:
        """x of `theta` and every window's state (the inverse of states())."""
        return np.concatenate([theta, (states[int(self.anchored):] / STATE_SCALE).ravel()])

    def residual(self, x: np.ndarray) -> np.ndarray:
        """Every window's residual at unknowns x. (Windows are not joined: continuity
        residuals, tried, brought back the chaos of a whole run.)"""
        self.set_parameters(x[:len(self.fit)])
        return np.concatenate([self.window_residual(j, s) for j, s in enumerate(self.states(x))])

    def fit_states(self, theta: np.ndarray, states: np.ndarray | None = None) -> np.ndarray:
        """Each window's state fitted alone at `theta`, from each of its candidates, the best
        kept: where its predecessor's (already chosen) state ends, or rest if the window does
        not follow one, and its state in `states`. The first window at t = 0 keeps the run's
        initial state. A joint fit's window can sit in a local optimum of its own state that
        the predecessor's end does not (docs/identification.md, starting states)."""
        from scipy.optimize import least_squares
        self.set_parameters(theta)
        chosen: list[np.ndarray] = []
        for j, k0 in enumerate(self.starts):
            if j == 0 and self.anchored:
                chosen.append(self._rest[0].copy())
                continue
            follows = j and k0 == self.starts[j - 1] + self.length
            candidates = [self.simulate(self.starts[j - 1], chosen[-1])[1] if follows else np.zeros(4)]
            if states is not None:
                candidates.append(states[j])
            fits = [least_squares(lambda s: self.window_residual(j, s * STATE_SCALE), guess / STATE_SCALE,
                                  method='lm', max_nfev=200) for guess in candidates]
            chosen.append(min(fits, key=lambda f: f.cost).x * STATE_SCALE)
        return np.array(chosen)

    def sparsity(self):
        """Which unknowns each residual depends on: a window's on the parameters and its own state."""
        from scipy.sparse import lil_matrix
        rows = (self.length - self.settle) * self.measured.shape[1]
        p, w, a = len(self.fit), len(self.starts), int(self.anchored)
        pattern = lil_matrix((rows * w, p + 4 * (w - a)), dtype=np.int8)
        pattern[:, :p] = 1
        for j in range(a, w):
            pattern[j * rows:(j + 1) * rows, p + 4 * (j - a):p + 4 * (j - a) + 4] = 1
        return pattern


def choose_windows(measured: np.ndarray, length: int, noise_rms: float | None = None,
                   from_start: bool = False) -> list[int]:
    """The start samples of the windows to fit: the MAX_WINDOWS consecutive windows with the
    most motion (consecutive, so that each starts from where its predecessor's fit ended),
    less those whose RMS does not pass MOTION_FACTOR times the noise (`noise_rms`, else the
    quietest tenth's RMS). `from_start`: the first MAX_WINDOWS if the sled moves in the first
    (on straight rails the run's start, from a known state, is the only absolute position)."""
    n = len(measured) // length
    if n == 0:
        return []
    rms = np.array([np.sqrt(np.mean(measured[i * length:(i + 1) * length] ** 2)) for i in range(n)])
    rms[~np.isfinite(rms)] = 0.0  # a window with a NaN or inf sample is never fitted (problem_of says so)
    floor = noise_rms if noise_rms else np.percentile(rms, 10)
    span = min(MAX_WINDOWS, n)
    first = int(np.argmax(np.convolve(rms, np.ones(span), mode='valid')))
    if from_start and rms[0] > MOTION_FACTOR * floor:
        first = 0
    return [i * length for i in range(first, first + span) if rms[i] > MOTION_FACTOR * floor]


def fit_from(problem: Mapping[str, Any], theta0: Sequence[float]) -> dict[str, Any]:
    """One joint fit from the parameters `theta0` (run by a worker), its windows' states fitted
    first: the optimum's x, cost, Jacobian and residuals."""
    model = model_of(problem)
    theta0 = np.asarray(theta0, dtype=float)
    return _joint(model, model.unknowns(theta0, model.fit_states(theta0)), FIRST_PASSES)


def polish(problem: Mapping[str, Any], x: np.ndarray) -> dict[str, Any]:
    """A fit of fit_from taken on from its optimum `x` until its windows' states settle."""
    return _joint(model_of(problem), np.asarray(x, dtype=float), POLISH_PASSES)


def model_of(problem: Mapping[str, Any]) -> WindowModel:
    """The WindowModel of a problem (problem_of)."""
    return WindowModel(problem['cfg'], problem['measured'], problem['positions'], problem['rate_hz'],
                       problem['fit'], problem['starts'], problem['blur'])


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


def contact_sides(model: WindowModel, x: np.ndarray) -> dict[str, int]:
    """Samples of the fitted windows in which each fitted slipper parameter acts: a gap of the
    inner or the outer play closed, a front or rear slipper pushing."""
    p = len(model.fit)
    model.set_parameters(x[:p])
    cfg = {**model.cfg, **dict(zip(model.fit, model.nominal * np.exp(x[:p])))}
    p_in, p_out = cfg['slipper.play_inner'], cfg['slipper.play_outer']
    counts = dict.fromkeys(FIT_DEFAULT, 0)
    for j, state in enumerate(model.states(x)):
        block = model.block(model.starts[j], state)
        e = {i: block[f'e{i}'] for i in (1, 2, 3, 4)}  # slippers 1, 3 on the left rail, 2, 4 on the right
        outer = {i: e[i] > p_out if i in (1, 3) else e[i] < -p_out for i in e}  # that gap closed
        inner = {i: e[i] < -p_in if i in (1, 3) else e[i] > p_in for i in e}
        counts['slipper.play_outer'] += int(sum(np.sum(outer[i]) for i in e))
        counts['slipper.play_inner'] += int(sum(np.sum(inner[i]) for i in e))
        counts['slipper.front.stiffness'] += int(sum(np.sum(outer[i] | inner[i]) for i in (1, 2)))
        counts['slipper.rear.stiffness'] += int(sum(np.sum(outer[i] | inner[i]) for i in (3, 4)))
    return counts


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


def identify(records: Mapping[str, tuple[np.ndarray, np.ndarray]], cfg: Mapping[str, Any],
             fit: Sequence[str] = FIT_DEFAULT, workers: int | None = None, scheduler: str | None = None,
             progress: Callable[[int, int], None] | None = None,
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
        ``progress(done, total)`` as fits finish: the starts, then those taken on and the
        profiles' walks (the total grows with each round).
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
    from .sweep import TaskRounds
    done = 0  # fits finished in the rounds before: the starts, those taken on, the profiles' walks

    def round_of(tasks: int):
        nonlocal done
        before, done = done, done + tasks
        return (lambda d, t: progress(before + d, before + t)) if progress else None
    with TaskRounds(workers, scheduler, cfg) as rounds:
        fits = rounds.run(fit_from, [(problem, s) for s in starts], round_of(len(starts)))
        # a window's state can stay in a local optimum of its own through a start's joint fit: the
        # starts that end near the best go on, their windows' states fitted again between passes
        lowest = min(f['cost'] for f in fits)
        near = [i for i, f in enumerate(fits) if f['cost'] <= POLISH_WITHIN * lowest]
        polished = rounds.run(polish, [(problem, fits[i]['x']) for i in near], round_of(len(near)))
        for i, f in zip(near, polished):
            f['evaluations'] += fits[i]['evaluations']
            fits[i] = f
        best = min(fits, key=lambda f: f['cost'])
        variance = residual_variance(problem, best)
        profiled = {}
        split = _even_split(problem, best, variance)
        if split:
            target = best['cost'] + 0.5 * CHI2_95[1] * variance
            tasks = [(problem, best['x'], k, side, target) for k in split for side in (-1.0, 1.0)]
            ends = rounds.run(profile_bound, tasks, round_of(len(tasks)))
            profiled = {k: (ends[2 * n][0], ends[2 * n + 1][0]) for n, k in enumerate(split)}
            best['evaluations'] += sum(e[1] for e in ends)
    return _result(problem, best, fits, variance, profiled, time.monotonic() - began)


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


def problem_of(records: Mapping[str, tuple[np.ndarray, np.ndarray]], cfg: Mapping[str, Any],
               fit: Sequence[str], rail_from_seed: bool = False) -> dict[str, Any]:
    """What every start of the fit needs, checked: the stations' lateral series on one grid
    from t = 0, their positions, the windows, and the configuration the model runs with (on
    straight rails if the nominal file's rail is generated and not `rail_from_seed`)."""
    if not records:
        raise ConfigError('no station records: the bag has no /sled/imu/<station> topic')
    for name in fit:
        spec = spec_of(name)
        if spec is None or spec.kind is not float:
            raise ConfigError(f'--fit {name}: not a numeric sled parameter')
        if not cfg[name] > 0:
            raise ConfigError(f'--fit {name}: its nominal value must be positive to be fitted (it is {cfg[name]:g})')
    stations = list(records)
    placed = cfg['instruments.stations']
    unplaced = [s for s in stations if s not in placed]
    if unplaced:
        raise ConfigError(f'station {", ".join(unplaced)}: the nominal file does not place it '
                          f'(instruments.stations: {", ".join(placed) or "none"})')
    t0, _ = records[stations[0]]
    if len(t0) < 4:
        raise ConfigError(f'station {stations[0]}: {len(t0)} samples: too little of the run to fit')
    rate_hz = round(1.0 / float(np.median(np.diff(t0))), 6)
    n = min(len(records[s][0]) for s in stations)
    measured = np.empty((n, len(stations)))
    for i, s in enumerate(stations):
        t, accel = records[s]
        k = np.rint(np.asarray(t[:n]) * rate_hz).astype(np.int64)
        if k[0] != 0 or np.any(np.diff(k) != 1):
            raise ConfigError(f'station {s}: its samples are not a run from t = 0 at one rate (a gap, or a record '
                              'that does not start with the run)')
        measured[:, i] = accel[:n, 1]
    positions = np.array([[cfg[f'instruments.{s}.x'], cfg[f'instruments.{s}.y']] for s in stations])
    length = int(round(WINDOW_S * rate_hz))
    nonfinite = nonfinite_samples(measured, stations, rate_hz)
    every = np.array([np.mean(measured[i * length:(i + 1) * length] ** 2) for i in range(n // length)])
    every = every[np.isfinite(every)]
    noise_variance = sensor_noise_variance(cfg, rate_hz) or (float(np.percentile(every, 10)) if len(every) else 0.0)
    windows = choose_windows(measured, length, math.sqrt(noise_variance), from_start=_straight(cfg))
    if len(windows) < MIN_WINDOWS:
        raise ConfigError(f'{n / rate_hz:.2f} s of record with {len(windows)} window(s) of motion: too little of '
                          f'the run to fit (at least {MIN_WINDOWS} windows of {WINDOW_S:g} s in which the sled moves '
                          'beyond twice the noise: does a slipper touch the rail?)'
                          + (f'; {nonfinite}, and the windows that hold them are left out' if nonfinite else ''))
    unknown_rail = rail_unknown(cfg, rail_from_seed)
    model_cfg = resolve({**cfg, 'rail.amplitude': 0.0}) if unknown_rail else dict(cfg)
    return {'cfg': model_cfg, 'unknown_rail': unknown_rail, 'blur': rail_blur(cfg) if unknown_rail else (0.0, 0.0),
            'fit': list(fit), 'measured': measured,
            'positions': positions, 'rate_hz': rate_hz,
            'starts': windows, 'stations': stations, 'length': length, 'noise_variance': noise_variance,
            'nonfinite': nonfinite}


def nonfinite_samples(measured: np.ndarray, stations: Sequence[str], rate_hz: float) -> str:
    """What a record holds that is not a number, named: '3 samples are NaN or inf (the first at
    1.234 s, station nose)', or '' when every sample is a number."""
    bad = ~np.isfinite(measured)
    if not bad.any():
        return ''
    k, column = np.argwhere(bad)[0]
    count = int(bad.sum())
    return (f'{count} sample{"s are" if count > 1 else " is"} NaN or inf (the first at {k / rate_hz:.3f} s, station '
            f'{stations[column]})')


def sensor_noise_variance(cfg: Mapping[str, Any], rate_hz: float) -> float:
    """The variance of the stations' noise as the nominal file states it (white noise through
    the anti-alias filter) [(m/s^2)^2]; 0 if it states none (then the record's quietest tenth
    stands for the noise)."""
    if not cfg['instruments.noise_density'] > 0:
        return 0.0
    from .model.instruments import SensorModel
    return SensorModel(rate_hz, cfg['instruments.noise_density'], cfg['instruments.bandwidth_hz']).covariance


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


def _sd_along(fit: Mapping[str, Any], variance: float, windows: int, directions: np.ndarray) -> np.ndarray:
    """The standard deviation of each row of `directions` (combinations of the unknowns): the
    larger of the two covariances' (covariances)."""
    spreads = [np.einsum('ij,jk,ik->i', directions, c, directions) for c in covariances(fit, variance, windows)]
    return np.sqrt(np.clip(np.maximum(*spreads), 0.0, None))


def _intervals(fit: Mapping[str, Any], variance: float, windows: int) -> tuple[np.ndarray, np.ndarray]:
    """(theta, the standard deviation of each unknown) at one optimum."""
    return fit['x'], _sd_along(fit, variance, windows, np.eye(len(fit['x'])))


def residual_variance(problem: Mapping[str, Any], best: Mapping[str, Any]) -> float:
    """The residual variance per independent sample at the best fit [(m/s^2)^2]: measured from
    the residuals, times their correlation time (correlation_factor)."""
    residual = best['residual']
    dof = max(1, len(residual) - len(best['x']))
    return float(residual @ residual) / dof * correlation_factor(residual, len(problem['stations']))


def _even_split(problem: Mapping[str, Any], best: Mapping[str, Any], variance: float) -> tuple[int, int] | None:
    """The indices of the two plays if both are fitted and the curvature interval of their
    split (half the difference of their logarithms) reaches across equal plays. Near equal
    plays the model is even in the split (on straight rails exactly: exchanging the plays
    changes nothing), so the cost is flat there to first order and the curvature interval
    means nothing; the plays' intervals are then profiled (profile_bound)."""
    fit = problem['fit']
    if not {'slipper.play_inner', 'slipper.play_outer'} <= set(fit):
        return None
    i, o = fit.index('slipper.play_inner'), fit.index('slipper.play_outer')
    direction = np.zeros(len(best['x']))
    direction[i], direction[o] = 0.5, -0.5
    split = float(direction @ best['x'])
    sd = float(_sd_along(best, variance, len(problem['starts']), direction[None, :])[0])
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


def _result(problem, best, fits, variance, profiled, seconds) -> Identification:
    """Estimates from the best fit; each 95 % interval spans the interval (_sd_along) of every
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
        theta, sd = _intervals(f, variance, len(problem['starts']))
        reach = np.minimum(Z95 * sd[:p], MAX_LOG_REACH)  # an unconstrained parameter: a finite, very wide interval
        low = np.minimum(low, nominal * np.exp(theta[:p] - reach))
        high = np.maximum(high, nominal * np.exp(theta[:p] + reach))
    for k, (lo, hi) in profiled.items():
        low[k], high[k] = nominal[k] * np.exp(lo), nominal[k] * np.exp(hi)
    plays_trade = _straight(cfg) and {'slipper.play_inner', 'slipper.play_outer'} <= set(fit)
    if plays_trade:
        # on straight rails (the model's, so on rails not known too) a beam's two slippers see one
        # displacement, and the plays exchanged explain the run as well: only the yaw's (D/2) sin psi
        # terms tell them apart, far below the noise, or on unknown rails the rails' spread, which
        # the run's own realisation may tell the other way. Each play's interval spans both plays'.
        i, o = fit.index('slipper.play_inner'), fit.index('slipper.play_outer')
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
                        'as a disturbance; a survey of the rails (rail.file) would pin the plays down')
    if problem.get('nonfinite'):
        warnings.append(f'{problem["nonfinite"]}: left out of the fit with the windows that hold them')
    excess = float(np.mean(residual**2)) / problem['noise_variance']
    if excess > NOISE_EXCESS:
        warnings.append(f'the fit leaves {excess:.1f} times the noise\'s variance: a '
                        'local optimum, or a model that does not match this run (another rail?); the estimates may '
                        'be off by more than their intervals')
    signal = problem['measured'][np.concatenate([np.arange(k, k + problem['length']) for k in problem['starts']])]
    nrmse = float(np.sqrt(np.mean(residual**2)) / np.sqrt(np.mean(signal**2)))
    return Identification(estimates, nrmse, seconds, sum(f['evaluations'] for f in fits), warnings,
                          [k / problem['rate_hz'] for k in problem['starts']], {'problem': problem, 'best': best})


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


def _straight(cfg: Mapping[str, Any]) -> bool:
    return cfg['rail.amplitude'] == 0 and not cfg['rail.file']


def rail_unknown(cfg: Mapping[str, Any], rail_from_seed: bool = False) -> bool:
    """Whether the nominal file's rails are a generated realisation that is not the run's."""
    return not rail_from_seed and not cfg['rail.file'] and cfg['rail.amplitude'] > 0


def rail_blur(cfg: Mapping[str, Any]) -> tuple[float, float]:
    """The standard deviations of the left and right rails' offsets under a slipper, from the
    nominal file's statistics (each generated rail is scaled to its RMS: rail.amplitude, and
    right_ratio times it on the right) [m]: on rails it does not know, the model's slipper
    forces are those expected over that distribution (Simulation's contact_blur)."""
    return cfg['rail.amplitude'], cfg['rail.amplitude'] * cfg['rail.right_ratio']
