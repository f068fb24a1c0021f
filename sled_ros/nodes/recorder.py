"""sled_recorder: records topics as rosbag2 bags, one bag per run.

Subscribes to its `topics` as serialized messages (nothing is deserialized on the way in) and
writes them with sled_ros.bag (rosbags; `storage` mcap or sqlite3), each topic with its type
and the QoS its publishers offer. With `output` empty, each run of the simulator (known by the
run id on /diagnostics) goes into `<root>/<run id>` (root: bags/); the bag starts with the
latest /sled/config and keeps every /parameter_events, so it says which configuration
produced which samples. A bag is closed, with complete metadata, at the end of its run, on
~/stop, on SIGINT or SIGTERM; it is flushed to disk every 0.5 s, so that after a SIGKILL it
is readable to within half a second of the kill (`sled bag repair` completes it). An existing
bag is never overwritten. Optional splitting by duration or size. Every sample topic is checked
against the run's stamp grid (telemetry/completeness.py): a gap is logged, counted in the status
and written into the bag's metadata, never silent.
"""

from __future__ import annotations

import collections
import json
import threading
import time
from pathlib import Path

from rcl_interfaces.msg import SetParametersResult
from std_srvs.srv import Trigger

from ..bag import STORAGES, BagError, BagWriter
from ..telemetry import cdr, completeness, diagnostics as diag, topics
from ..model import predictability
from ..telemetry.qos import TOPIC_QOS, TopicQos
from . import config_follower, spinner, wiring
from .recorder_bags import CONFIG_GRACE_S, END_GRACE_S, MAX_PENDING, PENDING_KEEP_S, Derived, bag_path, gap_said

