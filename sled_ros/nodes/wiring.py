"""How the nodes meet rclpy: message classes, QoS profiles and parameter descriptors.

The QoS and the topic names themselves live in sled_ros.telemetry (no rclpy); this module
turns them into rclpy objects.
"""

from __future__ import annotations

from typing import Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..model.parameters import ParamSpec
from ..telemetry import topics
from ..telemetry.qos import TOPIC_QOS, TopicQos



class SledNode(Node):
    """A Node whose float parameters also take an integer at start-up (`-p time_scale:=0`, or
    `play_inner: 0` in a --params-file), as a user would expect, instead of refusing to start.
    Live changes keep ROS's strict types (`ros2 param set ... 0` is refused with a reason)."""

    @property
    def status_name(self) -> str:
        """This node's name in its /diagnostics statuses (topics.status_name)."""
        return topics.status_name(self.get_name(), self.get_namespace())

    def peer_status(self, node: str) -> str:
        """The status name of another sled node in this node's namespace."""
        return topics.status_name(node, self.get_namespace())

    def declare_parameter(self, name, value=None, descriptor=None, ignore_override=False):
        override = self._parameter_overrides.get(name)  # rclpy keeps the --ros-args overrides here
        if isinstance(value, float) and override is not None and override.type_ == Parameter.Type.INTEGER:
            self._parameter_overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(override.value))
        return super().declare_parameter(name, value, descriptor, ignore_override)


def message_type(topic: str):
    """The rclpy message class of a project topic (its type from telemetry.topics.TOPIC_TYPES;
    ImportError for /tf where tf2_msgs is not installed: it has no PyPI wheel)."""
    return message_class(topics.TOPIC_TYPES[topic])


def publisher(node: Node, topic: str, qos: QoSProfile | None = None, cls=None):
    """A node's publisher of a project topic, named relative to the node's namespace
    (topics.relative), with the topic's QoS unless `qos` says otherwise."""
    return node.create_publisher(cls or message_type(topic), topics.relative(topic), qos or publisher_qos(topic))


def subscription(node: Node, topic: str, callback, qos: QoSProfile | None = None, cls=None, raw: bool = False):
    """A node's subscription to a project topic in its namespace (as `publisher`)."""
    return node.create_subscription(cls or message_type(topic), topics.relative(topic), callback,
                                    qos or subscriber_qos(topic), raw=raw)


def qos_profile(qos: TopicQos) -> QoSProfile:
    """The rclpy profile a publisher offers for a topic."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=qos.depth,
        reliability=ReliabilityPolicy.RELIABLE if qos.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if qos.transient_local else DurabilityPolicy.VOLATILE)


def offered_qos(node: Node, topic: str, depth: int) -> TopicQos:
    """What a topic's publishers offer (reliable and transient-local only if all of them are),
    for a subscription to a topic the project does not know."""
    infos = node.get_publishers_info_by_topic(topic)
    return TopicQos(bool(infos) and all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos), depth,
                    bool(infos) and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos))


def publisher_qos(topic: str) -> QoSProfile:
    return qos_profile(TOPIC_QOS[topic])


def subscriber_qos(topic: str) -> QoSProfile:
    """What the project's own subscribers ask for: the publisher's reliability and
    durability, and KEEP_ALL for reliable topics, so that a reliable stream is taken whole
    (the simulator at time_scale 0 waits for every acknowledgement)."""
    qos = TOPIC_QOS[topic]
    profile = qos_profile(qos)
    if qos.reliable and not qos.transient_local:
        profile.history = HistoryPolicy.KEEP_ALL
    elif not qos.reliable:
        profile.depth = max(profile.depth, BEST_EFFORT_DEPTH)
    return profile


# A best-effort subscription with a shallow history (rclcpp's ClockQoS for /clock: depth 1)
# overwrites messages the executor has been told about; rclpy's EventsExecutor then stops
# serving the node's other subscriptions (seen here: a reliable stream beside /clock stalled).
BEST_EFFORT_DEPTH = 1000

_PARAMETER_TYPES = {float: ParameterType.PARAMETER_DOUBLE, int: ParameterType.PARAMETER_INTEGER,
                    str: ParameterType.PARAMETER_STRING, bool: ParameterType.PARAMETER_BOOL,
                    list: ParameterType.PARAMETER_STRING_ARRAY}


def message_class(msgtype: str):
    """The rclpy class of 'pkg/msg/Type'."""
    import importlib
    package, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """A parameter descriptor with the unit in the description and the range, if any."""
    d = ParameterDescriptor(name=spec.name, type=_PARAMETER_TYPES[spec.kind], description=spec.describe())
    if spec.kind is float and spec.low is not None and spec.high is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.low), to_value=float(spec.high), step=0.0)]
    elif spec.kind is int and spec.low is not None and spec.high is not None:
        d.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high), step=1)]
    return d


def simple_descriptor(kind: type, description: str, low=None, high=None, choices: Sequence[str] = (),
                      read_only: bool = False) -> ParameterDescriptor:
    """A descriptor for a node's own parameters (not the sled configuration). `read_only`:
    set at start-up only (rclpy refuses a live change with a reason)."""
    spec = ParamSpec('', kind(), '', description, low, high)
    d = descriptor(spec)
    if choices:
        d.additional_constraints = f'one of: {", ".join(choices)}'
    d.read_only = read_only
    return d
