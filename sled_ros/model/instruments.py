"""Virtual accelerometers at payload stations: rigid-body kinematics of the simulated motion
and a sensor model. No ROS (the stream publishes them as /sled/imu/<station>).

Kinematics. A station sits at r = (x, y, z) in body axes (x forward of the c.g., y left, z up,
REP-103). The body's orientation is yaw psi about z, then pitch theta about y, as on
/sled/odom: R = Rz(psi) Ry(theta) (positive theta puts the nose down, as z_b - L1 theta in the
vertical model). The c.g. accelerates by (dU/dt, ydd, zdd) in the track frame, so the station
accelerates by a_cg + Rdd r there, and its accelerometer's axes read

    a_body = R^T (a_cg + Rdd r) = R^T a_cg + alpha x r + omega x (omega x r)

(exact rigid-body kinematics, no small-angle step: it holds the angular acceleration and the
centripetal terms, (psidd x - psid^2 y) on the lateral axis for instance). An accelerometer
reads specific force (REP-145), the acceleration less gravity: `specific_force` adds
R^T (0, 0, g) = g (-sin theta, 0, cos theta), so that a sled at rest reads +9.80665 m/s^2 on
z. A gyro reads the body rates, `body_rates` = omega = (-psid sin theta, thetad, psid cos theta).

Sensor model, the same for every station and axis, as a MEMS accelerometer and its ADC:
1. the specific force, plus a bias: a turn-on bias drawn once (standard deviation `bias`
   [m/s^2]) and a random walk (`bias_walk` [m/s^2/sqrt(s)]: after t seconds its standard
   deviation is bias_walk sqrt(t)); 0: none;
2. plus white noise of one-sided density `noise_density` [m/s^2/sqrt(Hz)]: at the sample rate
   fs its standard deviation is noise_density sqrt(fs / 2); 0: none;
3. the anti-alias low-pass at `bandwidth_hz`, over the signal and its noise together: a 4-pole
   Butterworth filter (scipy.signal.butter: digital, by the bilinear transform with the corner
   prewarped, so -3 dB at bandwidth_hz), applied causally from rest in the first sample's
   level; 0: none;
4. clipping at +-`range` [m/s^2]; 0: none.
Noise and bias are drawn from `seed` and the station's index, so runs repeat. With every
term 0 the output is the exact specific force. The model keeps its filter, noise and bias
state, so that a run streamed in chunks reads as the same run in one piece.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from . import frames
from .units import G

FILTER_ORDER = 4


@dataclass(frozen=True)
class Station:
    name: str
    x: float  # [m] forward of the c.g.
    y: float  # [m] left of it
    z: float  # [m] above it

    @property
    def position(self) -> np.ndarray:
        return np.array([self.x, self.y, self.z])


def cg_motion(channels) -> tuple:
    """What every station's acceleration in a block shares: (the frames.Attitude, the c.g.'s
    acceleration in body axes (n, 3) [m/s^2], omega and alpha in body axes [rad/s, rad/s^2]),
    from a run's channels (accel, y_accel, z_accel, psi, theta with their rates and accelerations)."""
    get = lambda key: np.asarray(channels[key], dtype=float)  # noqa: E731
    dpsi, ddpsi, dth, ddth = map(get, ('psi_rate', 'psi_accel', 'theta_rate', 'theta_accel'))
    attitude = frames.Attitude(get('psi'), get('theta'))
    a = np.empty((len(dpsi), 3))
    a[:, 0], a[:, 1], a[:, 2] = attitude.to_body(get('accel'), get('y_accel'), get('z_accel'))
    return attitude, a, attitude.angular_velocity(dth, dpsi), attitude.angular_acceleration(dth, dpsi, ddth, ddpsi)