class RecorderNode(wiring.SledNode):
    def __init__(self, **kwargs):
        super().__init__(topics.RECORDER, **kwargs)
        d = wiring.simple_descriptor
        fixed = {'read_only': True}  # set at start-up; the bags in the making depend on them
        self.declare_parameter('output', '', d(str, 'bag folder; empty: <root>/<run id>, one bag per run', **fixed))
        self.declare_parameter('root', 'bags', d(str, 'folder of the default bags (relative to the working '
                                                 'directory)', **fixed))
        self.declare_parameter('storage', 'mcap', d(str, 'mcap or sqlite3', choices=tuple(STORAGES), **fixed))
        self.declare_parameter('topics', list(topics.DEFAULT_TOPICS), d(list, 'topics to record', **fixed))
        self.declare_parameter('split_duration_s', 0.0, d(float, 'start a new file of the bag after this long [s]; 0: never', 0.0, 1e6))
        self.declare_parameter('split_size_mb', 0.0, d(float, 'start a new file of the bag after this many MB; 0: never', 0.0, 1e6))
        self.declare_parameter('run_wait_s', 2.0, d(float, 'samples before any run id: name the bag after the '
                                                     'time if no run id comes within this long [s]', 0.0, 60.0))
        if self.get_parameter('storage').value not in STORAGES:
            raise ValueError(f'{topics.RECORDER}: storage must be one of {", ".join(STORAGES)}, '
                             f'not {self.get_parameter("storage").value!r}')
        self.add_on_set_parameters_callback(self._check_own)
        self._inbox: collections.deque = collections.deque()
        self._lock = threading.Lock()
        self._bag: BagWriter | None = None
        self._run_id: str | None = None  # the run being recorded
        self._ended_at: float | None = None  # monotonic time its end was announced
        self._end_stamp: int | None = None  # the stamp of its last sample [ns], once announced
        self._end_logged = 0  # the log time of the status that announced it [ns]
        self._config_due = False  # the simulator said sled_params configured the run: /sled/config will come
        self._next_run: tuple[str, int, float | None] | None = None  # a run that began while the last one's bag ends
        self._complete: completeness.Completeness | None = None  # the open bag's samples against the run's grid
        self._end_t_s: float | None = None  # the run's last sample [s], once announced
        self.missing = 0  # samples missing from the bags closed so far (each one logged and in its bag)
        self._last_stamp: dict[str, int] = {}  # per topic, the newest sample stamp of the run being recorded
        self._last_message = time.monotonic()
        self._pending: list[tuple[str, int, bytes, float]] = []  # waiting for a run id (with their arrival)
        self._pending_since: float | None = None  # arrival of the first sample waiting for a run id
        self._config: tuple[int, bytes] | None = None  # the latest /sled/config
        self._done_run: str | None = None  # a run whose bag is closed: its stragglers are dropped
        self._done_last_stamp: dict[str, int] = {}
        self._recording = True
        self._single_bag_done = False
        self.error = ''
        self.bags: list[Path] = []  # every bag this node opened
        self.closed: list[Path] = []  # those closed complete
        self._sim_time = self.get_parameter('use_sim_time').value
        self._now = (lambda: self.get_clock().now().nanoseconds) if self._sim_time else time.time_ns  # log times
        self._types: dict[str, tuple[str, TopicQos]] = {}
        # /tf, /tf_static, ... when listed: written from the odometry and the configuration
        self._derived = Derived(lambda: self._follower.config, self.get_logger())
        self._subscribed: set[str] = set()
        self._own_statuses = {self.peer_status(node) for node in topics.NODE_NAMES}
        self._status = wiring.publisher(self, topics.DIAGNOSTICS)
        self.create_service(Trigger, '~/stop', self._srv_stop)
        self.create_service(Trigger, '~/start', self._srv_start)
        # the listed topics ending in * stand for every topic below them (topics is read-only)
        self._prefixes = topics.wildcards(self.get_parameter('topics').value)
        self._subscribe_known()
        # each station's /sled/imu topic as soon as the configuration names it, from the start
        # those of the reference configuration (the simulator's without sled_params), so that a
        # run started with the recorder loses no first sample of any station
        self._follower = config_follower.ConfigFollower(self, self._follow_stations)
        self._follow_stations({})
        self.create_timer(1.0, self._discover)
        self.create_timer(1.0, self._publish_status)
        self._closing = threading.Event()
        self._worker = threading.Thread(target=self._work, name='sled_recorder', daemon=True)
        self._worker.start()

    def _check_own(self, parameters) -> SetParametersResult:
        for p in parameters:
            if p.name in ('split_duration_s', 'split_size_mb', 'run_wait_s') and not (p.value == p.value and p.value >= 0):
                return SetParametersResult(successful=False, reason=f'{p.name} must be a number >= 0')
        return SetParametersResult(successful=True)

    # ---- subscriptions: serialized messages into the inbox ---------------------------------
    def _subscribe_known(self) -> None:
        # /clock is absolute, so every suite's simulator publishes on it: outside / a recorder makes its
        # suite's own from the odometry's stamps (the same messages: one a sample, the sample's stamp)
        derived = (*topics.DERIVED_TOPICS, *((topics.CLOCK,) if self.get_namespace() != '/' else ()))
        for topic in self.get_parameter('topics').value:
            if topic in derived:  # made here from /sled/odom and /sled/config (_write)
                self._types[topic] = (topics.TOPIC_TYPES[topic], TOPIC_QOS[topic])
                self._subscribed.add(topic)
                self._derived.topics.add(topic)
            elif topic in topics.TOPIC_TYPES:
                self._subscribe(topic, topics.TOPIC_TYPES[topic], TOPIC_QOS.get(topic, TopicQos(True, 10)))

    def _follow_stations(self, changes: dict) -> None:
        for topic in topics.station_topics(self._follower.config, self._prefixes):
            if topic not in self._subscribed:
                self._subscribe(topic, topics.IMU_TYPE, TOPIC_QOS[topic])

    def _discover(self) -> None:
        """Subscribe to the other requested topics once a publisher shows their type."""
        wanted = set(self.get_parameter('topics').value) - self._subscribed
        if not wanted:
            return
        for topic, types in self.get_topic_names_and_types():
            if (topic in wanted or (topic.startswith(self._prefixes) and topic not in self._subscribed)) and types:
                self._subscribe(topic, types[0], wiring.offered_qos(self, topic, 1000))

    def _subscribe(self, topic: str, msgtype: str, qos: TopicQos) -> None:
        self._types[topic] = (msgtype, qos)
        profile = wiring.subscriber_qos(topic) if topic in TOPIC_QOS else wiring.qos_profile(qos)
        try:
            cls = wiring.message_type(topic) if topic in topics.TOPIC_TYPES else wiring.message_class(msgtype)
        except (ImportError, AttributeError, ValueError):
            self.get_logger().error(f'cannot record {topic}: message type {msgtype} is not installed',
                                    throttle_duration_sec=60.0)
            return
        inbox, clock, sim_clock = self._inbox, time.time_ns, self.get_clock()
        if self._sim_time:
            def take(raw, topic=topic):
                inbox.append((topic, sim_clock.now().nanoseconds, raw))
        else:
            def take(raw, topic=topic):  # the hot path: just keep the bytes and the time
                inbox.append((topic, clock(), raw))
        wiring.subscription(self, topic, take, profile, cls, raw=True)  # (a project topic in the namespace)
        self._subscribed.add(topic)

    def inject(self, topic: str, t: int, raw: bytes) -> None:
        """A test hook: hand the writer a message as a subscription would (log time `t` [ns])."""
        self._inbox.append((topic, t, raw))

    @property
    def recording_run(self) -> str | None:
        """The run id of the bag being written (None while none is open)."""
        return self._run_id if self._bag is not None else None

    @property
    def has_config(self) -> bool:
        """The latest /sled/config has arrived (a bag opened now starts with it)."""
        return self._config is not None

    # ---- the writer, on its own thread ------------------------------------------------------
    def _work(self) -> None:
        while True:
            with self._lock:  # popped under the lock too: ~/stop sees each message queued or written
                batch = [self._inbox.popleft() for _ in range(min(len(self._inbox), 2000))]
                try:
                    for topic, t, raw in batch:
                        self._route(topic, t, raw)
                    self._housekeeping()
                except BagError as exc:
                    self._fail(str(exc))
            if not batch:
                if self._closing.is_set():
                    return
                time.sleep(0.01)

    def _route(self, topic: str, t: int, raw: bytes) -> None:
        """Into the open bag; else kept until a run id names one (a run's stragglers, after
        its bag is closed, are dropped: their stamps continue the closed run's)."""
        self._last_message = time.monotonic()
        if topic == topics.CONFIG:
            self._config = (t, raw)
        ending = self._end_stamp is not None  # the run's end was announced before this message
        statuses = cdr.deserialize(raw, topics.DIAGNOSTICS).status if topic == topics.DIAGNOSTICS else None
        status_of = self._on_status(statuses, t) if statuses is not None else None
        if not self._recording or (statuses is not None and self._other_suite(statuses)):
            return
        stamp = cdr.header_stamp(raw) if topics.is_sample_topic(topic) else None
        if self._bag is not None:
            going_back = stamp is not None and stamp < self._last_stamp.get(topic, -1)  # another run's
            if going_back and topic == topics.CLOCK:
                return  # another suite's /clock (it is absolute), or a straggler: the other topics tell runs apart
            if ending and stamp is None and status_of == self._run_id:
                return  # the run is over: its bag ends with it (no repeated statuses after it)
            if ending and topic == topics.CONFIG:  # the configuration it ran with, come late (from another host):
                self._write(topic, min(t, self._end_logged), raw)  # in its bag, which still ends with the run
                self._close_if_whole()
                return
            if ending and not going_back and stamp is not None and 0 <= self._end_stamp < stamp:
                return  # published after the status that ended the run (a reset amid a block): not the run's
            if going_back and not ending:
                self._close_bag('its stamps went back: another run')  # the new run's first samples
            elif not going_back and not (ending and stamp is None):  # (the rest waits for the next run)
                if stamp is not None:
                    self._last_stamp[topic] = stamp
                    self._check(topic, stamp)
                self._write(topic, t, raw)
                self._close_if_whole()
                return
        if stamp is not None and self._done_run is not None and stamp > self._done_last_stamp.get(topic, -1):
            return  # a straggler of the run whose bag is closed
        if len(self._pending) < MAX_PENDING:
            now = time.monotonic()
            if stamp is not None and self._pending_since is None:
                self._pending_since = now  # run_wait_s counts from here, not from an idle status
            self._pending.append((topic, t, raw, now))
        else:  # never silently: the bag that opens will show the gap, and the log says why
            self.get_logger().error(f'{MAX_PENDING} messages held while no run names a bag: {topic} messages are '
                                    'dropped until one does', throttle_duration_sec=5.0)

    def _on_status(self, statuses, t: int) -> str | None:
        """Follow the simulator's statuses: a run begins, ends, is reset. Returns the run id
        the message speaks of (None for other nodes' statuses)."""
        named = None
        for status in statuses:
            if status.name != self.peer_status(topics.SIMULATOR):
                continue
            values = {kv.key: kv.value for kv in status.values}
            run_id, state = values.get('run_id'), values.get('state')
            if not run_id:
                continue
            named = run_id
            rate_hz = float(values['rate_hz']) if 'rate_hz' in values else None  # its stamp grid
            if run_id != self._run_id and run_id != self._done_run and state == 'running':
                if self._end_stamp is not None:  # the last run's bag takes its last samples first
                    self._next_run = (run_id, t, rate_hz)
                else:
                    self._open_bag(run_id, t, rate_hz)
            elif run_id == self._run_id and state in ('finished', 'diverged', 'reset') and self._end_stamp is None:
                self._end_t_s = float(values.get('last_t_s', -1.0))
                self._end_stamp = round(self._end_t_s * 1e9)  # the run's last sample
                self._ended_at, self._end_logged = time.monotonic(), t
                self._config_due = values.get('config_source') == topics.PARAMS
            chaos = predictability.from_values(values)
            if chaos is not None and run_id == self._run_id and self._bag is not None:  # for the bag's metadata
                self._bag.set_custom_data(topics.PREDICTABILITY_KEY, json.dumps(chaos.as_dict()))
        return named

    def _other_suite(self, statuses) -> bool:
        """Statuses of another namespace's sled nodes only (/diagnostics is shared by every
        suite in the graph; each recorder keeps its own suite's)."""
        names = [status.name for status in statuses]
        return bool(names) and all(any(topics.is_status_of(name, node) for node in topics.NODE_NAMES)
                                   and name not in self._own_statuses for name in names)

    def _close_if_whole(self) -> None:
        """Close the bag of a run that has ended once every reliable sample topic in it has the
        run's last sample (a topic's messages may come after the status that ends the run),
        and the bag has the /sled/config that configured the run (which may come later still:
        a short run at time_scale 0 can be over before this recorder has discovered sled_params
        on another host)."""
        if self._end_stamp is None or self._bag is None or self._awaiting_config():
            return
        waited = [t for t in tuple(self._subscribed)  # a copy: the executor thread adds to it
                  if topics.is_sample_topic(t) and TOPIC_QOS.get(t, TopicQos(True, 1)).reliable]
        if all(self._last_stamp.get(topic, -1) >= self._end_stamp - 1000 for topic in waited):
            self._close_bag('the run ended')

    def _awaiting_config(self) -> bool:
        """The ended run's /sled/config is due and has not come (once it has, its bag has it)."""
        return self._config_due and self._config is None and topics.CONFIG in self._subscribed

    def _housekeeping(self) -> None:
        now = time.monotonic()
        if self._bag is not None:
            self._bag.maybe_flush()
            grace = CONFIG_GRACE_S if self._awaiting_config() else END_GRACE_S
            if self._ended_at is not None and now - self._ended_at > grace and now - self._last_message > 0.5:
                self._close_bag('the run ended (some of its last samples never came)' if grace == END_GRACE_S
                                else 'the run ended (its /sled/config never came)')
        elif self._pending_since is None:
            # no samples yet: statuses and parameter events from before a run are not kept for
            # long (the bag starts with the latest /sled/config, which sums them up)
            if self._pending and now - self._pending[0][3] > PENDING_KEEP_S:
                self._pending = [m for m in self._pending if now - m[3] <= PENDING_KEEP_S]
        elif (self._recording and self._done_run is None
              and now - self._pending_since > self.get_parameter('run_wait_s').value):
            # samples, but no simulator names their run (sled_simulator speaks at least once a
            # wall second during a run, so a missed first status does not bring us here)
            self._open_bag(f'recording_{topics.timestamp()}', None, None)

    def _open_bag(self, run_id: str, opened_t: int | None, rate_hz: float | None) -> None:
        """A bag for the run, starting with what was held for it. Its time starts when the
        run does (the first of its samples, or the status that opened it, `opened_t`):
        the latched /sled/config and whatever was held from before are logged then, not when
        they came, so that the bag's start and duration are the run's. With the run's rate
        known, every sample topic is checked against the run's stamp grid (completeness.py)."""
        if self._bag is not None:
            self._close_bag('a new run began')
        output = self.get_parameter('output').value
        if output and self._single_bag_done:
            self.get_logger().warning(f'{run_id} is not recorded: output is one bag ({output}); '
                                      'leave output empty for a bag per run', throttle_duration_sec=60.0)
            self._done_run = run_id
            return
        path = bag_path(self.get_parameter('root').value, output, run_id)
        self._bag = BagWriter(path, storage=self.get_parameter('storage').value,
                              split_duration_s=self.get_parameter('split_duration_s').value,
                              split_size_bytes=int(self.get_parameter('split_size_mb').value * 1e6))
        for topic, (msgtype, qos) in list(self._types.items()):  # a copy: the executor thread adds to it
            self._bag.add_topic(topic, msgtype, qos)
        self._run_id, self._ended_at, self._end_stamp, self._last_stamp, self._done_run = run_id, None, None, {}, None
        self._done_last_stamp, self._end_t_s = {}, None
        self._complete = completeness.Completeness(rate_hz) if rate_hz else None
        self.bags.append(path)
        self.get_logger().info(f'recording {run_id} to {path}')
        pending, self._pending, self._pending_since = self._pending, [], None
        starts = [t for topic, t, _, _ in pending if topics.is_sample_topic(topic)] + ([opened_t] if opened_t is not None else [])
        start = min(starts) if starts else self._now()
        if self._config is not None and not any(m[0] == topics.CONFIG for m in pending):
            self._write(topics.CONFIG, max(self._config[0], start), self._config[1])
        elif self._config is None:  # the reference configuration's frames and description
            self._derived.write_static(self._bag, start, None)
        for topic, t, raw, _ in pending:
            self._write(topic, max(t, start), raw)
            if topics.is_sample_topic(topic):
                stamp = cdr.header_stamp(raw)
                self._last_stamp[topic] = max(self._last_stamp.get(topic, -1), stamp)
                self._check(topic, stamp)

    def _write(self, topic: str, t: int, raw: bytes) -> None:
        self._derived.write(self._bag, topic, t, raw)

    def _check(self, topic: str, stamp: int) -> None:
        """A sample goes into the bag: a gap before it is logged (and kept for the bag's metadata)."""
        gap = self._complete.add(topic, stamp) if self._complete is not None else None
        if gap:
            self.get_logger().warning(gap_said(self._complete, topic, gap, self._run_id), throttle_duration_sec=5.0)

    def _close_bag(self, why: str) -> None:
        bag = self._bag
        if bag is not None and self._end_stamp is None:  # the run goes on (or its end was never heard)
            self._mark_interrupted(bag, why)
        self._done_run, self._run_id, self._ended_at, self._end_stamp = self._run_id, None, None, None
        self._done_last_stamp, self._last_stamp = self._last_stamp, {}
        complete, end_t_s, self._complete, self._end_t_s = self._complete, self._end_t_s, None, None
        if bag is not None:
            self._single_bag_done = True
            if complete is not None:
                if end_t_s is not None:
                    complete.end(end_t_s)
                bag.set_custom_data(topics.GAPS_KEY, json.dumps(complete.as_dict()))
            bag.close()
            self._bag = None
            self.closed.append(bag.path)
            lost = complete.missing if complete is not None else 0
            self.missing += lost
            said = completeness.verdict(complete.as_dict() if complete is not None else {})
            (self.get_logger().warning if lost else self.get_logger().info)(
                f'closed {bag.path} ({bag.count} messages, {bag.bytes / 1e6:.1f} MB): {why}; {said}')
        if self._next_run is not None:  # the run that began meanwhile: its bag, with what was held for it
            (run_id, t, rate_hz), self._next_run = self._next_run, None
            self._open_bag(run_id, t, rate_hz)

    def _mark_interrupted(self, bag, why: str) -> None:
        """The bag ends before its run: say so in its metadata, with its last sample's time."""
        last = max(self._last_stamp.values(), default=None)
        bag.set_custom_data(topics.INTERRUPTED_KEY, completeness.interruption(
            f'the recorder: {why}', None if last is None else last / 1e9))

    def _fail(self, reason: str) -> None:
        """A write failed (a full disk, say): report it, keep what is on disk, stop recording."""
        self.error = reason
        self._recording = False
        bag, self._bag = self._bag, None
        self.get_logger().error(f'recording stopped: {reason}')
        if bag is not None:
            self._mark_interrupted(bag, reason)
            try:
                bag.close()
            except BagError as exc:
                self.get_logger().error(f'{bag.path}: left as written so far ({exc}); `sled bag repair` completes it')
        self._publish_status()

    # ---- services and status ------------------------------------------------------------
    def _srv_stop(self, request, response):
        with self._lock:
            self._drain()
            was = self._bag.path if self._bag else None
            self._next_run = None  # no new bag: recording stops
            self._close_bag('stopped')
            self._recording = False
        response.success, response.message = True, f'closed {was}' if was else 'stopped (no bag open)'
        return response

    def _srv_start(self, request, response):
        with self._lock:
            self._recording, self._done_run, self.error = True, None, ''
        response.success, response.message = True, 'recording the next run'
        return response

    def _drain(self) -> None:
        """Write what is still in the inbox (the lock is held)."""
        while self._inbox:
            self._route(*self._inbox.popleft())

    def _publish_status(self) -> None:
        bag, complete = self._bag, self._complete  # (read once: the writer thread replaces them)
        state = 'error' if self.error else ('recording' if bag else 'idle')
        values = {'state': state, 'bag': str(bag.path) if bag else '', 'messages': bag.count if bag else 0,
                  'megabytes': round(bag.bytes / 1e6, 3) if bag else 0.0, 'files': bag.files if bag else 0,
                  'missing': self.missing + (complete.missing if complete is not None else 0),
                  'error': self.error}
        level = diag.ERROR if self.error else diag.OK
        raw = diag.diagnostic_array(time.time_ns(), [diag.status(self.status_name, level, self.error or state, values)])
        try:
            self._status.publish(raw)
        except Exception:  # noqa: BLE001 - at shutdown
            pass

    def close(self) -> None:
        """Write everything received and close the bag (SIGINT, SIGTERM, node shutdown)."""
        self._closing.set()
        self._worker.join(timeout=30.0)
        with self._lock:
            try:
                self._drain()
                self._next_run = None
                self._close_bag('shutdown')
            except BagError as exc:
                self._fail(str(exc))


def main(args=None):
    return spinner.run([RecorderNode], args)


if __name__ == '__main__':
    raise SystemExit(main())
