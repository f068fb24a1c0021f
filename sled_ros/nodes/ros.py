"""What the nodes share: QoS profiles, parameter descriptors and values, spinning, start-up.

The concurrency model of the node layer (every node follows it)
--------------------------------------------------------------
Threads.
- The executor thread (`Spinner`) runs every ROS callback of every node in the process, one at
  a time: subscriptions, services, timers, parameter callbacks. Callbacks are short: a
  subscription only hands the message's bytes to its node.
- A node with long work has one worker thread of its own: the simulator's run loop
  (integrates and publishes), the recorder's writer (writes bags), the analyzer's worker
  (analyses windows). Only the worker touches its work state.
- The caller's thread (main, a test, `sled demo`) creates the nodes, starts and stops the
  Spinner and reads the nodes' progress.

Handing work over.
- Executor to worker: a `collections.deque` per node; the executor thread appends, the
  worker pops, under the node's lock, so that a service (on the executor thread) that takes
  the same lock sees every message either still queued or already handled, never in between.
- Worker to ROS: `publish()` from the worker (rclpy publishers are thread-safe). A worker
  never calls into the executor and never waits for it, except the simulator's flow control,
  which polls (below).
- Worker to callers: plain attributes holding immutable values (`SimulatorNode.progress`, a
  tuple replaced whole), so a reader on another thread never sees half an update.

Locks. `SimulatorNode._cond` guards run control (running, closing, pending configuration,
which run is current); `RecorderNode._lock` the bag and the routing state; `AnalyzerNode._lock`
the analysis state; `Spinner._lock` the executor thread's start and stop. No lock is held
while waiting for anything but its own Condition, and no code takes two of them.

Shutdown order. `close()` of every node, newest first (its worker finishes: the recorder
writes what it holds and closes its bag), then `Spinner.shutdown()` (the executor thread
ends), then `destroy_node()`, then the context.

Lost wake-ups. rclpy's EventsExecutor wakes a subscription once for each message the
middleware counted and takes exactly that many; a wake-up can be lost (a callback that raises
forfeits the rest of its batch, and a message arriving while the subscription is being
registered is not counted), and the messages behind it would wait for the next one. So the
Spinner drains: each time the executor has been idle for DRAIN_PERIOD_S it takes, on its own
thread, whatever every subscription still holds.

Flow control at time_scale 0 is DDS reliability itself: the simulator publishes a block and
waits until every reliable reader has acknowledged it. A reader acknowledges a sample when it
enters the reader's history, not when the executor takes it, so the history of a slow
subscriber fills to its resource limit and then refuses samples; DDS repairs refused samples
once there is room, but only on the transport path, never on Fast DDS's intraprocess path,
which the project's profile therefore turns off (sled_ros/dds/fastdds.xml; README). Should a
run still make no progress, the simulator's stall detector says which topic and which
subscriptions it waits for.
"""

from __future__ import annotations

import gc
import os
import signal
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
from rclpy.signals import SignalHandlerOptions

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
    if msgs.is_imu_topic(topic):
        from sensor_msgs.msg import Imu
        return Imu
    return {msgs.ODOM: Odometry, msgs.ACCEL: AccelStamped, msgs.SLIPPERS: JointState, msgs.CLOCK: Clock,
            msgs.DIAGNOSTICS: DiagnosticArray, msgs.ANALYSIS: DiagnosticArray, msgs.CONFIG: String,
            msgs.PARAMETER_EVENTS: ParameterEvent}[topic]


def qos_profile(qos: TopicQos) -> QoSProfile:
    """The rclpy profile a publisher offers for a topic."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=qos.depth,
        reliability=ReliabilityPolicy.RELIABLE if qos.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if qos.transient_local else DurabilityPolicy.VOLATILE)


def wildcards(topics: Sequence[str]) -> tuple[str, ...]:
    """The prefixes of the topics listed with a trailing `*` (each stands for every topic below it)."""
    return tuple(t[:-1] for t in topics if t.endswith('*'))


def station_topics(config, prefixes: tuple[str, ...]) -> list[str]:
    """Each configured station's /sled/imu topic that the wildcard prefixes take in."""
    topics = [msgs.imu_topic(name) for name in config['instruments.stations']]
    return [t for t in topics if prefixes and t.startswith(prefixes)]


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


def parameter_changes(event, node_names: Sequence[str]) -> dict:
    """{name: value} of the new and changed parameters in a ParameterEvent, if it comes from
    one of `node_names` (fully qualified)."""
    if event.node not in node_names:
        return {}
    return {p.name: parameter_value_to_python(p.value) for p in (*event.new_parameters, *event.changed_parameters)}


def qualified(name: str, namespace: str = '/') -> str:
    return name if name.startswith('/') else (namespace.rstrip('/') + '/' + name)


DRAIN_PERIOD_S = 0.1  # the executor idle this long: take what every subscription still holds
JOIN_TIMEOUT_S = 10.0  # a callback that blocks the executor thread longer than this is reported