def station_acceleration(channels, station: Station, motion: tuple | None = None) -> np.ndarray:
    """(n, 3) kinematic acceleration of the station in body axes (along, lateral, vertical)
    [m/s^2], from a run's channels (cg_motion, or its `motion` taken already): a_body = R^T a_cg
    + alpha x r + omega x (omega x r), with the body's angular velocity omega = (-psid sin theta,
    thetad, psid cos theta) for R = Rz(psi) Ry(theta) and alpha its derivative, all elementwise
    (the same as R^T (a_cg + Rdd r))."""
    _, a, w, alpha = motion or cg_motion(channels)
    out = a.copy()
    r = station.position
    wr = (w[1] * r[2] - w[2] * r[1], w[2] * r[0] - w[0] * r[2], w[0] * r[1] - w[1] * r[0])  # omega x r
    out[:, 0] += alpha[1] * r[2] - alpha[2] * r[1] + w[1] * wr[2] - w[2] * wr[1]
    out[:, 1] += alpha[2] * r[0] - alpha[0] * r[2] + w[2] * wr[0] - w[0] * wr[2]
    out[:, 2] += alpha[0] * r[1] - alpha[1] * r[0] + w[0] * wr[1] - w[1] * wr[0]
    return out


def body_rates(channels) -> np.ndarray:
    """(n, 3) angular velocity of the body in body axes [rad/s]: what a gyro reads,
    (-psid sin theta, thetad, psid cos theta) for R = Rz(psi) Ry(theta)."""
    get = lambda key: np.asarray(channels[key], dtype=float)  # noqa: E731
    return np.column_stack(frames.angular_velocity(get('theta'), get('theta_rate'), get('psi_rate')))


def specific_force(channels, station: Station, motion: tuple | None = None) -> np.ndarray:
    """(n, 3) specific force at the station in body axes [m/s^2]: the station's acceleration
    less gravity, what an accelerometer reads (REP-145: +G on z at rest). `motion`: the
    block's cg_motion, where several stations share it."""
    motion = motion or cg_motion(channels)
    out = station_acceleration(channels, station, motion)
    out[:, 0] -= G * motion[0].st
    out[:, 2] += G * motion[0].ct
    return out


def sensor_problem(cfg, rate_hz: float) -> str | None:
    """Why the configuration's accelerometers cannot sample at rate_hz (None when they can):
    the anti-alias corner must lie below half the sample rate."""
    bandwidth = cfg['instruments.bandwidth_hz']
    if bandwidth >= rate_hz / 2:
        return f'instruments.bandwidth_hz ({bandwidth:g} Hz) must be below half the sample rate ({rate_hz / 2:g} Hz)'
    return None


# The variance a message states for an exact quantity [unit^2]: sensor_msgs/Imu reads an all-zero
# covariance as "unknown", and the simulated truth is known to rounding (a standard deviation of 1e-9).
EXACT_VARIANCE = 1e-18
GYRO_INDEX = 1000  # a station's gyros draw from (seed, GYRO_INDEX + its index): apart from its accelerometer


