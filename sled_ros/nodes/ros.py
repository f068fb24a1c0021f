"""What the nodes share: QoS profiles, parameter descriptors and values, spinning, start-up."""

from __future__ import annotations

import gc
import threading
import traceback
from typing import Callable, Sequence

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.task import Future
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .. import messages as msgs
from .. import ros_env
from ..model.parameters import ParamSpec
from ..qos import TOPIC_QOS, TopicQos

SIMULATOR, PARAMS, ANALYZER, RECORDER = 'sled_simulator', 'sled_params', 'sled_analyzer', 'sled_recorder'


class SledNode(Node):
    """A Node whose float parameters also take an integer at start-up (`-p time_scale:=0`, or
    `play_inner: 0` in a --params-file), as a user would expect, instead of refusing to start.
    Live changes keep ROS's strict types (`ros2 param set ... 0` is refused with a reason)."""

    def declare_parameter(self, name, value=None, descriptor=None, ignore_override=False):
        override = self._parameter_overrides.get(name)  # rclpy keeps the --ros-args overrides here
        if isinstance(value, float) and override is not None and override.type_ == Parameter.Type.INTEGER:
            self._parameter_overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(override.value))
        return super().declare_parameter(name, value, descriptor, ignore_override)


def message_type(topic: str):
    """The rclpy message class of a project topic."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import AccelStamped
    from nav_msgs.msg import Odometry
    from rcl_interfaces.msg import ParameterEvent
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    return {msgs.ODOM: Odometry, msgs.ACCEL: AccelStamped, msgs.SLIPPERS: JointState, msgs.CLOCK: Clock,
            msgs.DIAGNOSTICS: DiagnosticArray, msgs.ANALYSIS: DiagnosticArray, msgs.CONFIG: String,
            msgs.PARAMETER_EVENTS: ParameterEvent}[topic]


def qos_profile(qos: TopicQos) -> QoSProfile:
    """The rclpy profile a publisher offers for a topic."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=qos.depth,
        reliability=ReliabilityPolicy.RELIABLE if qos.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if qos.transient_local else DurabilityPolicy.VOLATILE)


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


def simple_descriptor(kind: type, description: str, low=None, high=None, choices: Sequence[str] = ()) -> ParameterDescriptor:
    """A descriptor for a node's own parameters (not the sled configuration)."""
    spec = ParamSpec('', kind(), '', description, low, high)
    d = descriptor(spec)
    if choices:
        d.additional_constraints = f'one of: {", ".join(choices)}'
    return d


def parameter_changes(event, node_names: Sequence[str]) -> dict:
    """{name: value} of the new and changed parameters in a ParameterEvent, if it comes from
    one of `node_names` (fully qualified)."""
    if event.node not in node_names:
        return {}
    return {p.name: parameter_value_to_python(p.value) for p in (*event.new_parameters, *event.changed_parameters)}


def qualified(name: str, namespace: str = '/') -> str:
    return name if name.startswith('/') else (namespace.rstrip('/') + '/' + name)


class Spinner:
    """An executor spinning nodes on a thread of its own.

    rclpy's EventsExecutor takes a fast stream whole (README); its spin() does not return
    on shutdown here, so it is driven by spin_until_future_complete with a timeout. Nodes
    are added and removed while the thread is paused.
    """

    def __init__(self, context, nodes: Sequence[Node] = ()):
        self.context = context
        self.executor = EventsExecutor(context=context)
        for node in nodes:
            self.executor.add_node(node)
        self._running = threading.Event()
        self._thread: threading.Thread | None = None

    def spin(self) -> None:
        """Spin in this thread until pause(), shutdown() or the context's shutdown."""
        self._running.set()
        self._stop = Future()
        while self._running.is_set() and self.context.ok():
            try:
                # spin_once takes one message per wake-up and leaves the rest of a burst
                # queued (measured: ~100 messages/s); this drains the queue as it fills
                self.executor.spin_until_future_complete(self._stop, timeout_sec=0.5)
            except ExternalShutdownException:
                return
            except Exception:  # noqa: BLE001 - a failing callback must not stop every node
                if self.context.ok():
                    traceback.print_exc()

    def start(self) -> 'Spinner':
        if self._thread is None:
            self._thread = threading.Thread(target=self.spin, name='sled_ros-executor', daemon=True)
            self._thread.start()
        return self

    def pause(self) -> None:
        self._running.clear()
        if self._thread is not None:
            self._stop.set_result(True)
            try:
                self.executor.wake()
            except Exception:  # noqa: BLE001 - a context already shut down
                pass
            self._thread.join(timeout=5.0)
            self._thread = None

    def add(self, node: Node) -> None:
        self._while_paused(self.executor.add_node, node)

    def remove(self, node: Node) -> None:
        self._while_paused(self.executor.remove_node, node)

    def _while_paused(self, change: Callable[[Node], object], node: Node) -> None:
        """Change the executor's nodes while it is not spinning, then spin on if it was."""
        resume = self._thread is not None
        self.pause()
        change(node)
        if resume:
            self.start()

    def shutdown(self) -> None:
        self.pause()
        self.executor.shutdown()


