"""Start order: every node in a process of its own, as `ros2 run` and `ros2 launch` start them, and
every sample of the run in the bag, whichever starts first (docs/nodes.md, "Start order").

Bags are read with the mcap package, not the project's reader. No test waits a fixed time for
a node to be up: each waits for what the ROS graph shows.
"""

import importlib.util
import os
import subprocess
import sys
import time
import types
from pathlib import Path

import pytest
from rclpy.node import Node

from sled_ros import ros_env
from sled_ros.telemetry import topics

from helpers import REPO, SHORT, config_file

SAMPLES = 2001  # the short run's
STATIONS = ('/sled/imu/nose', '/sled/imu/payload')  # the reference configuration's
GRAPH_TIMEOUT_S = 60.0  # generous: a first start may compile the integrator


def bag_counts(folder: Path) -> dict[str, int]:
    """Messages per topic of an mcap bag, read with the mcap package."""
    from mcap.reader import make_reader
    counts: dict[str, int] = {}
    for path in sorted(folder.glob('*.mcap')):
        with open(path, 'rb') as handle:
            for _, channel, _ in make_reader(handle).iter_messages():
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


class Suite:
    """Node processes on the test's domain, each logging to a file; all ended at close()."""

    def __init__(self, ros, tmp_path: Path):
        self.tmp, self.procs = tmp_path, []
        self.env = dict(os.environ, ROS_DOMAIN_ID=str(ros.context.get_domain_id()), ROS_AUTOMATIC_DISCOVERY_RANGE=
                        os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST'))
        self.env.pop('FASTDDS_DEFAULT_PROFILES_FILE', None)  # each process chooses its profile, as a user's does
        self.graph = Node('start_order_watcher', context=ros.context)
        self.config = config_file(tmp_path, SHORT)

    def start(self, executable: str, *ros_args: str) -> subprocess.Popen:
        log = open(self.tmp / f'{executable}_{len(self.procs)}.log', 'w')
        proc = subprocess.Popen([sys.executable, '-P', '-m', f'sled_ros.nodes.{executable}', '--ros-args', *ros_args],
                                env=self.env, cwd=self.tmp, stdout=log, stderr=subprocess.STDOUT)
        log.close()
        self.procs.append(proc)
        return proc

    def params(self) -> subprocess.Popen:
        return self.start('params', '-p', f'config_file:={self.config}')

    def recorder(self) -> subprocess.Popen:
        return self.start('recorder', '-p', 'output:=run')

    def simulator(self, *params: str) -> subprocess.Popen:
        return self.start('simulator', '-p', 'time_scale:=0.0', *params)

    def wait_graph(self, what: str, ready) -> None:
        deadline = time.monotonic() + GRAPH_TIMEOUT_S
        while not ready(self.graph):
            assert all(p.poll() is None for p in self.procs), f'a node ended before {what}: {self.logs()}'
            assert time.monotonic() < deadline, f'{what} never showed in the graph: {self.logs()}'
            time.sleep(0.02)

    def bag(self) -> dict[str, int]:
        """The bag's counts once its recorder has closed it."""
        metadata = self.tmp / 'bags' / 'run' / 'metadata.yaml'
        deadline = time.monotonic() + GRAPH_TIMEOUT_S + 30
        while not metadata.exists():
            assert time.monotonic() < deadline, f'no bag closed: {self.logs()}'
            time.sleep(0.05)
        return bag_counts(metadata.parent)

    def logs(self) -> str:
        return '\n'.join(p.read_text() for p in sorted(self.tmp.glob('*.log')))

    def close(self) -> None:
        ros_env.end_processes(*self.procs)
        self.graph.destroy_node()


@pytest.fixture
def suite(ros, tmp_path):
    made = Suite(ros, tmp_path)
    try:
        yield made
    finally:
        made.close()


# each start order twice: the second start of each is the `again` group, which CI leaves out
# (scripts/test); `scripts/test test/test_start_order.py -m again` runs it
ATTEMPTS = [0, pytest.param(1, marks=pytest.mark.again)]


def assert_whole(counts: dict[str, int], samples: int = SAMPLES) -> None:
    assert {topic: counts.get(topic, 0) for topic in (topics.SLIPPERS, *STATIONS)} == dict.fromkeys(
        (topics.SLIPPERS, *STATIONS), samples)


@pytest.mark.parametrize('attempt', ATTEMPTS)
def test_a_recorder_already_running_gets_every_sample_without_min_subscribers(suite, attempt):
    suite.params()
    suite.recorder()
    suite.wait_graph('the recorder and sled_params', lambda g: g.count_subscribers(topics.SLIPPERS)
                     and g.count_publishers(topics.CONFIG))
    suite.simulator()
    assert_whole(suite.bag())


@pytest.mark.parametrize('attempt', ATTEMPTS)
def test_a_simulator_started_first_waits_for_min_subscribers(suite, attempt):
    """Without sled_params: the reference run, at 100 Hz (2744 samples)."""
    suite.simulator('-p', 'min_subscribers:=1', '-p', 'min_station_subscribers:=1', '-p', 'config_wait_s:=0.0',
                    '-p', 'rate_hz:=100.0')
    suite.wait_graph('the simulator', lambda g: g.count_publishers(topics.SLIPPERS))
    suite.recorder()
    assert_whole(suite.bag(), 2744)


@pytest.mark.parametrize('attempt', ATTEMPTS)
def test_nodes_started_together_record_every_sample(suite, attempt):
    suite.params()
    suite.recorder()
    suite.simulator()
    assert_whole(suite.bag())


def launched_nodes(**arguments) -> list[dict]:
    """What launch/sled.launch.py starts, read with stand-ins for launch and launch_ros (they
    are not on PyPI): each Node's executable, name, namespace and parameters, its launch
    configurations resolved from `arguments`, else their declared defaults."""
    declared, nodes = {}, []

    class Config:
        def __init__(self, name):
            self.name = name

    def value(item):
        if isinstance(item, Config):
            return arguments.get(item.name, declared[item.name])
        if isinstance(item, dict):
            return {key: value(v) for key, v in item.items()}
        if isinstance(item, list):
            return [value(v) for v in item]
        return item

    def declare(name, default_value=None, description=''):
        declared[name] = default_value
        return ('argument', name)

    def node(**kwargs):
        nodes.append(kwargs)
        return ('node', kwargs)

    stand_ins = {'launch': types.SimpleNamespace(LaunchDescription=list),
                 'launch.actions': types.SimpleNamespace(DeclareLaunchArgument=declare),
                 'launch.substitutions': types.SimpleNamespace(LaunchConfiguration=Config,
                                                               PathJoinSubstitution=lambda parts: 'share-path'),
                 'launch_ros': types.SimpleNamespace(),
                 'launch_ros.actions': types.SimpleNamespace(Node=node),
                 'launch_ros.substitutions': types.SimpleNamespace(FindPackageShare=lambda name: name)}
    saved = {name: sys.modules.get(name) for name in stand_ins}
    sys.modules.update(stand_ins)
    try:
        spec = importlib.util.spec_from_file_location('sled_launch', REPO / 'launch' / 'sled.launch.py')
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        module.generate_launch_description()
    finally:
        for name, old in saved.items():
            if old is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = old
    return [{key: value(v) for key, v in n.items()} for n in nodes]


def test_the_launch_file_records_every_sample_from_the_first(suite):
    nodes = launched_nodes(params_file=str(suite.config), time_scale='0.0')
    (simulator,) = [n for n in nodes if n['executable'] == 'simulator']
    assert {'min_subscribers': 2, 'min_station_subscribers': 2}.items() <= simulator['parameters'][1].items()
    for node in nodes:  # all at once, as ros2 launch starts them
        args = ['-r', f'__node:={node["name"]}'] + (['-r', f'__ns:=/{node["namespace"]}'] if node['namespace'] else [])
        for item in node['parameters']:
            if isinstance(item, dict):
                args += [a for name, v in item.items() for a in ('-p', f'{name}:={v}')]
            else:
                args += ['--params-file', item]
        if node['executable'] == 'recorder':
            args += ['-p', 'output:=run']
        suite.start(node['executable'], *args)
    assert_whole(suite.bag())
    assert 'autostart waits for 2 subscribers of /sled/slippers and 2 of each station' in suite.logs()
