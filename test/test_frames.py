"""REP-103 frames: /sled/odom's twist in the child (body) frame, the gyros' rates; old bags read by
their own convention. Checked against the pose with an independent reader and rotations written out."""

import json
import math

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from helpers import REFERENCE_BAG, SHORT, config_file, sled
from sled_ros.analysis.recorded import read_run


def rotation(q: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotation matrices of unit quaternions (n, 4) as (w, x, y, z): body to parent."""
    w, x, y, z = q.T
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def messages(bag, topic):
    with AnyReader([bag]) as reader:
        (connection,) = [c for c in reader.connections if c.topic == topic]
        return [reader.deserialize(raw, connection.msgtype) for _, _, raw in reader.messages([connection])]


@pytest.fixture(scope='module')
def run_bag(tmp_path_factory):
    folder = tmp_path_factory.mktemp('frames')
    # 5 kHz: central differences of the pose within 1e-3 of the slipper impacts' motion
    assert sled('run', '--config', config_file(folder, SHORT), '--rate-hz', '5000', '--out', folder / 'run').returncode == 0
    return folder / 'run'


@pytest.fixture(scope='module')
def odom(run_bag):
    msgs = messages(run_bag, '/sled/odom')
    vec = lambda f: np.array([[f(m).x, f(m).y, f(m).z] for m in msgs])  # noqa: E731
    return {'t': np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in msgs]),
            'p': vec(lambda m: m.pose.pose.position),
            'q': np.array([[m.pose.pose.orientation.w, m.pose.pose.orientation.x, m.pose.pose.orientation.y,
                            m.pose.pose.orientation.z] for m in msgs]),
            'v': vec(lambda m: m.twist.twist.linear), 'w': vec(lambda m: m.twist.twist.angular),
            'frames': (msgs[0].header.frame_id, msgs[0].child_frame_id)}


def test_the_odometry_is_the_pose_of_sled_in_track(odom):
    assert odom['frames'] == ('track', 'sled')


def test_the_linear_twist_is_the_pose_s_derivative_in_body_axes(odom):
    t, p, q = odom['t'], odom['p'], odom['q']
    velocity = (p[2:] - p[:-2]) / (t[2:] - t[:-2])[:, None]  # central differences, track axes
    body = np.einsum('nji,nj->ni', rotation(q[1:-1]), velocity)  # R^T v
    # 300 m/s along, 0.3 m/s across: in track axes the lateral twist would be off by u psi, 0.3 m/s
    assert np.abs(body - odom['v'][1:-1]).max() < 2e-3


def test_the_angular_twist_is_the_body_rate_of_the_orientation(odom):
    t, q = odom['t'], odom['q']
    dq = (q[2:] - q[:-2]) / (t[2:] - t[:-2])[:, None]
    (w0, x0, y0, z0), (w1, x1, y1, z1) = q[1:-1].T, dq.T
    rates = 2 * np.stack([w0 * x1 - x0 * w1 - (y0 * z1 - z0 * y1),  # 2 vec(conj(q) dq/dt)
                          w0 * y1 - y0 * w1 - (z0 * x1 - x0 * z1),
                          w0 * z1 - z0 * w1 - (x0 * y1 - y0 * x1)], -1)
    assert np.abs(rates - odom['w'][1:-1]).max() < 2e-3


def test_the_gyros_read_the_odometry_s_angular_twist_exactly(run_bag, odom):
    gyro = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z]
                     for m in messages(run_bag, '/sled/imu/payload')])
    assert np.array_equal(gyro, odom['w'])


def test_the_acceleration_is_the_track_velocity_s_derivative_in_body_axes(run_bag, odom):
    msgs = messages(run_bag, '/sled/accel')
    assert msgs[0].header.frame_id == 'sled'
    accel = np.array([[m.accel.linear.x, m.accel.linear.y, m.accel.linear.z] for m in msgs])
    R = rotation(odom['q'])
    velocity = np.einsum('nij,nj->ni', R, odom['v'])  # R v_body: the track-axis velocity
    t = odom['t']
    derivative = (velocity[2:] - velocity[:-2]) / (t[2:] - t[:-2])[:, None]
    body = np.einsum('nji,nj->ni', R[1:-1], derivative)
    # within 0.5 % of the largest (19 m/s^2 at the impacts, which the differences smooth)
    assert np.abs(body - accel[1:-1]).max() < 5e-3 * np.abs(accel).max()


def test_an_old_bag_reads_by_its_own_convention_its_twist_in_track_axes():
    """bags/reference was recorded before the change: its twist is track-axis (as its statuses,
    without the frames key, say), so its lateral rate is the message's own field."""
    msgs = messages(REFERENCE_BAG, '/sled/odom')
    run = read_run(REFERENCE_BAG)
    assert np.array_equal(run.telemetry['y_rate'], [m.twist.twist.linear.y for m in msgs])
    assert np.array_equal(run.telemetry['psi_rate'], [m.twist.twist.angular.z for m in msgs])


def test_an_old_bag_analyses_to_the_numbers_of_the_same_run_recorded_now(tmp_path):
    from test_recording import REFERENCE_COMMAND
    assert sled(*REFERENCE_COMMAND, '--out', tmp_path / 'now').returncode == 0
    old = json.loads(sled('analyze', REFERENCE_BAG, '--json').stdout)
    now = json.loads(sled('analyze', tmp_path / 'now', '--json').stdout)
    for channel, stats in old['channels'].items():
        for key, value in stats.items():
            assert math.isclose(value, now['channels'][channel][key], rel_tol=1e-9), (channel, key)
    for phase in ('accelerate', 'coast', 'brake'):
        assert old['predicted'][phase]['speed'] == pytest.approx(now['predicted'][phase]['speed'], rel=1e-9), phase
        assert old['predicted'][phase]['thrust'] == pytest.approx(now['predicted'][phase]['thrust'], rel=1e-9), phase
