"""The foxglove node: a real Foxglove WebSocket server, seen by a client that speaks the
protocol (test/foxglove_client.py) and decodes with the advertised schemas alone."""

import json
import os
import re
import socket
import subprocess
import sys

import pytest

from helpers import REPO
from foxglove_client import SUBPROTOCOL, FoxgloveClient
from sled_ros.telemetry import cdr, topics
from sled_ros.model import channels
from sled_ros.model import resolve
from sled_ros.model.parameter_files import to_parameter_yaml
from sled_ros.nodes.foxglove import FoxgloveNode
from sled_ros.nodes.params import ParamsNode
from sled_ros.nodes.simulator import SimulatorNode
from sled_ros.ros_env import DomainLease, end_processes, keep_dds_local

keep_dds_local()  # the executable's DDS stays on the loopback interface (unless the user chose a range)

SHORT = {'profile.u0': 300.0, 'profile.u_max': 300.0, 'profile.hold_s': 2.0, 'wind.force': 1500.0}
STATIONS = [topics.imu_topic('nose'), topics.imu_topic('payload')]
SAMPLES = [topics.CLOCK, topics.ODOM, topics.ACCEL, topics.SLIPPERS]
EVERY = [*SAMPLES, *STATIONS, topics.CONFIG, topics.ANALYSIS, topics.DIAGNOSTICS]


@pytest.fixture
def client_of():
    clients = []

    def connect(node):
        client = FoxgloveClient(f'ws://127.0.0.1:{node.port}')
        clients.append(client)
        return client
    yield connect
    for client in clients:
        client.close()


def config_file(tmp_path):
    path = tmp_path / 'short.yaml'
    path.write_text(to_parameter_yaml(resolve(SHORT)))
    return path


def test_a_run_reaches_a_foxglove_client_byte_for_byte_with_schemas_it_can_decode(ros, tmp_path, client_of):
    ros.start(ParamsNode, config_file=str(config_file(tmp_path)))
    fox = ros.start(FoxgloveNode, port=0, reliable=True)  # every message, as bytes: no best-effort loss
    client = client_of(fox)
    assert client.subprotocol == SUBPROTOCOL
    client.wait_for_channels([t for t in EVERY if t != topics.ANALYSIS])  # the stations once the configuration names them
    for topic in SAMPLES + STATIONS + [topics.CONFIG, topics.DIAGNOSTICS]:
        channel = client.channels[topic]
        assert (channel['encoding'], channel['schemaEncoding'], channel['schemaName']) == \
            ('cdr', 'ros2msg', topics.TOPIC_TYPES[topic])
        assert 'MSG: std_msgs/Header' in channel['schema'] or topic in (topics.CLOCK, topics.CONFIG)  # the whole definition
    client.subscribe([topics.SLIPPERS, topics.ODOM, STATIONS[1], topics.CLOCK])
    probe = ros.probe(topics.SLIPPERS, topics.ODOM, *STATIONS)
    # the probe and the viewer on /sled/slippers (the viewer takes only the topics its client watches)
    sim = ros.start(SimulatorNode, time_scale=1.0, min_subscribers=2, min_station_subscribers=1)
    ros.wait_for(lambda: sim.finished, 60, 'the run')
    n = sim.progress.n_samples
    ros.wait_for(lambda: len(client.received[topics.SLIPPERS]) >= n, 10, 'the last samples at the client')
    for topic in (topics.SLIPPERS, topics.ODOM, STATIONS[1]):  # the bytes as published, every one of them
        assert [raw for _, raw in client.received[topic]] == probe.received[topic], topic
    assert len(client.received[topics.CLOCK]) > 0.95 * n  # best effort
    joint_state = client.decoder(topics.SLIPPERS)(client.received[topics.SLIPPERS][-1][1])
    assert list(joint_state.name) == list(channels.joints_for('both'))
    mine = cdr.deserialize(probe.received[topics.SLIPPERS][-1], topics.SLIPPERS)
    assert list(joint_state.effort) == list(mine.effort)
    assert joint_state.header.stamp.sec == mine.header.stamp.sec
    imu = client.decoder(STATIONS[1])(client.received[STATIONS[1]][-1][1])
    assert imu.header.frame_id
    assert len(imu.linear_acceleration_covariance) == 9
    stamps = [t for t, _ in client.received[topics.ODOM]]
    assert stamps == sorted(stamps)
    assert fox.forwarded >= 3 * n


