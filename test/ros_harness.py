"""Real nodes in this process for the tests: a Context and a leased ROS_DOMAIN_ID of the
test's own on the loopback discovery range, the executor on a thread, and a teardown that
ends every node whether the test passed or not."""

from __future__ import annotations

import time

import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from sled_ros.telemetry import cdr
from sled_ros import ros_env
from sled_ros.nodes import spinner, wiring

ros_env.keep_dds_local()
ros_env.use_project_dds_profile()


class Probe(Node):
    """Collects every message of some topics (serialized, as they arrived)."""

    def __init__(self, topics, context, name='probe', cli_args=None):
        super().__init__(name, context=context, cli_args=cli_args)
        self.received: dict[str, list[bytes]] = {topic: [] for topic in topics}
        for topic in topics:
            self.create_subscription(wiring.message_type(topic), topic, self.received[topic].append,
                                     wiring.subscriber_qos(topic), raw=True)

    def decoded(self, topic):
        return [cdr.deserialize(raw, topic) for raw in self.received[topic]]


class RosHarness:
    def __init__(self):
        self.lease = ros_env.DomainLease()
        self.domain_id = self.lease.acquire()
        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self.spinner = spinner.Spinner(self.context).start()
        self.nodes: list[Node] = []

    def start(self, node_class, cli_args=None, **parameters):
        """A node of the project with parameter overrides (and `--ros-args` in cli_args), spinning."""
        overrides = [Parameter(name, value=value) for name, value in parameters.items()]
        node = node_class(context=self.context, parameter_overrides=overrides, cli_args=cli_args)
        self.nodes.append(node)
        self.spinner.add(node)
        return node

    def probe(self, *topics, name='probe', cli_args=None) -> Probe:
        node = Probe(topics, self.context, name, cli_args)
        self.nodes.append(node)
        self.spinner.add(node)
        return node

    def stop(self, node) -> None:
        """End one node now (as a kill would, but cleanly)."""
        if hasattr(node, 'close'):
            node.close()
        self.spinner.remove(node)
        node.destroy_node()
        self.nodes.remove(node)

    def call(self, service: str, srv_type, request=None, timeout: float = 10.0):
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

    @staticmethod
    def wait_for(predicate, timeout: float = 10.0, what: str = 'the condition'):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return
            time.sleep(0.02)
        raise TimeoutError(f'waited {timeout} s for {what}')

    def close(self) -> None:
        for node in reversed(self.nodes):
            if hasattr(node, 'close'):
                node.close()
        self.spinner.shutdown()
        for node in self.nodes:
            node.destroy_node()
        self.nodes.clear()
        self.context.try_shutdown()
        self.lease.release()
