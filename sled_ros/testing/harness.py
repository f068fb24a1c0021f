"""Nodes in a test's process: a Context on a leased domain, one executor thread, helpers to
drive and watch them, and a teardown that ends every node (docs/testing.md).

RosHarness is what the sled_context fixture yields (and plays bags: `play`); SledSuite, what
sled_suite makes: the simulator, the parameter node, the analyzer and the recorder on the
harness's executor.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Callable, Mapping

import rclpy
from rcl_interfaces.srv import SetParameters
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions

from .. import ros_env
from ..nodes import spinner, wiring
from ..nodes.analyzer import AnalyzerNode
from ..nodes.params import ParamsNode
from ..nodes.player import PlayerNode
from ..nodes.recorder import RecorderNode
from ..nodes.simulator import SimulatorNode
from ..telemetry import cdr, topics


class Probe(Node):
    """Collects every message of some topics (serialized, as they arrived). A topic is a sled
    topic's name (its type and the sled's subscriber QoS, in the probe's namespace) or (name,
    message class) for any other (reliable, the last 1000 kept)."""

    def __init__(self, topic_names, context, name='probe', cli_args=None):
        super().__init__(name, context=context, cli_args=cli_args)
        self.received: dict[str, list[bytes]] = {}
        self._decode: dict[str, Callable[[bytes], Any]] = {}  # per topic
        for topic in topic_names:
            if isinstance(topic, str):  # a sled topic
                name_, msg_type, qos = topic, wiring.message_type(topic), wiring.subscriber_qos(topic)
                self._decode[name_] = lambda raw, name_=name_: cdr.deserialize(raw, name_)
                ros_name = topics.relative(name_)
            else:
                (name_, msg_type), qos = topic, QoSProfile(depth=1000)
                self._decode[name_] = lambda raw, msg_type=msg_type: deserialize_message(raw, msg_type)
                ros_name = name_
            self.received[name_] = []
            self.create_subscription(msg_type, ros_name, self.received[name_].append, qos, raw=True)

    def decoded(self, topic):
        """The messages of `topic` received so far, as message objects (a sled topic's as
        sled_ros.telemetry.cdr decodes them)."""
        return [self._decode[topic](raw) for raw in self.received[topic]]

    def wait_for_messages(self, topic: str, count: int, timeout: float = 30.0) -> list:
        """Wait until `count` messages of `topic` have arrived; returns them decoded."""
        RosHarness.wait_for(lambda: len(self.received[topic]) >= count, timeout,
                            f'{count} messages on {topic} (have {len(self.received[topic])})')
        return self.decoded(topic)


class RosHarness:
    """A fresh rclpy Context on a domain of its own, an executor thread, the nodes started
    through it, and close(), which ends them all. domain_id: one the sled_domain_id fixture
    leased (it has set up DDS); None: set up DDS and lease one here, released on close."""

    def __init__(self, domain_id: int | None = None):
        self.lease = None
        if domain_id is None:
            ros_env.keep_dds_local()
            ros_env.use_project_dds_profile()
            self.lease = ros_env.DomainLease()
            domain_id = self.lease.acquire()
        self.domain_id = domain_id
        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self.spinner = spinner.Spinner(self.context).start()
        self.nodes: list[Node] = []

    def start(self, node_class, cli_args=None, **parameters):
        """A node (any rclpy Node class taking context, parameter_overrides and cli_args),
        with parameter overrides, spinning on the harness's executor."""
        overrides = [Parameter(name, value=value) for name, value in parameters.items()]
        return self.add(node_class(context=self.context, parameter_overrides=overrides, cli_args=cli_args))

    def add(self, node: Node) -> Node:
        """A node made by the caller (on self.context), spinning from now on, ended on close."""
        self.nodes.append(node)
        self.spinner.add(node)
        return node

    def probe(self, *topic_names, name='probe', cli_args=None) -> Probe:
        """A node that collects every message of the topics."""
        return self.add(Probe(topic_names, self.context, name, cli_args))

    def play(self, bag: str | Path, **parameters) -> PlayerNode:
        """The player on this executor, playing `bag` once every node of the harness that
        subscribes to one of its topics is matched, so that none misses a message (parameters
        as the node's: rate 0 unless given; start_paused=True waits for player.resume()).
        `player.finished` is set at the end of the bag."""
        paused = parameters.pop('start_paused', False)
        player = self.start(PlayerNode, bag=str(bag), start_paused=True, **{'rate': 0.0, **parameters})
        wanted = {topic: self.subscribers(topic) for topic in player.played}
        self.wait_for(lambda: all(player.subscription_count(t) >= n for t, n in wanted.items()), 10.0,
                      'the subscribers of the played topics to match')
        if not paused:
            player.resume()
        return player

    def subscribers(self, topic: str) -> int:
        """The subscriptions to `topic` of the harness's nodes."""
        return sum(1 for node in self.nodes for sub in node.subscriptions if sub.topic_name == topic)

    def stop(self, node) -> None:
        """End one node now (as a kill would, but cleanly)."""
        if hasattr(node, 'close'):
            node.close()
        self.spinner.remove(node)
        node.destroy_node()
        self.nodes.remove(node)

    def call(self, service: str, srv_type, request=None, timeout: float = 10.0):
        """Call a service and return its response."""
        client_node = Node(f'client_{int(time.monotonic() * 1e6)}', context=self.context)
        try:
            client = client_node.create_client(srv_type, service)
            if not client.wait_for_service(timeout_sec=timeout):
                raise TimeoutError(f'{service} is not available')
            self.spinner.add(client_node)
            future = client.call_async(request or srv_type.Request())
            deadline = time.monotonic() + timeout
            while not future.done():
                if time.monotonic() > deadline:
                    raise TimeoutError(f'{service} did not answer')
                time.sleep(0.01)
            return future.result()
        finally:
            self.spinner.remove(client_node)
            client_node.destroy_node()

    def set_parameters(self, node_name: str, values: Mapping[str, Any], timeout: float = 10.0) -> None:
        """Set parameters of a node through its set_parameters service, as `ros2 param set`
        does; raises ValueError with the node's reason if it refuses one."""
        request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()
                                                    for name, value in values.items()])
        response = self.call(f'/{node_name.lstrip("/")}/set_parameters', SetParameters, request, timeout)
        for name, result in zip(values, response.results):
            if not result.successful:
                raise ValueError(f'{node_name}: {name}: {result.reason}')

    @staticmethod
    def wait_for(predicate, timeout: float = 10.0, what: str = 'the condition'):
        """Wait until predicate() is true; TimeoutError after `timeout` seconds."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return
            time.sleep(0.02)
        raise TimeoutError(f'waited {timeout} s for {what}')

    def close(self) -> None:
        """End every node (newest first), the executor and the context; release the lease."""
        for node in reversed(self.nodes):
            if hasattr(node, 'close'):
                node.close()
        self.spinner.shutdown()
        for node in self.nodes:
            node.destroy_node()
        self.nodes.clear()
        self.context.try_shutdown()
        if self.lease:
            self.lease.release()


class SledSuite:
    """The sled's nodes in the harness's process: sled_params (from config_file, or the
    reference file, with `overrides` on top), the recorder (bags under `root`) and the
    analyzer at once; the simulator when the run starts (start_run, run_to_end), so that
    nodes the test starts first get the run from its first sample."""

    def __init__(self, harness: RosHarness, root: Path, overrides: Mapping[str, Any] | None = None,
                 config_file: str | Path | None = None, real_time: bool = False,
                 simulator_parameters: Mapping[str, Any] | None = None):
        self.harness = harness
        params = {'config_file': str(config_file)} if config_file else {}
        self.params = harness.start(ParamsNode, **params, **dict(overrides or {}))
        self.recorder = harness.start(RecorderNode, root=str(root))
        self.analyzer = harness.start(AnalyzerNode)
        self.simulator_parameters = {'time_scale': 1.0 if real_time else 0.0, **dict(simulator_parameters or {})}
        self.simulator: SimulatorNode | None = None

    def start(self, node_class, cli_args=None, **parameters):
        """Another node (the one under test) on the same executor, ended with the suite."""
        return self.harness.start(node_class, cli_args=cli_args, **parameters)

    def probe(self, *topic_names, name='probe') -> Probe:
        """A node that collects every message of the topics (see Probe)."""
        return self.harness.probe(*topic_names, name=name)

    def play(self, bag: str | Path, **parameters) -> PlayerNode:
        """A recorded run played to the suite's nodes and the test's (RosHarness.play)."""
        return self.harness.play(bag, **parameters)

    def start_run(self) -> SimulatorNode:
        """Start the simulator; its run waits until every node of this process that subscribes
        to /sled/slippers and to the stations' topics is matched (plus the recorder's and
        analyzer's), so that none misses a sample."""
        if self.simulator is None:
            stations = topics.station_topics(self.params.config)
            self.simulator = self.harness.start(SimulatorNode, **{
                'min_subscribers': self.harness.subscribers(topics.SLIPPERS),
                'min_station_subscribers': min((self.harness.subscribers(t) for t in stations), default=0),
                **self.simulator_parameters})
        return self.simulator

    def run_to_end(self, timeout: float = 120.0) -> Path:
        """Start the run if it is not running, wait until it has finished and its bag is
        closed; returns the bag's folder."""
        sim = self.start_run()
        self.harness.wait_for(lambda: sim.finished and self.recorder.closed, timeout, 'the end of the run and its bag')
        return self.recorder.closed[-1]

    def set_parameters(self, values: Mapping[str, Any], node_name: str = topics.PARAMS, timeout: float = 10.0) -> None:
        """Set sled parameters (on sled_params, by default) and wait until they apply: the
        parameter node has them, and a running simulator integrates those that change a run
        live (the others apply from the next run: docs/interface.md)."""
        from ..model.parameters import spec_of
        self.harness.set_parameters(node_name, values, timeout)
        live = {name: value for name, value in values.items() if spec_of(name).live}
        sim = self.simulator
        if node_name == topics.PARAMS and sim is not None and sim.running and live:
            self.harness.wait_for(lambda: all(sim.run_config.get(k) == v for k, v in live.items()),
                                  timeout, f'the simulator to apply {", ".join(live)}')

    def read_bag(self, bag: Path | None = None):
        """The recorded run (sled_ros.analysis.recorded.read_run) of `bag`, or of the last bag."""
        from ..analysis.recorded import read_run
        return read_run(bag or self.recorder.closed[-1])
