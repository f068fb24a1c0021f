"""sled_foxglove: the run, live, in the Foxglove app.

A Foxglove WebSocket server (foxglove-sdk) on `address`:`port` (default 127.0.0.1:8765:
this machine only, unless asked) that advertises each of its `topics` with the full ROS 2
message definition of its type (schema encoding `ros2msg`, the text rosbag2 stores in mcap;
message encoding `cdr`) and forwards each message's serialized bytes as they arrive, without
deserializing or re-serializing them. Topics ending in `*` stand for every topic below them
(each station's /sled/imu topic as soon as sled_params names it, any other once a publisher
shows its type). A topic is subscribed to in ROS only while a client watches it, as
foxglove_bridge does: an unwatched topic costs nothing. A client that subscribes to
/sled/config (latched in ROS, not in Foxglove) is sent the latest configuration again.

Open it in the Foxglove app: Open connection, Foxglove WebSocket, ws://127.0.0.1:8765; the
layout config/foxglove_layout.json shows the beam forces, yaw, the stations' accelerations and
the analysis.
"""

from __future__ import annotations

import threading

import foxglove
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

from ..telemetry import cdr, topics, typestore
from ..telemetry.qos import TOPIC_QOS, TopicQos
from . import config_follower, spinner, wiring

LATCHED = (topics.CONFIG, topics.TF_STATIC, topics.ROBOT_DESCRIPTION)  # sent again to each client that subscribes
VIEW_DEPTH = 1000  # history of each subscription (1 s of samples at 1 kHz)


def schema(msgtype: str) -> foxglove.Schema:
    """The message definition of msgtype with every type it uses, as rosbag2 writes it."""
    text, _ = typestore.for_type(msgtype).generate_msgdef(msgtype, ros_version=2)
    return foxglove.Schema(name=msgtype, encoding='ros2msg', data=text.encode())


class _Listener:
    """The server's callbacks (on its own thread): which channels clients watch."""

    def __init__(self, node: 'FoxgloveNode'):
        self._node = node

    def on_subscribe(self, client, channel) -> None:
        self._node._on_subscribe(channel.topic)

    def on_unsubscribe(self, client, channel) -> None:
        self._node._on_unsubscribe(channel.topic)


