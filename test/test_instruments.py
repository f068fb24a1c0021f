"""Virtual accelerometers: station kinematics against finite differences of the recorded
motion, and the sensor model's conventions (noise density, filter, clipping, state)."""

import numpy as np
import pytest
from scipy.signal import welch

from sled_ros.model import Simulation
from sled_ros.model.instruments import SensorModel, Station, body_rates, specific_force, station_acceleration

NOSE = Station('nose', 2.4, 0.3, 0.5)


def rotation(psi, theta):
    """Rz(psi) Ry(theta), written out independently of the module."""
    cz, sz, cy, sy = np.cos(psi), np.sin(psi), np.cos(theta), np.sin(theta)
    return np.array([[cz * cy, -sz, cz * sy], [sz * cy, cz, sz * sy], [-sy, 0.0, cy]])


def test_station_kinematics_are_the_second_derivative_of_the_station_s_recorded_position():
    rate = 20000.0  # finite differences err by (w h)^2 / 12: 1.6e-4 for the 138-Hz slipper modes
    sim = Simulation({'initial.psi': 0.004, 'initial.theta': 0.004, 'initial.y': 3e-4,
                      'profile.u0': 300.0, 'profile.u_max': 300.0, 'profile.hold_s': 0.5}, model='both', rate_hz=rate)
    b = sim.run()
    position = np.array([np.array([x, y, z]) + rotation(psi, th) @ NOSE.position
                         for x, y, z, psi, th in zip(b['x'], b['y'], b['z'], b['psi'], b['theta'])])
    second = (position[2:] - 2 * position[1:-1] + position[:-2]) * rate**2  # at the middle samples
    fd_body = np.array([rotation(psi, th).T @ a for a, psi, th in zip(second, b['psi'][1:-1], b['theta'][1:-1])])
    ours = station_acceleration(b, NOSE)[1:-1]
    for axis in range(3):
        scale = np.abs(fd_body[:, axis]).max()
        assert scale > 1.0  # it moves: the check is not of zeros
        assert np.abs(ours[:, axis] - fd_body[:, axis]).max() < 1e-3 * scale, axis


def test_with_every_sensor_term_zero_the_output_is_the_kinematic_acceleration():
    accel = np.random.default_rng(1).normal(size=(1000, 3))
    assert np.array_equal(SensorModel(1000.0)(accel), accel)


def test_the_noise_density_is_one_sided_on_a_motionless_run():
    """noise_density 0.02 m/s^2/sqrt(Hz) at 1 kHz: a standard deviation of 0.02 sqrt(500), and
    a one-sided spectral density of 0.02^2 from 0 to 500 Hz."""
    sim = Simulation({'rail.amplitude': 0.0, 'rail.vertical_amplitude': 0.0}, model='both')
    b = sim.run()
    kinematic = station_acceleration(b, NOSE)
    assert np.abs(kinematic[:, 1:]).max() == 0.0
    assert np.abs(kinematic[:, 0]).max() > 0  # only dU/dt
    sensor = SensorModel(1000.0, noise_density=0.02, seed=7)
    noise = sensor(kinematic) - kinematic
    assert noise.std(axis=0) == pytest.approx(np.full(3, 0.02 * np.sqrt(500.0)), rel=0.02)
    assert sensor.covariance == pytest.approx((0.02 * np.sqrt(500.0)) ** 2)
    f, psd = welch(noise[:, 1], fs=1000.0, nperseg=1024)  # one-sided, as the density
    assert psd[1:-1].mean() == pytest.approx(0.02**2, rel=0.05)
    again = SensorModel(1000.0, noise_density=0.02, seed=7)(kinematic) - kinematic
    assert np.array_equal(noise, again)  # seeded: a run repeats


@pytest.mark.parametrize('frequency', [20.0, 100.0, 400.0, 1000.0])
def test_the_anti_alias_filter_is_a_4_pole_butterworth_at_bandwidth_hz(frequency):
    """Digital, by the bilinear transform with the corner prewarped: |H| = 1 / sqrt(1 +
    (tan(pi f / fs) / tan(pi fc / fs))^8); -3 dB at the corner."""
    fs, bandwidth = 5000.0, 100.0
    gain = 1 / np.sqrt(1 + (np.tan(np.pi * frequency / fs) / np.tan(np.pi * bandwidth / fs)) ** 8)
    t = np.arange(int(2 * fs)) / fs
    sine = np.sin(2 * np.pi * frequency * t)
    out = SensorModel(fs, bandwidth_hz=bandwidth)(np.c_[sine, sine, sine])
    steady = t > 1.0
    assert np.abs(out[steady, 1]).max() == pytest.approx(gain, rel=0.03)


