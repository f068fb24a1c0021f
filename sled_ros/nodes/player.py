"""sled_player: plays a bag back onto its topics, paced by its recorded time.

Each topic goes out with its recorded QoS (a latched topic latched again) and its recorded
bytes (stamps included), in recording order (sled_ros.bag.playback). `rate` 1 keeps the
recorded pace (every deadline from one anchor, so no drift accumulates), 0.125 the 1961
analog computer's, 0 as fast as every reliable subscriber acknowledges (the simulator's flow
control and stall detector: flow_control.py). /clock: the bag's own if it has one, else made
from the recorded time every CLOCK_PERIOD_NS; none with `clock` false.

Services: ~/pause, ~/resume (std_srvs/Trigger), ~/seek (rcl_interfaces/SetParameters with one
parameter `time`: the offset from the bag's first message [s]). At the end of the bag (every
reliable subscriber given up to END_ACK_S to acknowledge) the node logs what it played and
`finished` is set; `ros2 run sled_ros player` then exits. With `loop` it starts again.
Threads and locks follow the model at the top of sled_ros/nodes/spinner.py.
"""

from __future__ import annotations

import threading
import time
from typing import NamedTuple

from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from ..bag import BagError
from ..bag.playback import ALL, MAX_RATE, MAX_SUBSCRIBERS, Playback, ReadAhead
from ..telemetry import diagnostics as diag, topics
from ..telemetry.qos import CLOCK_QOS
from . import spinner, wiring
from .config_follower import qualified
from .flow_control import FlowControl, StartGate

BLOCK_MESSAGES = 250  # at rate 0, messages of one topic published before waiting for acknowledgements
# (the simulator's block: 250 samples of each topic; a topic's history keeps 1000)
CLOCK_PERIOD_NS = 10_000_000  # /clock made from the recorded time: every 10 ms of it
LATE_WARNING_S = 0.1  # a paced message published this late is reported
END_ACK_S = 5.0  # at the end, how long reliable subscribers are given to acknowledge [s]
MATCH_WAIT_S = 1.0  # min_subscribers met: how long to wait for their subscriptions to match [s]
STATUS_PERIOD_S = 1.0


class PlayProgress(NamedTuple):
    """Where the playback stands, for other threads: replaced whole, never changed."""
    offset_s: float = 0.0  # bag time of the last message published, from the bag's first [s]
    messages: int = 0  # published since the node started (every loop)
    state: str = 'waiting'  # waiting (for subscribers), playing, paused, finished