class SensorModel:
    """One station's accelerometer or gyro (three axes): bias, noise, filter, clipping, with state."""

    def __init__(self, rate_hz: float, noise_density: float = 0.0, bandwidth_hz: float = 0.0,
                 range_: float = 0.0, seed: int = 0, index: int = 0, bias: float = 0.0, bias_walk: float = 0.0):
        if not rate_hz > 0:
            raise ValueError(f'rate_hz must be positive, not {rate_hz}')
        if noise_density < 0 or bandwidth_hz < 0 or range_ < 0 or bias < 0 or bias_walk < 0:
            raise ValueError('noise_density, bandwidth_hz, range, bias and bias_walk must be >= 0')
        problem = sensor_problem({'instruments.bandwidth_hz': bandwidth_hz}, rate_hz)
        if problem:
            raise ValueError(problem)
        self.rate_hz = float(rate_hz)
        self.sigma = noise_density * np.sqrt(rate_hz / 2.0)  # the one-sided density over 0 .. fs/2
        self.range, self.bandwidth_hz = range_, bandwidth_hz
        self._rng = np.random.default_rng([seed, index])
        # the bias of each axis, from generators of their own (the noise repeats without them)
        self._bias = np.random.default_rng([seed, index, 1]).normal(0.0, bias, 3) if bias > 0 else np.zeros(3)
        self.bias_sd, self.bias_walk = bias, bias_walk
        self._walk_step = bias_walk / np.sqrt(rate_hz)  # per sample: bias_walk sqrt(dt)
        self._walk_rng = np.random.default_rng([seed, index, 2])
        self._sos = self._zi = None
        if bandwidth_hz > 0:
            from scipy.signal import butter, sosfilt_zi
            self._sos = butter(FILTER_ORDER, bandwidth_hz, fs=rate_hz, output='sos')
            self._zi_unit = sosfilt_zi(self._sos)[:, :, None]  # the steady state of a unit input

    @functools.cached_property
    def covariance(self) -> float:
        """Variance of each axis' noise at the output [(m/s^2)^2] (the diagonal of the Imu
        covariance): the white noise through the filter, sigma^2 times the sum of the squared
        impulse response."""
        if self._sos is None:
            return self.sigma**2
        from scipy.signal import sosfilt
        impulse = np.zeros(int(40 * self.rate_hz / self.bandwidth_hz) + 64)  # decayed long before its end
        impulse[0] = 1.0
        return float(self.sigma**2 * np.sum(sosfilt(self._sos, impulse) ** 2))

    def variance(self, t_s: np.ndarray) -> np.ndarray:
        """Variance of each axis' error at times t_s [s] of the run [unit^2], what the message's
        covariance states: the output noise (`covariance`), the turn-on bias and the walk's spread
        by then (bias^2 + bias_walk^2 t), never below EXACT_VARIANCE."""
        t = np.asarray(t_s, dtype=float)
        return np.maximum(self.covariance + self.bias_sd**2 + self.bias_walk**2 * t, EXACT_VARIANCE)

    def __call__(self, force: np.ndarray) -> np.ndarray:
        """The sensor's output for the next samples of (n, 3) specific force [m/s^2]."""
        out = np.array(force, dtype=float, copy=True)
        if not len(out):
            return out
        if self._walk_step > 0:
            walk = self._bias + np.cumsum(self._walk_rng.normal(0.0, self._walk_step, out.shape), axis=0)
            out += walk
            self._bias = walk[-1].copy()
        elif self._bias.any():
            out += self._bias
        if self.sigma > 0:
            out += self._rng.normal(0.0, self.sigma, out.shape)
        if self._sos is not None:
            from scipy.signal import sosfilt
            if self._zi is None:  # in the first sample's level, as the sled sits at the start
                self._zi = self._zi_unit * out[0][None, None, :]
            out, self._zi = sosfilt(self._sos, out, axis=0, zi=self._zi)
        if self.range > 0:
            np.clip(out, -self.range, self.range, out=out)
        return out

    def snapshot(self):
        return ((None if self._zi is None else self._zi.copy()), self._rng.bit_generator.state, self._bias.copy(),
                self._walk_rng.bit_generator.state)

    def restore(self, snapshot) -> None:
        zi, state, bias, walk_state = snapshot
        self._zi = None if zi is None else zi.copy()
        self._rng.bit_generator.state = state
        self._bias = bias.copy()
        self._walk_rng.bit_generator.state = walk_state


def station_sensors(cfg, rate_hz: float) -> list[tuple[Station, SensorModel]]:
    """Each configured station with its accelerometer, in the order of instruments.stations:
    what a run's /sled/imu/<station> messages carry (sled_ros.telemetry.stream)."""
    return [(Station(name, *(cfg[f'instruments.{name}.{axis}'] for axis in 'xyz')),
             SensorModel(rate_hz, cfg['instruments.noise_density'], cfg['instruments.bandwidth_hz'],
                         cfg['instruments.range'], cfg['instruments.seed'], index, cfg['instruments.bias'],
                         cfg['instruments.bias_walk']))
            for index, name in enumerate(cfg['instruments.stations'])]
