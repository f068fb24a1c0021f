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


def test_the_odometry_states_that_it_is_exact_not_unknown(run_bag):
    msg = messages(run_bag, '/sled/odom')[0]
    exact = list(np.diag([1e-18] * 6).ravel())
    assert (list(msg.pose.covariance), list(msg.twist.covariance)) == (exact, exact)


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


# ---- transforms: /tf and /tf_static, composed by the test's own code ------------------------
def quaternion_rotate(q, v):
    """v rotated by the unit quaternion q = (x, y, z, w): v + 2 w (u x v) + 2 u x (u x v)."""
    u, w = np.array(q[:3]), q[3]
    return v + 2 * w * np.cross(u, v) + 2 * np.cross(u, np.cross(u, v))


def compose(bag, parent: str, child: str, leaf: str) -> dict[int, np.ndarray]:
    """The origin of `leaf` in `parent` at each stamp of /tf (parent -> child), through /tf_static
    (child -> leaf), as tf2 would look it up."""
    (static,) = messages(bag, '/tf_static')
    (fixed,) = [t for t in static.transforms if t.header.frame_id == child and t.child_frame_id == leaf]
    offset = np.array([fixed.transform.translation.x, fixed.transform.translation.y, fixed.transform.translation.z])
    out = {}
    for msg in messages(bag, '/tf'):
        (tf,) = msg.transforms
        assert (tf.header.frame_id, tf.child_frame_id) == (parent, child)
        r, p = tf.transform.rotation, tf.transform.translation
        stamp = tf.header.stamp.sec * 1_000_000_000 + tf.header.stamp.nanosec
        out[stamp] = np.array([p.x, p.y, p.z]) + quaternion_rotate((r.x, r.y, r.z, r.w), offset)
    return out


def check_payload_station(bag, config):
    """The payload's origin composed through the transforms equals the kinematics: the c.g. on
    /sled/odom plus R times the station's place in the configuration file (read as YAML here)."""
    import yaml
    params = yaml.safe_load(config.read_text())['sled_params']['ros__parameters']
    station = np.array([params['instruments']['payload'][axis] for axis in 'xyz'])
    composed = compose(bag, 'track', 'sled', 'payload')
    odom = messages(bag, '/sled/odom')
    assert len(composed) == len(odom)
    for msg in odom[::97]:
        o, p = msg.pose.pose.orientation, msg.pose.pose.position
        expected = np.array([p.x, p.y, p.z]) + quaternion_rotate((o.x, o.y, o.z, o.w), station)
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        assert np.allclose(composed[stamp], expected, rtol=0, atol=1e-9), stamp


def test_sled_run_s_bag_places_the_payload_station_by_its_transforms(run_bag):
    check_payload_station(run_bag, run_bag.parent / 'short.yaml')


def test_the_slippers_frames_are_the_beam_ends_at_half_the_gauge(run_bag):
    import yaml
    params = yaml.safe_load((run_bag.parent / 'short.yaml').read_text())['sled_params']['ros__parameters']
    (static,) = messages(run_bag, '/tf_static')
    places = {t.child_frame_id: (t.transform.translation.x, t.transform.translation.y) for t in static.transforms}
    half = params['lateral']['gauge'] / 2
    assert places['slipper_front_left'] == pytest.approx((params['lateral']['l_front'], half))
    assert places['slipper_rear_right'] == pytest.approx((-params['lateral']['l_rear'], -half))


def test_the_recorder_s_bag_has_the_transforms_made_from_the_odometry_and_the_configuration(ros, tmp_path):
    from sled_ros.nodes.params import ParamsNode
    from sled_ros.nodes.recorder import RecorderNode
    from sled_ros.nodes.simulator import SimulatorNode
    config = config_file(tmp_path, SHORT)
    ros.start(ParamsNode, config_file=str(config))
    rec = ros.start(RecorderNode, root=str(tmp_path / 'bags'))
    sim = ros.start(SimulatorNode, time_scale=0.0, min_subscribers=1, min_station_subscribers=1)
    ros.wait_for(lambda: sim.finished, 60, 'the run')
    ros.wait_for(lambda: rec.closed, 20, 'the bag to close')
    check_payload_station(rec.closed[0], config)


def test_a_foxglove_client_gets_the_transforms(ros, tmp_path):
    from foxglove_client import FoxgloveClient
    from sled_ros.nodes.foxglove import FoxgloveNode
    from sled_ros.nodes.params import ParamsNode
    from sled_ros.nodes.simulator import SimulatorNode
    from sled_ros.telemetry import topics
    ros.start(ParamsNode, config_file=str(config_file(tmp_path, SHORT)))
    fox = ros.start(FoxgloveNode, port=0, reliable=True)
    client = FoxgloveClient(f'ws://127.0.0.1:{fox.port}')
    try:
        client.wait_for_channels([topics.TF, topics.TF_STATIC, topics.ODOM])
        assert client.channels[topics.TF]['schemaName'] == 'tf2_msgs/msg/TFMessage'
        client.subscribe([topics.TF, topics.TF_STATIC, topics.ODOM, topics.SLIPPERS])
        ros.wait_for(lambda: len([i for i in fox.get_subscriptions_info_by_topic(topics.ODOM)
                                  if i.node_name == 'sled_foxglove']) == 2, 10, "the viewer's /tf and /sled/odom")
        sim = ros.start(SimulatorNode, time_scale=0.0, min_subscribers=1)  # the viewer's /sled/slippers
        ros.wait_for(lambda: sim.finished, 60, 'the run')
        n = sim.progress.n_samples
        ros.wait_for(lambda: len(client.received[topics.TF]) >= n, 10, 'the transforms at the client')
        tf = client.decoder(topics.TF)(client.received[topics.TF][-1][1]).transforms[0]
        odom = client.decoder(topics.ODOM)(client.received[topics.ODOM][-1][1])
        assert (tf.transform.translation.x, tf.transform.rotation.w) == (odom.pose.pose.position.x,
                                                                        odom.pose.pose.orientation.w)
        static = client.decoder(topics.TF_STATIC)(client.received[topics.TF_STATIC][0][1])
        assert {'nose', 'payload', 'slipper_front_left'} <= {t.child_frame_id for t in static.transforms}
    finally:
        client.close()