def test_a_run_in_chunks_reads_as_the_run_in_one_piece():
    accel = np.random.default_rng(2).normal(size=(3000, 3))
    whole = SensorModel(1000.0, noise_density=0.01, bandwidth_hz=200.0, seed=3)(accel)
    sensor = SensorModel(1000.0, noise_density=0.01, bandwidth_hz=200.0, seed=3)
    parts = [sensor(accel[i:i + 250]) for i in range(0, 3000, 250)]
    assert np.allclose(np.vstack(parts), whole, rtol=0, atol=1e-12)
    sensor = SensorModel(1000.0, noise_density=0.01, bandwidth_hz=200.0, seed=3)
    first = sensor(accel[:1000])
    saved = sensor.snapshot()
    sensor(accel[1000:1500])  # computed ahead, then rolled back (as the simulator's lookahead does)
    sensor.restore(saved)
    assert np.allclose(np.vstack([first, sensor(accel[1000:])]), whole, rtol=0, atol=1e-12)


def test_the_range_clips():
    accel = np.linspace(-300.0, 300.0, 601)[:, None] * np.ones(3)
    out = SensorModel(1000.0, range_=200.0)(accel)
    assert out.max() == 200.0
    assert out.min() == -200.0
    assert np.array_equal(out[100:501], accel[100:501])


@pytest.mark.parametrize('bad, reason', [(dict(noise_density=-1.0), 'must be >= 0'), (dict(bandwidth_hz=-5.0), 'must be >= 0'),
                                         (dict(range_=-1.0), 'must be >= 0'),
                                         (dict(bandwidth_hz=500.0), 'below half the sample rate'),
                                         (dict(bandwidth_hz=800.0), 'below half the sample rate')])
def test_bad_sensor_values_are_refused_with_a_reason(bad, reason):
    with pytest.raises(ValueError, match=reason):
        SensorModel(1000.0, **bad)


def test_the_imu_messages_carry_the_fields_the_docs_give():
    """docs/instruments.md's table, message by message, from the stream a run publishes: the
    stamp and frame, the orientation as on /sled/odom, and covariances as REP-145 has them
    (orientation_covariance[0] = -1: not estimated; the noise variance on the acceleration's
    diagonal; zero for exact rates)."""
    from sled_ros.model.parameters import resolve
    from sled_ros.telemetry import cdr, topics
    from sled_ros.telemetry.stream import TelemetryStream
    cfg = resolve({'profile.u0': 300.0, 'profile.u_max': 300.0, 'profile.hold_s': 0.2, 'initial.psi': 0.004,
                   'instruments.noise_density': 0.02})
    chunk = TelemetryStream(Simulation(cfg, model='both'), 'run_imu').next(50)
    odom = [cdr.deserialize(row.tobytes(), topics.ODOM) for row in chunk.messages[topics.ODOM]]
    imu = [cdr.deserialize(row.tobytes(), topics.IMU_TYPE) for row in chunk.messages[topics.imu_topic('nose')]]
    variance = (0.02 * np.sqrt(1000.0 / 2)) ** 2
    for k, (o, m) in enumerate(zip(odom, imu)):
        assert (m.header.stamp.sec, m.header.stamp.nanosec) == (0, k * 1_000_000)
        assert m.header.frame_id == 'nose'
        assert (m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w) == (
            o.pose.pose.orientation.x, o.pose.pose.orientation.y, o.pose.pose.orientation.z, o.pose.pose.orientation.w)
        assert list(m.orientation_covariance) == [-1.0] + [0.0] * 8
        assert list(m.angular_velocity_covariance) == [1e-18, 0, 0, 0, 1e-18, 0, 0, 0, 1e-18]  # exact, not "unknown"
        assert np.diag(np.reshape(m.linear_acceleration_covariance, (3, 3))) == pytest.approx([variance] * 3)
        twist = o.twist.twist.angular  # the body rates (REP-103: the twist in the child frame)
        assert (m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z) == (twist.x, twist.y, twist.z)


def test_a_sled_at_rest_reads_one_g_up_on_every_station():
    """REP-145: an accelerometer reads specific force, +9.80665 m/s^2 on z at rest (constant
    speed, straight rails, no wind: nothing moves but the along-track position)."""
    sim = Simulation({'profile.u0': 300.0, 'profile.u_max': 300.0, 'profile.hold_s': 0.2, 'rail.amplitude': 0.0,
                      'rail.vertical_amplitude': 0.0}, model='both')
    block = sim.run()
    for station in (NOSE, Station('tail', -3.0, 0.5, -0.2)):
        force = specific_force(block, station)
        assert np.abs(force[:, :2]).max() == 0.0
        assert force[:, 2] == pytest.approx(9.80665, abs=1e-12)


