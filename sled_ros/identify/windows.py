"""The window model of an identification: the record cut into short windows, each predicted by
the lateral model from a state of its own, and the problem every start of the fit shares (no ROS)."""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from ..model.parameters import ConfigError, resolve, spec_of
from ..model.simulation import Simulation
from .rails import rail_blur, rail_unknown, straight

PLAYS = ('slipper.play_inner', 'slipper.play_outer')  # the two gaps, which trade places without the rails
FIT_DEFAULT = (*PLAYS, 'slipper.front.stiffness', 'slipper.rear.stiffness')
WINDOW_S = 0.1  # length of a fitted window [s]
SETTLE_S = 0.01  # the start of each window left out of the residual: the sensor filter settling [s]
MAX_WINDOWS = 24  # consecutive windows fitted: the 2.4 s of the run with the most motion
MOTION_FACTOR = 2.0  # a window is fitted if its RMS exceeds the noise's by this factor
MIN_WINDOWS = 2
STATE_SCALE = np.array([1e-3, 1e-3, 1e-2, 1e-2])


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
        # each fitted parameter's valid range: a start that wanders (where no gap closes the cost
        # is flat) is held at its edge, not refused as an invalid configuration
        specs = [spec_of(name) for name in self.fit]
        self.value_low = np.array([np.nextafter(max(s.low or 0.0, 0.0), math.inf) for s in specs])
        self.value_high = np.array([math.inf if s.high is None else s.high for s in specs])
        self.evaluations = 0
        bandwidth = self.cfg['instruments.bandwidth_hz']
        self._sos = self._zi = None
        if bandwidth > 0:
            from scipy.signal import butter, sosfilt_zi
            from ..model.instruments import FILTER_ORDER
            self._sos = butter(FILTER_ORDER, bandwidth, fs=rate_hz, output='sos')
            self._zi = sosfilt_zi(self._sos)[:, :, None]

    def set_parameters(self, theta: np.ndarray) -> None:
        """theta: log of each fitted parameter over its nominal value (held in its valid range)."""
        with np.errstate(over='ignore'):
            values = np.clip(self.nominal * np.exp(theta), self.value_low, self.value_high)
        self.sim.set_parameters({name: float(v) for name, v in zip(self.fit, values)})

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


def model_of(problem: Mapping[str, Any]) -> WindowModel:
    """The WindowModel of a problem (problem_of)."""
    return WindowModel(problem['cfg'], problem['measured'], problem['positions'], problem['rate_hz'],
                       problem['fit'], problem['starts'], problem['blur'])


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
    windows = choose_windows(measured, length, math.sqrt(noise_variance), from_start=straight(cfg))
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
    from ..model.instruments import SensorModel
    return SensorModel(rate_hz, cfg['instruments.noise_density'], cfg['instruments.bandwidth_hz']).covariance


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