# ---- the robot description -------------------------------------------------------------------
def parse_urdf(text: str):
    import io
    yourdfpy = pytest.importorskip('yourdfpy')  # the independent parser (requirements-nodeps.txt)
    return yourdfpy.URDF.load(io.StringIO(text), build_scene_graph=False, load_meshes=False).robot


def test_the_description_in_a_bag_parses_and_matches_the_configuration(run_bag):
    import yaml
    from sled_ros.telemetry import cdr
    params = yaml.safe_load((run_bag.parent / 'short.yaml').read_text())['sled_params']['ros__parameters']
    (msg,) = messages(run_bag, '/robot_description')
    robot = parse_urdf(msg.data)
    links = {link.name: link for link in robot.links}
    lateral = params['lateral']
    assert links['sled'].inertial.mass == pytest.approx(lateral['mass'])
    assert links['sled'].inertial.inertia[2, 2] == pytest.approx(lateral['inertia_z'])
    origins = {joint.child: joint.origin[:3, 3] for joint in robot.joints}
    assert all(joint.parent == 'sled' and joint.type == 'fixed' for joint in robot.joints)
    half = lateral['gauge'] / 2
    expected = {'slipper_front_left': (lateral['l_front'], half, 0), 'slipper_rear_right': (-lateral['l_rear'], -half, 0),
                'front_beam': (lateral['l_front'], 0, 0), 'rear_beam': (-lateral['l_rear'], 0, 0),
                **{name: tuple(params['instruments'][name][axis] for axis in 'xyz')
                   for name in params['instruments']['stations']}}
    for child, origin in expected.items():
        assert origins[child] == pytest.approx(origin), child
    # every link a frame of /tf_static, so that a viewer places each by the transforms
    (static,) = messages(run_bag, '/tf_static')
    assert set(links) - {'sled'} == {t.child_frame_id for t in static.transforms}


def test_sled_params_publishes_the_description_latched_and_again_when_a_station_moves(ros, tmp_path):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    from sled_ros.nodes.params import ParamsNode
    from sled_ros.telemetry import topics
    ros.start(ParamsNode, config_file=str(config_file(tmp_path, SHORT)))
    late = ros.probe(topics.ROBOT_DESCRIPTION)  # after sled_params published it: latched
    ros.wait_for(lambda: late.received[topics.ROBOT_DESCRIPTION], 10, 'the description')
    request = SetParameters.Request(parameters=[Parameter('instruments.payload.x', value=1.25).to_parameter_msg()])
    ros.call('/sled_params/set_parameters', SetParameters, request)
    ros.wait_for(lambda: len(late.received[topics.ROBOT_DESCRIPTION]) == 2, 10, 'the description again')
    robot = parse_urdf(late.decoded(topics.ROBOT_DESCRIPTION)[-1].data)
    (payload,) = [joint for joint in robot.joints if joint.child == 'payload']
    assert payload.origin[0, 3] == pytest.approx(1.25)


def test_where_tf2_msgs_is_installed_the_simulator_publishes_the_transforms_live(ros, tmp_path, monkeypatch):
    """tf2_msgs has no wheel here: a stand-in type (std_msgs/String) takes its place in the wiring,
    and a raw subscriber gets the stream's /tf bytes, one a sample, and the latched /tf_static."""
    from std_msgs.msg import String
    from sled_ros.nodes import wiring
    from sled_ros.nodes.params import ParamsNode
    from sled_ros.nodes.simulator import SimulatorNode
    from sled_ros.telemetry import cdr, topics
    real = wiring.message_type
    monkeypatch.setattr(wiring, 'message_type', lambda topic: String if topic in (topics.TF, topics.TF_STATIC)
                        else real(topic))
    ros.start(ParamsNode, config_file=str(config_file(tmp_path, SHORT)))
    probe = ros.probe(topics.SLIPPERS)
    from rclpy.qos import DurabilityPolicy, QoSProfile
    got = {topics.TF: [], topics.TF_STATIC: []}
    for topic, qos in ((topics.TF, QoSProfile(depth=10000)),
                       (topics.TF_STATIC, QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))):
        probe.create_subscription(String, topic, got[topic].append, qos, raw=True)  # the stand-in type, raw
    sim = ros.start(SimulatorNode, time_scale=0.0, min_subscribers=1)
    ros.wait_for(lambda: sim.finished, 60, 'the run')
    n = sim.progress.n_samples
    ros.wait_for(lambda: len(got[topics.TF]) == n, 10, 'every /tf')
    last = cdr.deserialize(got[topics.TF][-1], topics.TF).transforms[0]
    odom = cdr.deserialize(probe.received[topics.SLIPPERS][-1], topics.SLIPPERS)
    assert (last.header.stamp.sec, last.header.stamp.nanosec) == (odom.header.stamp.sec, odom.header.stamp.nanosec)
    static = cdr.deserialize(got[topics.TF_STATIC][-1], topics.TF_STATIC)
    assert 'payload' in {t.child_frame_id for t in static.transforms}
