"""What a player publishes, in what order and at what bag time: `Playback` over a Bag (no ROS).

Bag time is a message's log time, and messages play in its order, as rosbag2 plays them (a
bag of `sled run` stores each topic in blocks of 5 s: Bag.time_ordered merges them, exactly
by the chunk indexes of a complete mcap file, else through a window of reader.REORDER_BYTES); offsets (the start, a seek) are seconds from the bag's first
message, as rosbag2's `--start-offset`. The player node (sled_ros/nodes/player.py)
paces and publishes what this yields.
"""

from __future__ import annotations

import collections
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator, Sequence

from ..telemetry.qos import TELEMETRY, TopicQos
from .errors import BagError
from .reader import Bag, parse_qos


@dataclass(frozen=True)
class PlayedTopic:
    name: str
    msgtype: str
    qos: TopicQos  # the recorded reliability and durability; a latched topic's recorded depth
    count: int


ALL = ('*',)  # the topics played by default
MAX_RATE = 1000.0  # bag seconds per wall second, at most
MAX_SUBSCRIBERS = 100  # the most subscribing nodes a player waits for
READ_AHEAD_BYTES = 64 * 2**20  # messages read ahead of the playback (a 1-kHz reference run whole)
FIRST_FILL_BYTES = 4 * 2**20  # read before the first message is played (2 s of a 1-kHz run's topics)


class Playback:
    """The messages of a bag's `topics` (names; a trailing `*` takes in every topic below it,
    so `*` is all of them) from an offset, each latched topic's
    last message before the offset first (a late subscriber to a replay gets the
    configuration, as it would have live).

        playback = Playback('bags/run1', start_s=5.0)
        for topic, log_time_ns, raw in playback.messages(): ...
        playback.cut_short()   # after the messages: where the bag ends before its run did, or None

    BagError, naming what is wrong, for a path that is not a bag, a bag with no messages, a
    topic it does not have, an offset outside it.
    """

    def __init__(self, path: str | Path, topics: Sequence[str] = ALL, start_s: float = 0.0):
        self.bag = Bag(path)
        recorded = {name: t for name, t in self.bag.topics.items() if t.count}
        if not recorded:
            raise BagError(f'{path}: no messages to play')
        unknown = [pattern for pattern in topics if not any(_takes(pattern, name) for name in recorded)]
        if unknown:
            raise BagError(f'{path}: no messages of {", ".join(unknown)}; it has {", ".join(sorted(recorded))}')
        self.topics = {name: PlayedTopic(name, t.msgtype, _played_qos(t.offered_qos), t.count)
                       for name, t in recorded.items() if any(_takes(pattern, name) for pattern in topics)}
        self.start_ns, self.end_ns = self.bag.start_ns, self.bag.end_ns
        self.check_offset(start_s)
        self.start_s = start_s
        self.out_of_order = 0  # messages played before one logged later: the bag's disorder exceeds the window

    def leave_out(self, names) -> None:
        """Play these topics no more (a type the player cannot publish, /clock when not wanted)."""
        for name in names:
            self.topics.pop(name, None)

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9

    def cut_short(self) -> str | None:
        """Where the bag ends before its run did (Bag.cut_short), or None."""
        return self.bag.cut_short()

    def check_offset(self, offset_s: float) -> None:
        """BagError unless `offset_s` is inside the bag: 0 to its duration [s]."""
        if not 0.0 <= offset_s <= self.duration_s:
            raise BagError(f'{self.bag.path}: {offset_s:g} s is outside the bag (0 to {self.duration_s:.3f} s)')

    def time_ns(self, offset_s: float) -> int:
        """The bag time at an offset from its first message [ns]."""
        return self.start_ns + round(offset_s * 1e9)

    def offset_s(self, time_ns: int) -> float:
        """The offset of a bag time from its first message [s]."""
        return (time_ns - self.start_ns) / 1e9

    def messages(self, offset_s: float | None = None) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time [ns], serialized message) from `offset_s` (default: the start) in
        log-time order; first the latched topics' last messages logged before it, at its time."""
        begin = self.time_ns(self.start_s if offset_s is None else offset_s)
        latched = {name for name, t in self.topics.items() if t.qos.transient_local}
        held: dict[str, tuple[str, int, bytes]] = {}
        started = False
        ordered = self.bag.time_ordered(self.topics, since_ns=begin, keep=latched)
        try:
            for topic, t, raw in ordered:
                if not started:
                    if t < begin:
                        held[topic] = (topic, begin, raw)  # (only latched topics come before `begin`)
                        continue
                    started = True
                    yield from held.values()
                yield topic, t, raw
            if not started:
                yield from held.values()
        finally:
            self.out_of_order = self.bag.out_of_order


class ReadAhead:
    """Messages read by a thread of their own into a buffer of at most `max_bytes`, so that a
    paced player never waits while the storage parses a chunk (tens of milliseconds each). The
    first message is taken once `first_bytes` are read (or the whole bag, if smaller): a start
    or a seek does not wait for the whole buffer, and the thread stays ahead from there.

        with ReadAhead(playback.messages()) as messages:
            for topic, log_time_ns, raw in messages: ...
    """

    def __init__(self, messages: Iterable[tuple[str, int, bytes]], max_bytes: int = READ_AHEAD_BYTES,
                 first_bytes: int = FIRST_FILL_BYTES):
        self._source, self._max = messages, max_bytes
        self._buffer: collections.deque = collections.deque()
        self._bytes = 0
        self._done = self._closed = False
        self._error: BaseException | None = None
        self._cond = threading.Condition()
        self._thread = threading.Thread(target=self._fill, name='sled_read_ahead', daemon=True)
        self._thread.start()
        with self._cond:  # the first fill
            self._cond.wait_for(lambda: self._done or self._bytes >= min(first_bytes, self._max))

    def _fill(self) -> None:
        try:
            for item in self._source:
                with self._cond:
                    self._cond.wait_for(lambda: self._closed or self._bytes < self._max)
                    if self._closed:
                        return
                    self._buffer.append(item)
                    self._bytes += len(item[2])
                    self._cond.notify_all()
        except BaseException as exc:  # noqa: BLE001 - handed to the reader of the messages
            self._error = exc
        finally:
            getattr(self._source, 'close', lambda: None)()  # a generator: its files closed now
        with self._cond:
            self._done = True
            self._cond.notify_all()

    def __iter__(self) -> Iterator[tuple[str, int, bytes]]:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._buffer or self._done)
                if not self._buffer:
                    if self._error is not None:
                        raise self._error
                    return
                item = self._buffer.popleft()
                self._bytes -= len(item[2])
                if self._bytes < self._max // 2:
                    self._cond.notify_all()
            yield item

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self._thread.join(timeout=5.0)

    def __enter__(self) -> 'ReadAhead':
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _takes(pattern: str, topic: str) -> bool:
    """`pattern` names `topic`, or ends in `*` and `topic` is below it."""
    return topic.startswith(pattern[:-1]) if pattern.endswith('*') else topic == pattern


def _played_qos(offered: str) -> TopicQos:
    """A topic's QoS on replay: the recorded reliability and durability (reliable and
    volatile, rosbag2's default, when the bag does not say); a latched topic keeps its
    recorded depth (what a late subscriber gets), any other the telemetry's, so that a paced
    replay rides out a slow subscriber as the simulator does."""
    qos = parse_qos(offered) or TopicQos(reliable=True, depth=TELEMETRY.depth)
    return qos if qos.transient_local else TopicQos(qos.reliable, max(qos.depth, TELEMETRY.depth))