def test_the_gyro_reads_the_body_rates():
    """R^T dR/dt = [omega]x: the body rates from finite differences of the orientation."""
    rate = 20000.0
    sim = Simulation({'initial.psi': 0.004, 'initial.theta': 0.004, 'profile.u0': 300.0, 'profile.u_max': 300.0,
                      'profile.hold_s': 0.2}, model='both', rate_hz=rate)
    b = sim.run()
    rotations = np.array([rotation(psi, th) for psi, th in zip(b['psi'], b['theta'])])
    derivative = (rotations[2:] - rotations[:-2]) * rate / 2
    skew = np.einsum('nji,njk->nik', rotations[1:-1], derivative)
    fd = np.column_stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]])
    ours = body_rates(b)[1:-1]
    assert np.abs(fd - ours).max() < 1e-3 * np.abs(ours).max()


def test_the_noise_is_filtered_with_the_signal():
    """Noise enters before the anti-alias filter, as in a real sensor: above the corner it falls
    with the signal, and the covariance the messages carry is what comes out."""
    sensor = SensorModel(1000.0, noise_density=0.02, bandwidth_hz=100.0, seed=3)
    out = sensor(np.zeros((200_000, 3)))
    f, psd = welch(out[:, 1], fs=1000.0, nperseg=4096)
    assert psd[(f > 50) & (f < 80)].mean() == pytest.approx(0.02**2, rel=0.15)  # in band: the density
    assert psd[(f > 300) & (f < 450)].mean() < 0.01 * 0.02**2  # far above: filtered (4 poles)
    assert out[1000:].var(axis=0) == pytest.approx([sensor.covariance] * 3, rel=0.05)


def test_the_turn_on_bias_is_drawn_once_and_walks_as_asked():
    """Over 400 sensors (seeds): the turn-on bias has the standard deviation asked and holds
    still; with a walk, the bias' variance after t is bias_walk^2 t."""
    fixed = np.array([SensorModel(100.0, bias=0.5, seed=s)(np.zeros((50, 3))) for s in range(400)])
    assert np.ptp(fixed, axis=1).max() == 0.0  # constant over each run
    assert fixed[:, 0, :].std() == pytest.approx(0.5, rel=0.1)
    walking = np.array([SensorModel(100.0, bias_walk=0.1, seed=s)(np.zeros((400, 3))) for s in range(400)])
    assert walking[:, -1, :].var() == pytest.approx(0.1**2 * 4.0, rel=0.15)  # 400 samples at 100 Hz: 4 s


def test_with_bias_and_noise_zero_the_sequences_of_the_noise_are_those_of_before():
    """The bias draws from generators of its own: a run's noise does not change with it."""
    plain = SensorModel(1000.0, noise_density=0.02, seed=5)(np.zeros((100, 3)))
    biased = SensorModel(1000.0, noise_density=0.02, seed=5, bias=0.3)(np.zeros((100, 3)))
    assert np.ptp(biased - plain, axis=0).max() < 1e-12  # a constant apart


def imu_run(overrides: dict, seconds: float = 2.0, station: str = 'payload'):
    """(odometry, IMU messages) of a run at 1 kHz at constant speed with a side wind."""
    from sled_ros.model.parameters import resolve
    from sled_ros.telemetry import cdr, topics
    from sled_ros.telemetry.stream import TelemetryStream
    cfg = resolve({'profile.u0': 300.0, 'profile.u_max': 300.0, 'profile.hold_s': seconds, 'wind.force': 1500.0,
                   **overrides})
    chunk = TelemetryStream(Simulation(cfg, model='both'), 'run_gyro').next()
    odom = [cdr.deserialize(row.tobytes(), topics.ODOM) for row in chunk.messages[topics.ODOM]]
    imu = [cdr.deserialize(row.tobytes(), topics.IMU_TYPE) for row in chunk.messages[topics.imu_topic(station)]]
    return odom, imu


def test_gyro_white_noise_has_its_density_and_the_covariance_says_so():
    density = 0.002  # rad/s/sqrt(Hz): at 1 kHz a standard deviation of 0.0447 rad/s
    odom, imu = imu_run({'instruments.gyro_noise_density': density})
    error = np.array([[m.angular_velocity.x - o.twist.twist.angular.x, m.angular_velocity.y - o.twist.twist.angular.y,
                       m.angular_velocity.z - o.twist.twist.angular.z] for o, m in zip(odom, imu)])
    expected = density * np.sqrt(1000.0 / 2)
    n = error.size
    assert error.std() == pytest.approx(expected, rel=4 / np.sqrt(2 * n))  # within 4 sampling standard errors
    assert imu[-1].angular_velocity_covariance[4] == pytest.approx(expected**2)


def test_a_bias_walk_makes_the_stated_variance_grow_with_time():
    walk = 0.01  # m/s^2/sqrt(s)
    _, imu = imu_run({'instruments.bias_walk': walk, 'instruments.bias': 0.05})
    t = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in imu])
    variance = np.array([m.linear_acceleration_covariance[8] for m in imu])
    assert variance == pytest.approx(0.05**2 + walk**2 * t)