class Spinner:
    """An executor spinning nodes on a thread of its own.

    rclpy's EventsExecutor takes a fast stream whole (README); its spin() does not return on
    shutdown here, so it is driven by spin_until_future_complete with a timeout, and between
    two calls every subscription is drained (the module's "Lost wake-ups"). Each spin has a
    stop Future of its own, made by start() before the thread exists, so a pause() right after
    a start() always reaches it. Nodes are added and removed while the thread is paused.
    """

    def __init__(self, context, nodes: Sequence[Node] = ()):
        self.context = context
        self.executor = EventsExecutor(context=context)
        for node in nodes:
            self.executor.add_node(node)
        self._lock = threading.RLock()  # start, pause, add and remove, from any thread
        self._thread: threading.Thread | None = None
        self._stop: Future | None = None
        self.drained = 0  # messages the drain took (each one a wake-up the executor lost)

    def _spin(self, stop: Future) -> None:
        while not stop.done() and self.context.ok():
            try:
                # spin_once takes one message per wake-up and leaves the rest of a burst
                # queued (measured: ~100 messages/s); this takes the queue as it fills
                self.executor.spin_until_future_complete(stop, timeout_sec=DRAIN_PERIOD_S)
                self.drain()
            except ExternalShutdownException:
                return
            except Exception:  # noqa: BLE001 - a failing callback must not stop every node
                if self.context.ok():
                    traceback.print_exc()

    def drain(self) -> int:
        """Take and hand to its callback every message still held by a subscription of the
        executor's nodes; on the executor's thread, between two spins. Returns the count."""
        taken = 0
        for node in self.executor.get_nodes():
            for sub in list(node.subscriptions):
                while True:
                    try:
                        with sub.handle:
                            msg_info = sub.handle.take_message(sub.msg_type, sub.raw)
                    except Exception:  # noqa: BLE001 - a subscription destroyed meanwhile
                        break
                    if msg_info is None:
                        break
                    taken += 1
                    try:
                        if sub._callback_type is sub.CallbackType.MessageOnly:
                            sub.callback(msg_info[0])
                        else:
                            sub.callback(*msg_info)
                    except Exception:  # noqa: BLE001 - as in the executor: report, go on
                        traceback.print_exc()
        self.drained += taken
        return taken

    def start(self) -> 'Spinner':
        with self._lock:
            if self._thread is None:
                self._stop = stop = Future()
                self._thread = threading.Thread(target=self._spin, args=(stop,), name='sled_ros-executor', daemon=True)
                self._thread.start()
        return self

    def pause(self) -> None:
        """Stop the thread and wait for it: after this, no callback runs until start()."""
        with self._lock:
            if self._stop is not None and not self._stop.done():
                self._stop.set_result(True)  # its done-callback stops the executor's queue
            if self._thread is None:
                return
            if self._thread is threading.current_thread():
                raise RuntimeError('a callback cannot pause the executor that runs it')
            self._thread.join(timeout=JOIN_TIMEOUT_S)
            if self._thread.is_alive():  # kept: start() must not add a second thread
                raise RuntimeError(f'the executor thread did not stop within {JOIN_TIMEOUT_S:g} s: '
                                   'a callback is blocked')
            self._thread = None

    def add(self, node: Node) -> None:
        self._while_paused(self.executor.add_node, node)

    def remove(self, node: Node) -> None:
        self._while_paused(self.executor.remove_node, node)

    def _while_paused(self, change: Callable[[Node], object], node: Node) -> None:
        """Change the executor's nodes while it is not spinning, then spin on if it was."""
        with self._lock:
            resume = self._thread is not None
            self.pause()
            change(node)
            if resume:
                self.start()

    def shutdown(self) -> None:
        self.pause()
        self.executor.shutdown()


def run(node_factories: Sequence[Callable[[], Node]], args=None) -> int:
    """The body of every executable: create the nodes and spin until SIGINT or SIGTERM, then
    shut down in the order of the module's model while the context is still valid (so that
    the nodes' last log lines still reach /rosout): close every node (a recorder closes its
    bag), stop the executor, destroy the nodes, end the context. A second signal while that
    runs ends the process at once."""
    ros_env.use_project_dds_profile()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    context = rclpy.get_default_context()
    quit_ = threading.Event()

    def on_signal(signum, frame):
        if quit_.is_set():  # the second one: no more waiting
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
        quit_.set()

    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, on_signal)
    nodes: list[Node] = []
    spinner = None
    try:
        nodes = [factory() for factory in node_factories]
        gc.freeze()  # the start-up's objects are never collected: fewer, shorter pauses while streaming
        spinner = Spinner(context, nodes).start()
        while context.ok() and not quit_.wait(0.1):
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
        from ..model.parameters import ConfigError, defaults, parse_parameters, resolve, spec_of
        self._spec_of, self._parse, self._resolve, self._error = spec_of, parse_parameters, resolve, ConfigError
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
        changes = {k: v for k, v in parameter_changes(event, self._names).items() if self._spec_of(k) is not None}
        if changes:
            self.heard = True
            self._apply({k: v for k, v in changes.items() if self.config.get(k) != v})

    def _apply(self, changes: dict, always: bool = False) -> None:
        self.config.update(changes)
        if changes or always:
            self._on_change(changes)