class FoxgloveNode(wiring.SledNode):
    def __init__(self, **kwargs):
        super().__init__(topics.FOXGLOVE, **kwargs)
        d = wiring.simple_descriptor
        fixed = {'read_only': True}  # the server is bound at start-up
        self.declare_parameter('address', '127.0.0.1', d(str, 'interface to serve on (0.0.0.0: all of them, '
                                                           'reachable from other machines)', **fixed))
        self.declare_parameter('port', 8765, d(int, 'WebSocket port; 0: a free one (the log says which)', 0, 65535,
                                               **fixed))
        self.declare_parameter('topics', list(topics.DEFAULT_TOPICS), d(list, 'topics to forward', **fixed))
        self.declare_parameter('reliable', False, d(bool, 'take the topics RELIABLE (no loss while this node keeps '
                                                   'up); default best effort: never slows a run', **fixed))
        listed = self.get_parameter('topics').value
        self._prefixes = topics.wildcards(listed)
        self._wanted = {t for t in listed if not t.endswith('*')}
        self._foxglove = foxglove.Context()  # its own: several servers in one process stay apart
        self._channels: dict[str, foxglove.Channel] = {}
        self._kinds: dict[str, tuple] = {}  # topic -> (message class, QoS profile)
        self._subs: dict[str, object] = {}  # topic -> its ROS subscription, while watched
        self._watchers: dict[str, int] = {}  # topic -> client subscriptions to it
        self._latest: dict[str, bytes] = {}  # the latched topics' last message
        self._resend: set[str] = set()
        self._watch_lock = threading.Lock()
        self._counts: dict[str, list[int]] = {}  # per topic, the messages forwarded
        self.client_subscriptions = 0  # subscriptions of Foxglove clients so far
        address, port = self.get_parameter('address').value, self.get_parameter('port').value
        try:
            self.server = foxglove.start_server(name='sled_ros', host=address, port=port, context=self._foxglove,
                                                server_listener=_Listener(self))
        except Exception as exc:  # noqa: BLE001 - the SDK raises its own error types (address in use, ...)
            raise RuntimeError(f'{topics.FOXGLOVE}: cannot serve on {address}:{port}: {exc}') from None
        self.port = self.server.port
        self.url = f'ws://{address}:{self.port}'
        self.get_logger().info(f'Foxglove WebSocket server on {self.url}: in the Foxglove app, Open connection, '
                               f'Foxglove WebSocket, {self.url}')
        self._tf_of_odometry = cdr.TransformsOfOdometry()
        for topic in sorted(self._wanted):
            if topic in topics.TOPIC_TYPES:
                self._forward(topic, topics.TOPIC_TYPES[topic], None)
        self._follower = config_follower.ConfigFollower(self, self._on_config_change)
        self.create_timer(1.0, self._discover)
        self.create_timer(0.05, self._sync_subscriptions)

    def _on_config_change(self, changes: dict) -> None:
        if topics.TF_STATIC in self._subs:  # a station added or moved: its frame again
            self._log_static()
        self._follow_stations()

    def _log_static(self) -> None:
        self._channels[topics.TF_STATIC].log(cdr.static_transforms(self._follower.config))

    def _follow_stations(self) -> None:
        for topic in topics.station_topics(self._follower.config, self._prefixes):
            if topic not in self._channels:
                self._forward(topic, topics.IMU_TYPE, None)

    def _discover(self) -> None:
        """Forward the other requested topics once a publisher shows their type."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self._channels or not types:
                continue
            if topic in self._wanted or (self._prefixes and topic.startswith(self._prefixes)):
                self._forward(topic, types[0], wiring.offered_qos(self, topic, VIEW_DEPTH))

    def _forward(self, topic: str, msgtype: str, qos: TopicQos | None) -> None:
        """Advertise the topic now; subscribe to it in ROS while a client watches it."""
        try:
            # /tf is made from /sled/odom, /tf_static from the configuration (tf2_msgs has no wheel)
            source = topics.ODOM if topic == topics.TF else topic
            cls = (None if topic == topics.TF_STATIC else wiring.message_type(source) if source in topics.TOPIC_TYPES
                   else wiring.message_class(msgtype))
            definition = schema(msgtype)
        except (ImportError, AttributeError, ValueError, KeyError) as exc:
            self.get_logger().error(f'cannot forward {topic}: message type {msgtype} is not known ({exc})',
                                    throttle_duration_sec=60.0)
            return
        profile = wiring.qos_profile(TOPIC_QOS[source] if source in TOPIC_QOS else qos)
        if profile.durability != DurabilityPolicy.TRANSIENT_LOCAL:  # (a latched topic stays as it is)
            # KEEP_LAST, deep, and by default best effort: a viewer never holds up a run (the
            # recorder's reliable KEEP_ALL makes the simulator wait at time_scale 0; a viewer
            # need not), and it costs less: no acknowledgements (bench/foxglove.py)
            profile.depth = max(profile.depth, VIEW_DEPTH)
            if not self.get_parameter('reliable').value:
                profile.reliability = ReliabilityPolicy.BEST_EFFORT
        self._kinds[topic] = (cls, profile)
        self._channels[topic] = foxglove.Channel(topic, message_encoding='cdr', schema=definition,
                                                 context=self._foxglove)

    @property
    def forwarded(self) -> int:
        """Messages handed to the server so far."""
        return sum(count[0] for count in self._counts.values())

    def _subscribe(self, topic: str):
        cls, profile = self._kinds[topic]
        log, latest = self._channels[topic].log, self._latest
        count = self._counts.setdefault(topic, [0])  # a cell: cheaper than an attribute of the node

        if topic == topics.TF_STATIC:  # no ROS subscription: the frames of the latest configuration
            self._log_static()
            count[0] += 1
            return None
        if topic == topics.TF:
            tf_of = self._tf_of_odometry

            def take(raw):  # the odometry's pose as the transform track -> sled
                log(tf_of(raw))
                count[0] += 1
            return wiring.subscription(self, topics.ODOM, take, profile, cls, raw=True)
        if topic in LATCHED:
            def take(raw):
                latest[topic] = raw
                log(raw)
                count[0] += 1
        else:
            def take(raw):  # the hot path: the bytes as they came (the server stamps their arrival)
                log(raw)
                count[0] += 1
        return wiring.subscription(self, topic, take, profile, cls, raw=True)  # (a project topic in the namespace)

    # ---- the server's callbacks (its own thread): only counted here ----------------------
    def _on_subscribe(self, topic: str) -> None:
        with self._watch_lock:
            self.client_subscriptions += 1
            self._watchers[topic] = self._watchers.get(topic, 0) + 1
            if topic in LATCHED:
                self._resend.add(topic)

    def _on_unsubscribe(self, topic: str) -> None:
        with self._watch_lock:
            self._watchers[topic] = max(self._watchers.get(topic, 0) - 1, 0)

    def _sync_subscriptions(self) -> None:
        """On the executor: a ROS subscription for each topic a client watches, none for the
        others (an unwatched topic costs nothing); the latest configuration again for a client
        that subscribes to it later."""
        with self._watch_lock:
            watched = {t for t, n in self._watchers.items() if n and t in self._channels}
            resend, self._resend = self._resend, set()
        for topic in watched - set(self._subs):
            self._subs[topic] = self._subscribe(topic)  # a latched topic arrives with its subscription
            resend.discard(topic)
        for topic in set(self._subs) - watched:
            sub = self._subs.pop(topic)
            if sub is not None:
                self.destroy_subscription(sub)
        for topic in resend:
            if topic == topics.TF_STATIC:
                self._log_static()
            elif topic in self._latest:
                self._channels[topic].log(self._latest[topic])

    def close(self) -> None:
        self.server.stop()


def main(args=None):
    return spinner.run([FoxgloveNode], args)


if __name__ == '__main__':
    raise SystemExit(main())