class PlayerNode(wiring.SledNode):
    def __init__(self, **kwargs):
        super().__init__(topics.PLAYER, **kwargs)
        self._declare()
        value = lambda name: self.get_parameter(name).value  # noqa: E731
        if not value('bag'):
            raise ValueError(f'{topics.PLAYER}: give the bag to play: --ros-args -p bag:=PATH')
        try:
            self.playback = Playback(value('bag'), value('topics'), value('start'))
        except BagError as exc:
            raise ValueError(f'{topics.PLAYER}: {exc}') from None
        if not value('clock'):
            self.playback.leave_out([topics.CLOCK])
        self._make_publishers(value)
        self._diag = self._pubs.get(topics.DIAGNOSTICS)  # made at a first stall if the bag has none
        self._flow = FlowControl(self, lambda: value('stall_s'))
        self._gate = StartGate(lambda: self._pubs.values())  # the subscribers already running first
        self._cond = threading.Condition()  # guards the control state below
        self._paused = bool(value('start_paused'))
        self._seek_to: float | None = None
        self._rate = float(value('rate'))
        self._reanchor = True
        self._changed = True  # the control state changed: the playback looks at it before the next message
        self._closing = False
        self.progress = PlayProgress(offset_s=value('start'))
        self.finished = threading.Event()
        self.summary = ''  # what was played, once finished
        self.failure: Exception | None = None  # what ended the playback before the bag's end (a damaged bag, say)
        self.play_seconds = 0.0  # wall time spent publishing (each pass's first read of the bag not counted)
        self.late_s = 0.0  # how long after its due time the last paced message was published
        self._met_at: float | None = None  # when min_subscribers was first met
        self._status_wall = 0.0  # monotonic time of the last stall status
        self.add_on_set_parameters_callback(self._on_set)
        self.create_service(Trigger, '~/pause', self._srv_pause)
        self.create_service(Trigger, '~/resume', self._srv_resume)
        self.create_service(SetParameters, '~/seek', self._srv_seek)
        self._thread = threading.Thread(target=self._loop, name='sled_player', daemon=True)
        self._thread.start()

    def _declare(self) -> None:
        d, fixed = wiring.simple_descriptor, {'read_only': True}
        self.declare_parameter('bag', '', d(str, 'the bag folder (or storage file) to play', **fixed))
        self.declare_parameter('rate', 1.0, d(float, 'bag seconds per wall second: 1 the recorded pace, 0.125 the '
                                              'analog computer, 0 as fast as subscribers take it', 0.0, MAX_RATE))
        self.declare_parameter('start', 0.0, d(float, 'begin this long after the bag\'s first message [s]', 0.0, 1e9, **fixed))
        self.declare_parameter('topics', list(ALL), d(list, 'topics to play (a trailing * takes in every topic '
                                                      'below it)', **fixed))
        self.declare_parameter('loop', False, d(bool, 'at the end, play again from start'))
        self.declare_parameter('clock', True, d(bool, 'publish /clock: the bag\'s own, else made from the recorded '
                                                'time', **fixed))
        self.declare_parameter('start_paused', False, d(bool, 'wait for ~/resume before the first message', **fixed))
        self.declare_parameter('min_subscribers', 0, d(int, 'begin once this many nodes subscribe to the played '
                                                       'topics (so that they miss nothing)', 0, MAX_SUBSCRIBERS, **fixed))
        self.declare_parameter('faults', '', d(str, 'a faults file (YAML of faults.* parameters, docs/interface.md): '
                                              'the same telemetry faults as the simulator\'s, on the recorded run',
                                              **fixed))
        self.declare_parameter('stall_s', 10.0, d(float, 'at rate 0, a playback that waits this long for an '
                                                  'acknowledgement is reported as stalled (ERROR) [s]', 0.1, 3600.0))

    def _make_publishers(self, value) -> None:
        """A publisher for each topic played whose type is installed here (in the node's
        namespace), /clock where the bag has none, /sled/faults for a faults file; ValueError
        when none is left to play."""
        self._pubs, skipped = {}, []
        for name, topic in self.playback.topics.items():
            try:
                cls = wiring.message_class(topic.msgtype)
            except (ImportError, AttributeError, ValueError):
                skipped.append(name)
                continue
            self._pubs[name] = wiring.publisher(self, name, wiring.qos_profile(topic.qos), cls)  # in the namespace
        if skipped:
            self.get_logger().warning('not played, their message types are not installed here: ' + ', '.join(
                f'{name} ({self.playback.topics[name].msgtype})' for name in skipped))
            self.playback.leave_out(skipped)
        self.played = sorted(self._pubs)  # the topics it publishes
        if not self._pubs:
            raise ValueError(f'{topics.PLAYER}: {value("bag")}: nothing to play of {", ".join(value("topics"))}'
                             + (f' (message types not installed here: {", ".join(skipped)})' if skipped else ''))
        self._clock = None
        if value('clock') and topics.CLOCK not in self._pubs:
            self._clock = wiring.publisher(self, topics.CLOCK, wiring.qos_profile(CLOCK_QOS), Clock)
        self._reliable = [pub for name, pub in self._pubs.items() if self.playback.topics[name].qos.reliable]
        self._latched = {name for name in self._pubs if self.playback.topics[name].qos.transient_local}
        self._replay = None
        if value('faults'):  # the recorded run played with telemetry faults, their ground truth on /sled/faults
            from ..model.parameters import ConfigError
            from ..telemetry.faults import read_faults, replay_of
            try:
                self._replay = replay_of(self.playback.bag, read_faults(value('faults')))
            except ConfigError as exc:
                raise ValueError(f'{topics.PLAYER}: {exc}') from None
            self._pubs.setdefault(topics.FAULTS, wiring.publisher(self, topics.FAULTS))

    # ---- control -----------------------------------------------------------------------
    def _on_set(self, parameters) -> SetParametersResult:
        for p in parameters:
            if p.name == 'rate':
                if not p.value == p.value:
                    return SetParametersResult(successful=False, reason='rate must be a number, not NaN')
                with self._cond:
                    self._rate, self._reanchor = float(p.value), True
                    self._changed = True
                    self._cond.notify_all()
        return SetParametersResult(successful=True)

    def pause(self) -> str:
        with self._cond:
            self._paused = self._changed = True
            self._cond.notify_all()
        return f'paused at {self.progress.offset_s:.3f} s'

    def resume(self) -> str:
        with self._cond:
            self._paused, self._reanchor, self._changed = False, True, True
            # a seek asked for while paused is where it goes on from, not where it paused
            offset = self._seek_to if self._seek_to is not None else self.progress.offset_s
            self._cond.notify_all()
        return f'playing from {offset:.3f} s'

    def seek(self, offset_s: float) -> str:
        """Go on from `offset_s` after the bag's first message; BagError outside the bag."""
        self.playback.check_offset(offset_s)
        with self._cond:
            self._seek_to, self._changed = offset_s, True
            self._cond.notify_all()
        return f'seeking to {offset_s:.3f} s'

    def _srv_pause(self, request, response):
        response.success, response.message = True, self.pause()
        return response

    def _srv_resume(self, request, response):
        response.success, response.message = True, self.resume()
        return response

    def _srv_seek(self, request, response):
        times = [p for p in request.parameters if p.name == 'time']
        value = Parameter.from_parameter_msg(times[0]).value if len(times) == 1 else None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            result = SetParametersResult(successful=False, reason='give one parameter `time`: the offset from '
                                         'the bag\'s first message [s], a number')
        else:
            try:
                result = SetParametersResult(successful=True, reason=self.seek(float(value)))
            except BagError as exc:
                result = SetParametersResult(successful=False, reason=str(exc))
        response.results = [result]
        return response

    def _subscribed(self) -> bool:
        """min_subscribers nodes subscribe to the played topics (every subscription of theirs
        matched, or MATCH_WAIT_S given for it: one whose QoS cannot match is not waited for)."""
        wanted = self.get_parameter('min_subscribers').value
        if not wanted:
            return True
        nodes, matched = set(), True
        for name, pub in self._pubs.items():
            infos = self.get_subscriptions_info_by_topic(pub.topic_name)
            nodes.update(qualified(i.node_name, i.node_namespace) for i in infos)
            matched = matched and pub.get_subscription_count() >= len(infos)
        if len(nodes) < wanted:
            self._met_at = None
            return False
        self._met_at = self._met_at or time.monotonic()
        return matched or time.monotonic() - self._met_at > MATCH_WAIT_S

    def subscription_count(self, topic: str) -> int:
        """The subscriptions matched to a played topic's publisher."""
        return self._pubs[topic].get_subscription_count()

    def close(self) -> None:
        """Stop playing; called before the node is destroyed."""
        with self._cond:
            self._closing = self._changed = True
            self._cond.notify_all()
        self._thread.join(timeout=5.0)

    # ---- the playback, on its own thread ---------------------------------------------------
    def _loop(self) -> None:
        try:
            self._play_all()
        except Exception as exc:  # noqa: BLE001 - a damaged bag, a stamp ROS cannot carry: said, and the node ends
            self.failure = exc
            self.summary = f'{self.playback.bag.path}: playback stopped at {self.progress.offset_s:.3f} s: {exc}'
            self.get_logger().error(self.summary)
            self.progress = self.progress._replace(state='finished')
            self.finished.set()

    def _play_all(self) -> None:
        with self._cond:
            while not self._closing and not (self._subscribed() and self._gate.open()):
                self._cond.wait(0.01)
        if self._gate.opened_at is not None:
            self.get_logger().info(f'first message: {self._gate.said()}')
        offset = self.get_parameter('start').value
        while True:
            ended = self._play(offset)
            with self._cond:
                if self._closing:
                    return
                if self._seek_to is not None:
                    offset, self._seek_to = self._seek_to, None
                    self.progress = self.progress._replace(offset_s=offset)  # where it goes on from
                    continue
            if not (ended and self.get_parameter('loop').value):
                break
            offset = self.get_parameter('start').value
        self._finish()

    def _play(self, offset_s: float) -> bool:
        """Publish from `offset_s`: True at the end of the bag, False on a seek or close."""
        messages = self.playback.messages(offset_s)
        if self._replay is not None:
            replay = self._replay = self._replay.again()
            messages = (out for message in messages for out in replay.apply(*message))
        with ReadAhead(messages) as messages:
            began = time.monotonic()
            try:
                return self._publish_all(messages)
            finally:
                self.play_seconds += time.monotonic() - began

    def _publish_all(self, messages) -> bool:
        anchor = (0.0, 0)  # (monotonic wall time [s], bag time [ns]) where pacing is anchored
        self._reanchor = self._changed = True
        unacked = dict.fromkeys(self._pubs, 0)  # per topic, published since the last acknowledgement
        next_clock, rate, due, count = None, self._rate, 0.0, self.progress.messages
        pubs, latched, to_offset = self._pubs, self._latched, self.playback.offset_s
        interrupted = lambda: self._closing or self._seek_to is not None  # noqa: E731
        for topic, t, raw in messages:
            if self._changed or rate > 0:  # (read without the lock: a change sets it under the lock)
                with self._cond:
                    self._changed = False
                    while True:  # until the message is due: a pause, a seek, a new rate wake this wait
                        if self._paused and not interrupted():
                            self.progress = self.progress._replace(state='paused')
                            self._cond.wait_for(lambda: not self._paused or interrupted())
                            self._reanchor = True
                        if interrupted():
                            return False
                        if self._reanchor:
                            anchor, self._reanchor = (time.monotonic(), t), False
                        rate = self._rate
                        due = anchor[0] + (t - anchor[1]) / 1e9 / rate if rate > 0 else 0.0
                        if rate <= 0 or due <= time.monotonic():
                            break
                        self._cond.wait(due - time.monotonic())
            if self._clock is not None and (next_clock is None or t >= next_clock):
                self._clock.publish(Clock(clock=Time(nanoseconds=t).to_msg()))
                next_clock = t + CLOCK_PERIOD_NS
            pubs[topic].publish(raw)
            count += 1
            self.progress = PlayProgress(to_offset(t), count, 'playing')
            if rate > 0:
                self.late_s = time.monotonic() - due
                if self.late_s > LATE_WARNING_S:
                    self.get_logger().warning(f'{1e3 * self.late_s:.0f} ms behind the pace (a busy machine?); it '
                                              'catches up when it can; lower the rate if this persists',
                                              throttle_duration_sec=5.0)
            else:
                unacked[topic] += 1  # a latched topic keeps one message: each is acknowledged before the next
                if unacked[topic] >= BLOCK_MESSAGES or topic in latched:
                    unacked = dict.fromkeys(unacked, 0)
                    if not self._acknowledged(lambda: not interrupted()):
                        return False
        return rate > 0 or self._acknowledged(lambda: not interrupted())

    def _acknowledged(self, go_on) -> bool:
        def while_stalled(reason: str) -> None:
            now = time.monotonic()
            if now - self._status_wall >= STATUS_PERIOD_S:
                if self._diag is None:
                    self._diag = wiring.publisher(self, topics.DIAGNOSTICS)
                self._diag.publish(diag.diagnostic_array(time.time_ns(), [diag.status(
                    self.status_name, diag.ERROR, reason, {'bag': str(self.playback.bag.path),
                                                        'offset_s': round(self.progress.offset_s, 6)})]))
                self._status_wall = now

        return self._flow.wait(self._reliable, go_on, while_stalled)

    @property
    def stall(self) -> str:
        """Why the playback makes no progress (empty while it does)."""
        return self._flow.stall

    def _finish(self) -> None:
        deadline = time.monotonic() + END_ACK_S  # at rate 0 everything is acknowledged already
        acked = self._acknowledged(lambda: not self._closing and time.monotonic() < deadline)
        progress = self.progress
        self.summary = (f'{self.playback.bag.path}: played {_count(progress.messages, "message")} of '
                        f'{_count(len(self.played), "topic")}, to {progress.offset_s:.3f} s of '
                        f'{self.playback.duration_s:.3f} s; '
                        + ('every message acknowledged by every reliable subscriber' if acked else
                           f'INCOMPLETE: not every reliable subscriber acknowledged every message within {END_ACK_S:g} s'))
        cut = self.playback.cut_short()
        if cut:
            self.summary += f'; {cut.partition(": ")[2]}: played to where it is whole'
        if self.playback.out_of_order:
            self.summary += (f'; {self.playback.out_of_order} messages played out of log-time order (the bag is '
                             'more out of order than the player\'s reorder window)')
        self.progress = progress._replace(state='finished')
        self.get_logger().info(self.summary)
        self.finished.set()


def _count(n: int, noun: str) -> str:
    return f'{n} {noun}' + ('' if n == 1 else 's')


def main(args=None):
    return spinner.run([PlayerNode], args, done=lambda nodes: all(node.finished.is_set() for node in nodes),
                       status=lambda nodes: 1 if any(node.failure for node in nodes) else 0)


if __name__ == '__main__':
    raise SystemExit(main())
