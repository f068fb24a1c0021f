"""Flow control "as fast as the subscribers take it", for the simulator and the player: wait
until every reliable subscriber has acknowledged what was published, and say when that stalls;
and the start gate: no first message before the subscribers already running have matched.

DDS reliability is the flow control (the module docstring of spinner.py): a reader acknowledges
a sample once it is in the reader's history, so a slow subscriber holds the publisher back
and loses nothing.
"""

from __future__ import annotations

import time
from typing import Callable, Sequence

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy

from .config_follower import qualified

ACK_POLL_S = 0.0005
NO_WAIT = Duration(nanoseconds=0)
# Discovery is not instant: a subscriber already running matches a new process's publisher
# within DISCOVERY_S of its creation (the project's profile announces every 0.1 s; the worst
# of bench/discovery.py's starts is in docs/performance.md), and nothing tells the new process
# sooner that it exists.
DISCOVERY_S = 0.75
SETTLE_S = 0.25  # after a new match, the quiet that says matching has settled [s]
SETTLE_MAX_S = 3.0  # matching that keeps changing is not waited for longer than this [s]


class FlowControl:
    """Waits for acknowledgements on a node's reliable publishers; `stall` says why it makes
    no progress (empty while it does). `stall_s()`: how long a wait may last before it is a
    stall [s]."""

    def __init__(self, node: Node, stall_s: Callable[[], float]):
        self.node, self.stall_s = node, stall_s
        self.stall = ''

    def wait(self, publishers: Sequence, go_on: Callable[[], bool], while_stalled: Callable[[str], None],
             prefix: str = '') -> bool:
        """Until every one of `publishers` has all it published acknowledged (True), or
        go_on() turns false (False). A subscriber that goes away is no longer waited for (DDS
        unmatches it). Waiting longer than stall_s() is a stall: logged once as an ERROR
        naming the topic and its reliable subscriptions, `while_stalled(reason)` called on
        each poll until it moves again (its caller throttles what it publishes)."""
        start = time.monotonic()
        for pub in publishers:
            # poll: rclpy holds the GIL while it waits, which would starve the executor
            # (and with it an in-process subscriber that has to take the data)
            while not pub.wait_for_all_acked(NO_WAIT):
                if not go_on():
                    return False
                waited = time.monotonic() - start
                if waited > self.stall_s():
                    if not self.stall:
                        self.stall = self._reason(pub.topic_name, waited)
                        self.node.get_logger().error(f'{prefix}{self.stall}')
                    while_stalled(self.stall)
                time.sleep(ACK_POLL_S)
        if self.stall:
            self.node.get_logger().info(f'{prefix}moving again after {time.monotonic() - start:.1f} s')
            self.stall = ''
        return True

    def _reason(self, topic: str, waited_s: float) -> str:
        """The ERROR text of a stall: the topic and the reliable subscriptions it waits for
        (DDS tells only that not all have acknowledged, not which one has not)."""
        names = sorted({qualified(i.node_name, i.node_namespace) for i in self.node.get_subscriptions_info_by_topic(topic)
                        if i.qos_profile.reliability == ReliabilityPolicy.RELIABLE})
        return (f'stalled: no progress for {waited_s:.1f} s; {topic} waits for an acknowledgement from its reliable '
                f'subscriptions ({", ".join(names) or "none listed"}): one of them does not take the data')


class StartGate:
    """When a node's first message may go out: DISCOVERY_S after its publishers were made (the
    subscribers already running have matched them by then), and SETTLE_S after the last new
    match (subscribers of several processes are found one by one, and the two sides of a match
    learn of it at different moments: a message sent in between reaches the subscriber only by
    a repair, late and in a burst), SETTLE_MAX_S at the most. `publishers()`: those whose
    matches count; `needed()`: matches without which it stays shut (0: none)."""

    def __init__(self, publishers: Callable[[], Sequence], needed: Callable[[], int] = lambda: 0):
        self.publishers, self.needed = publishers, needed
        self.made = time.monotonic()
        self.opened_at: float | None = None  # when it opened (None: shut)
        self._count, self._changed, self._ready = 0, self.made, None

    @property
    def matched(self) -> int:
        """Subscriptions matched to the publishers now."""
        return sum(pub.get_subscription_count() for pub in self.publishers())

    def open(self) -> bool:
        """Whether the first message may go out now (once open, it stays open)."""
        if self.opened_at is not None:
            return True
        now, count = time.monotonic(), self.matched
        if count != self._count:
            self._count, self._changed = count, now
        if count < self.needed() or now - self.made < DISCOVERY_S:
            self._ready = None
            return False
        self._ready = self._ready or now
        if now - self._changed < SETTLE_S and now - self._ready < SETTLE_MAX_S:
            return False
        self.opened_at = now
        return True

    def said(self) -> str:
        """What the gate waited for, for the log once it is open."""
        return (f'{self._count} subscription(s) matched, settled {self.opened_at - self.made:.2f} s after the '
                'publishers were made')