def foxglove_subscriptions(node, topic):
    return [i for i in node.get_subscriptions_info_by_topic(topic) if i.node_name == 'sled_foxglove']


def test_topics_are_taken_from_ros_only_while_watched_and_a_late_client_still_gets_the_configuration(
        ros, tmp_path, client_of):
    ros.start(ParamsNode, config_file=str(config_file(tmp_path)))
    fox = ros.start(FoxgloveNode, port=0)
    first = client_of(fox)
    first.wait_for_channels([topics.CONFIG, topics.ODOM, topics.DIAGNOSTICS])
    assert not foxglove_subscriptions(fox, topics.DIAGNOSTICS)
    assert not foxglove_subscriptions(fox, topics.ODOM)
    config_readers = len(foxglove_subscriptions(fox, topics.CONFIG))  # its own, which follows the stations
    first.subscribe([topics.CONFIG, topics.DIAGNOSTICS])
    ros.wait_for(lambda: first.received[topics.CONFIG], 10, 'the configuration at the first client')  # latched in ROS
    assert foxglove_subscriptions(fox, topics.DIAGNOSTICS)
    assert not foxglove_subscriptions(fox, topics.ODOM)
    assert len(foxglove_subscriptions(fox, topics.CONFIG)) == config_readers + 1
    late = client_of(fox)
    late.wait_for_channels([topics.CONFIG])
    late.subscribe([topics.CONFIG])
    ros.wait_for(lambda: late.received[topics.CONFIG], 10, 'the configuration at the late client')  # sent again
    text = late.decoder(topics.CONFIG)(late.received[topics.CONFIG][0][1]).data
    assert 'slipper' in text
    assert '300.0' in text
    first.close()
    late.close()
    ros.wait_for(lambda: not foxglove_subscriptions(fox, topics.DIAGNOSTICS)
                 and len(foxglove_subscriptions(fox, topics.CONFIG)) == config_readers, 10,
                 'the subscriptions to end with their clients')


def test_address_defaults_to_this_machine_and_a_taken_port_is_refused_with_a_reason(ros):
    fox = ros.start(FoxgloveNode, port=0)
    assert fox.get_parameter('address').value == '127.0.0.1'
    assert fox.url.startswith('ws://127.0.0.1:')
    with pytest.raises(RuntimeError, match='cannot serve on 127.0.0.1:'):
        ros.start(FoxgloveNode, port=fox.port)
    with socket.create_connection(('127.0.0.1', fox.port), timeout=5):
        pass  # listening on loopback


def test_the_layout_shows_beams_yaw_stations_and_the_analysis_on_advertised_topics():
    layout = json.loads((REPO / 'config' / 'foxglove_layout.json').read_text())
    panels = layout['configById']
    paths = [p['value'] for config in panels.values() for p in config.get('paths', [])]
    shown = [config['topicPath'] for config in panels.values() if 'topicPath' in config]
    assert any('.effort[4]' in p for p in paths)
    assert any('.effort[5]' in p for p in paths)  # front and rear beam
    assert list(channels.joints_for('both'))[4:6] == ['front_beam', 'rear_beam']
    assert f'{topics.ODOM}.pose.pose.orientation.@rpy.yaw.@degrees' in paths  # yaw (Foxglove turns the quaternion into it)
    assert any(p.startswith(STATIONS[1]) for p in paths)
    assert any(p.startswith(STATIONS[0]) for p in paths)
    assert topics.ANALYSIS in shown
    for path in paths + shown:
        assert path.split('.')[0] in EVERY, path
    for panel_id in _leaves(layout['layout']):
        assert panel_id in panels
    (scene,) = [config for panel_id, config in panels.items() if panel_id.startswith('3D!')]
    assert scene['followTf'] == topics.SLED_FRAME
    assert [layer['topic'] for layer in scene['layers'].values() if layer['layerId'] == 'foxglove.Urdf'] == [
        topics.ROBOT_DESCRIPTION]