def run(node_factories: Sequence[Callable[[], Node]], args=None) -> int:
    """The body of every executable: init (SIGINT and SIGTERM shut down cleanly), create the
    nodes, spin until shutdown, then close every node (a recorder closes its bag)."""
    ros_env.use_project_dds_profile()
    rclpy.init(args=args)
    context = rclpy.get_default_context()
    nodes: list[Node] = []
    spinner = None
    try:
        nodes = [factory() for factory in node_factories]
        gc.freeze()  # the start-up's objects are never collected: fewer, shorter pauses while streaming
        spinner = Spinner(context, nodes)
        spinner.spin()
    except KeyboardInterrupt:
        pass
    except (ValueError, RuntimeError, ParameterException) as exc:  # refused start-up parameters
        print(f'error: {exc}', flush=True)
        return 2
    finally:
        for node in reversed(nodes):
            close = getattr(node, 'close', None)
            if close:
                close()
        if spinner:
            spinner.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


class ConfigFollower:
    """Follows sled_params for a node: the whole configuration from /sled/config (latched:
    at start, and again after sled_params restarts) and every change from /parameter_events.

    on_change(changes, source) is called, on the executor's thread, with the parameters that
    differ from what the node had ({name: value}); `source` is 'sled_params'.
    """

    def __init__(self, node: Node, on_change: Callable[[dict], None], params_node: str = PARAMS):
        from ..model.parameters import SPEC, ConfigError, defaults, parse_parameters, resolve
        self._spec, self._parse, self._resolve, self._error = SPEC, parse_parameters, resolve, ConfigError
        self.node = node
        self.config = defaults()
        self.heard = False  # True once sled_params has been heard from
        self._on_change = on_change
        self._names = (qualified(params_node), qualified(params_node, node.get_namespace()))
        node.create_subscription(message_type(msgs.CONFIG), msgs.CONFIG, self._on_config, subscriber_qos(msgs.CONFIG))
        node.create_subscription(message_type(msgs.PARAMETER_EVENTS), msgs.PARAMETER_EVENTS, self._on_event,
                                 subscriber_qos(msgs.PARAMETER_EVENTS))

    def _on_config(self, msg) -> None:
        try:
            cfg = self._resolve(self._parse(msg.data, PARAMS, msgs.CONFIG), source=msgs.CONFIG)
        except self._error as exc:
            self.node.get_logger().error(f'ignoring an invalid /sled/config: {exc}')
            return
        first = not self.heard
        self.heard = True
        if first:
            self.node.get_logger().info(f'configuration from {PARAMS}')
        self._apply({k: v for k, v in cfg.items() if self.config.get(k) != v}, always=first)

    def _on_event(self, event) -> None:
        changes = {k: v for k, v in parameter_changes(event, self._names).items() if k in self._spec}
        if changes:
            self.heard = True
            self._apply({k: v for k, v in changes.items() if self.config.get(k) != v})

    def _apply(self, changes: dict, always: bool = False) -> None:
        self.config.update(changes)
        if changes or always:
            self._on_change(changes)
