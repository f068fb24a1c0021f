"""The track frame and the sled's body frame, and the run's motion in either (no ROS).

Frames (REP-103). `track`: x along the track, y left, z up, fixed. `sled`: the body, x
forward of the c.g., y left, z up, at orientation R = Rz(psi) Ry(theta) in the track frame (yaw
psi about z, then pitch theta about y, no roll; positive theta puts the nose down).

The model's channels are track-axis: the c.g.'s velocity (u, y_rate, z_rate) and acceleration
(accel, y_accel, z_accel) in track axes, the Euler angles' rates and accelerations. The
messages carry the motion as ROS defines it (nav_msgs/Odometry: the twist in the child frame):
the velocity and acceleration in body axes, R^T v; the angular velocity in body axes, the
gyros' omega = (-psid sin theta, thetad, psid cos theta), and its derivative alpha. Each
conversion is exact, and `track_channels` inverts `body_motion` (to rounding).
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

SLIPPER_FRAME = 'slipper_{}'  # a slipper's frame on /tf_static, by its joint (a station may be 'front_left')
BEAMS = ('front_beam', 'rear_beam')  # the slipper beams' frames, at their middles
TWIST = ('vx', 'vy', 'vz', 'wx', 'wy', 'wz')  # body velocity [m/s], body angular velocity [rad/s]
ACCEL = ('ax', 'ay', 'az', 'alpha_x', 'alpha_y', 'alpha_z')  # body acceleration [m/s^2], [rad/s^2]
TRACK_RATES = ('u', 'y_rate', 'z_rate', 'theta_rate', 'psi_rate')
TRACK_ACCELS = ('accel', 'y_accel', 'z_accel', 'theta_accel', 'psi_accel')


def fixed_frames(cfg: Mapping) -> dict[str, tuple[float, float, float]]:
    """The frames fixed to the sled, by name, each its origin in the `sled` frame [m] (axes as the
    sled's): every station (instruments.<station>.x/y/z), the two slipper beams (l_front ahead
    and l_rear behind the c.g., at its height) and the four lateral slippers at the beams' ends
    (half the gauge to each side), named slipper_<joint>."""
    out = {name: tuple(float(cfg[f'instruments.{name}.{axis}']) for axis in 'xyz') for name in cfg['instruments.stations']}
    out[BEAMS[0]], out[BEAMS[1]] = (float(cfg['lateral.l_front']), 0.0, 0.0), (-float(cfg['lateral.l_rear']), 0.0, 0.0)
    half = 0.5 * cfg['lateral.gauge']
    for joint, x, y in (('front_left', cfg['lateral.l_front'], half), ('front_right', cfg['lateral.l_front'], -half),
                        ('rear_left', -cfg['lateral.l_rear'], half), ('rear_right', -cfg['lateral.l_rear'], -half)):
        out[SLIPPER_FRAME.format(joint)] = (float(x), float(y), 0.0)
    return out


class Attitude:
    """R = Rz(psi) Ry(theta) of a run's samples, elementwise, its sines and cosines taken once
    (a block's stations share them)."""

    def __init__(self, psi, theta):
        self.cp, self.sp, self.ct, self.st = np.cos(psi), np.sin(psi), np.cos(theta), np.sin(theta)

    def to_body(self, x, y, z) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """R^T (x, y, z): a track-axis vector in body axes."""
        bx, by = self.cp * x + self.sp * y, -self.sp * x + self.cp * y  # Rz^T, then Ry^T
        return self.ct * bx - self.st * z, by, self.st * bx + self.ct * z

    def to_track(self, x, y, z) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """R (x, y, z): a body-axis vector in track axes."""
        tx, tz = self.ct * x + self.st * z, -self.st * x + self.ct * z  # Ry, then Rz
        return self.cp * tx - self.sp * y, self.sp * tx + self.cp * y, tz

    def angular_velocity(self, theta_rate, psi_rate) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """omega in body axes [rad/s]: (-psid sin theta, thetad, psid cos theta)."""
        return -psi_rate * self.st, np.asarray(theta_rate, dtype=float), psi_rate * self.ct

    def angular_acceleration(self, theta_rate, psi_rate, theta_accel, psi_accel):
        """alpha = d omega / dt in body axes [rad/s^2] (the same vector as in the track frame's
        derivative, for omega x omega = 0)."""
        return (-psi_accel * self.st - psi_rate * theta_rate * self.ct, np.asarray(theta_accel, dtype=float),
                psi_accel * self.ct - psi_rate * theta_rate * self.st)


def to_body(psi, theta, x, y, z) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """R^T (x, y, z): a track-axis vector in body axes, elementwise."""
    return Attitude(psi, theta).to_body(x, y, z)


def to_track(psi, theta, x, y, z) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """R (x, y, z): a body-axis vector in track axes, elementwise."""
    return Attitude(psi, theta).to_track(x, y, z)


def angular_velocity(theta, theta_rate, psi_rate) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """omega in body axes [rad/s]: (-psid sin theta, thetad, psid cos theta)."""
    return Attitude(0.0, theta).angular_velocity(theta_rate, psi_rate)


def angular_acceleration(theta, theta_rate, psi_rate, theta_accel, psi_accel):
    """alpha = d omega / dt in body axes [rad/s^2] (Attitude.angular_acceleration)."""
    return Attitude(0.0, theta).angular_acceleration(theta_rate, psi_rate, theta_accel, psi_accel)


def body_motion(channels: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """TWIST and ACCEL from a run's track-axis channels (psi, theta with their rates and
    accelerations; u, y_rate, z_rate; accel, y_accel, z_accel)."""
    get = lambda key: np.asarray(channels[key], dtype=float)  # noqa: E731
    r = Attitude(get('psi'), get('theta'))
    out = dict(zip(TWIST[:3], r.to_body(get('u'), get('y_rate'), get('z_rate'))))
    out.update(zip(TWIST[3:], r.angular_velocity(get('theta_rate'), get('psi_rate'))))
    out.update(zip(ACCEL[:3], r.to_body(get('accel'), get('y_accel'), get('z_accel'))))
    out.update(zip(ACCEL[3:], r.angular_acceleration(get('theta_rate'), get('psi_rate'), get('theta_accel'),
                                                     get('psi_accel'))))
    return out


def track_channels(fields: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The track-axis channels (TRACK_RATES, TRACK_ACCELS) from psi, theta and the body motion:
    the inverse of body_motion. Only the groups whose fields are present."""
    get = lambda key: np.asarray(fields[key], dtype=float)  # noqa: E731
    r = Attitude(get('psi'), get('theta'))
    out: dict[str, np.ndarray] = {}
    if all(k in fields for k in TWIST):
        out['u'], out['y_rate'], out['z_rate'] = r.to_track(get('vx'), get('vy'), get('vz'))
        out['theta_rate'], out['psi_rate'] = get('wy'), get('wz') / r.ct
    if all(k in fields for k in ACCEL) and 'psi_rate' in out:
        out['accel'], out['y_accel'], out['z_accel'] = r.to_track(get('ax'), get('ay'), get('az'))
        out['theta_accel'] = get('alpha_y')
        out['psi_accel'] = (get('alpha_z') + out['psi_rate'] * out['theta_rate'] * r.st) / r.ct
    return out