def _leaves(tree):
    if isinstance(tree, str):
        return [tree]
    return _leaves(tree['first']) + _leaves(tree['second'])


def test_the_foxglove_executable_refuses_a_bad_port_with_status_2():
    with DomainLease() as domain:
        result = subprocess.run([sys.executable, '-P', '-m', 'sled_ros.nodes.foxglove', '--ros-args', '-p', 'port:=70000'],
                                capture_output=True, text=True, timeout=60,
                                env=dict(os.environ, ROS_DOMAIN_ID=str(domain)))
    assert result.returncode == 2, result.stdout + result.stderr
    assert 'port' in result.stdout + result.stderr, result.stdout + result.stderr


def test_sled_demo_foxglove_serves_the_run_from_when_a_client_subscribes(tmp_path):
    env = dict(os.environ)
    env.pop('ROS_DOMAIN_ID', None)  # the demo leases a domain of its own
    demo = subprocess.Popen([sys.executable, '-P', '-m', 'sled_ros.cli', 'demo', '--foxglove', '--port', '0',
                             '--out-dir', str(tmp_path / 'bags'), '--config', str(config_file(tmp_path))],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    client = None
    try:
        lines = []
        for line in demo.stdout:  # the demo says where its server is before the run starts
            lines.append(line)
            if 'Foxglove: ws://' in line:
                break
        url = re.search(r'ws://127\.0\.0\.1:\d+', ''.join(lines)).group(0)
        client = FoxgloveClient(url)
        client.wait_for_channels([topics.SLIPPERS, *STATIONS])
        client.subscribe([topics.SLIPPERS, STATIONS[0]])
        output = ''.join(lines) + demo.stdout.read()
        assert demo.wait(timeout=120) == 0, output
    finally:
        if client:
            client.close()
        end_processes(demo)
    # best effort, the view's default: a loaded machine loses some; the run waited for the client
    first = cdr.deserialize(client.received[topics.SLIPPERS][0][1], topics.SLIPPERS).header.stamp
    assert first.sec + 1e-9 * first.nanosec < 0.5 * SHORT['profile.hold_s']
    assert client.received[STATIONS[0]]
    assert 'foxglove_layout.json' in output
    assert 'bag:' in output
    assert sled_demo_usage_error('--port', '80')
    assert sled_demo_usage_error('--foxglove', '--port', '70000')
    with socket.socket() as taken:  # a port another program holds: the demo says so and stops
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        env = dict(os.environ)
        env.pop('ROS_DOMAIN_ID', None)
        busy = subprocess.run([sys.executable, '-P', '-m', 'sled_ros.cli', 'demo', '--foxglove', '--port',
                               str(taken.getsockname()[1]), '--out-dir', str(tmp_path / 'bags2'), '--config',
                               str(config_file(tmp_path))], capture_output=True, text=True, timeout=120, env=env)
    assert busy.returncode == 2, busy.stdout + busy.stderr
    assert 'cannot serve on 127.0.0.1' in busy.stderr, busy.stdout + busy.stderr


def sled_demo_usage_error(*args) -> bool:
    result = subprocess.run([sys.executable, '-P', '-m', 'sled_ros.cli', 'demo', *args], capture_output=True, text=True,
                            timeout=60)
    return result.returncode == 2 and 'port' in result.stderr
