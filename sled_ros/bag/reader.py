"""Reading rosbag2 bags, complete or cut short by a crash: `Bag`, on an mcap file walker of its
own (it reads a killed file as far as it is whole, and a complete file's topics from its
summary; the records themselves in mcap_records.py) and on sqlite3.

The walker reads the MCAP records it needs (Schema, Channel, Message, Chunk, Chunk Index,
Statistics, Footer) and skips the rest; the `mcap` library's stream reader, a Python object per
record, took about 2 s for the 1.6-MB reference bag, most of `sled analyze`
(docs/performance.md).
"""

from __future__ import annotations

import heapq
import re
import sqlite3
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np
import yaml

from ..telemetry.qos import TopicQos
from .errors import BagError
from .mcap_records import (MAGIC, OP_CHUNK, OP_FOOTER, OP_MESSAGE_INDEX, RECORD, U64, chunk_records, indexed,
                           indexed_blocks, read_summary, records)

REORDER_BYTES = 32 * 2**20  # messages held to order a bag without chunk indexes (sled run's 5-s blocks at 1 kHz: 10 MB)
SAFE_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)  # libyaml's, where PyYAML has it


@dataclass
class Topic:
    name: str
    msgtype: str
    count: int
    offered_qos: str = ''


class Bag:
    """A recorded bag, complete or cut short by a crash.

        bag = Bag('bags/run1')
        bag.topics                      # {name: Topic(name, msgtype, count, offered_qos)}
        for topic, log_time_ns, raw in bag.messages(['/sled/slippers']): ...
        bag.start_ns, bag.end_ns        # the first and last log time (after bag.topics)
        bag.cut_at                      # where a file of the bag ends inside a record (None if whole)
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not self.path.exists():
            raise BagError(f'{self.path}: no such bag')
        self.custom_data: dict[str, str] = {}  # the metadata's custom_data (none in a cut-short bag)
        self._meta_messages = self._meta_duration_ns = 0  # what the metadata says the bag holds
        if self.path.is_file():  # a bare storage file
            self.files = [self.path]
            self.complete = False
        else:
            self.files = sorted((f for pattern in ('*.mcap', '*.db3', '.part_*/*.mcap', '.part_*/*.db3')
                                 for f in self.path.glob(pattern)), key=_file_order)
            meta = self.path / 'metadata.yaml'
            self.complete = meta.exists()
            if self.complete:
                try:
                    info = yaml.load(meta.read_text(), Loader=SAFE_LOADER)['rosbag2_bagfile_information']
                    listed = [self.path / name for name in info.get('relative_file_paths') or []]
                    self.custom_data = {str(k): str(v) for k, v in (info.get('custom_data') or {}).items()}
                    self._meta_messages = int(info.get('message_count') or 0)
                    self._meta_duration_ns = int((info.get('duration') or {}).get('nanoseconds') or 0)
                except (yaml.YAMLError, KeyError, TypeError, ValueError, AttributeError, UnicodeDecodeError):
                    raise BagError(f'{meta}: not rosbag2 metadata') from None
                self.files = [f for f in listed if f.exists()] or self.files
        if not self.files:
            raise BagError(f'{self.path}: not a bag (no .mcap or .db3 file)')
        self._channels: dict[str, tuple[str, str]] = {}  # topic -> (msgtype, offered QoS)
        self._topics: dict[str, Topic] | None = None
        self.start_ns = self.end_ns = 0  # the first and the last log time, once scanned
        self.cut_at: str | None = None  # the file that ends inside a record, and where, once read so far
        self._summaries: dict[Path, tuple | None] = {}  # an mcap file's summary, read once

    @property
    def topics(self) -> dict[str, Topic]:
        if self._topics is None:
            summary = self._mcap_summary() if all(f.suffix == '.mcap' for f in self.files) else None
            if summary is None:
                counts: dict[str, int] = {}
                first = last = None
                for topic, t, _ in self._scan(None, with_data=False):
                    counts[topic] = counts.get(topic, 0) + 1
                    first, last = (t, t) if first is None else (min(first, t), max(last, t))
                summary = counts, first or 0, last or 0
            counts, self.start_ns, self.end_ns = summary
            self._topics = {name: Topic(name, msgtype, counts.get(name, 0), qos)
                            for name, (msgtype, qos) in self._channels.items()}
        return self._topics

    def cut_short(self) -> str | None:
        """Where the bag ends before its run did, in one line ('cut short at 15.00 s of the
        run's 27.43 s ...'), from its files (one ending inside a record, or without its
        closing records) and its metadata (fewer messages than it lists); None for a whole bag."""
        counts = self.topics
        held = sum(t.count for t in counts.values())
        span = (self.end_ns - self.start_ns) / 1e9 if held else 0.0
        if self.cut_at is None and self._meta_messages <= held:
            return None
        if self._meta_messages > held:
            of = f' of the run\'s {self._meta_duration_ns / 1e9:.2f} s' if self._meta_duration_ns else ''
            return (f'{self.path}: cut short at {span:.2f} s{of} ({held} of the {self._meta_messages} messages its '
                    'metadata lists)')
        return f'{self.path}: cut short at {span:.2f} s ({self.cut_at.partition(": ")[2]}; sled bag repair closes it)'

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time [ns], serialized message) in recording order."""
        return self._scan(None if topics is None else set(topics), with_data=True)

    def time_ordered(self, topics: Iterable[str], since_ns: int | None = None, keep: Iterable[str] = (),
                     window: int = REORDER_BYTES) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time [ns], serialized message) in log-time order (recording order among
        equal times): those from `since_ns` on, and of the `keep` topics those before it too
        (a latched topic's last message before a seek).

        In complete mcap files the chunk indexes say the earliest time still to come, so a
        message goes out as soon as nothing can come before it, and a chunk wholly before
        `since_ns` without a `keep` topic is not decompressed: a seek costs the chunks from
        there on. Otherwise messages are put in order through a window of `window` bytes; one
        that comes after the window has moved past its time goes out at once, counted in
        `out_of_order`."""
        wanted, keep = set(topics), set(keep)
        self.out_of_order = 0
        marked = all(f.suffix == '.mcap' and self._file_summary(f) and self._file_summary(f)[4] for f in self.files)
        if not marked:
            source = ((t, m, r) for t, m, r in self._scan(wanted, True) if since_ns is None or m >= since_ns
                      or t in keep)
            yield from self._windowed(source, window)
            return
        heap: list = []
        seq = 0
        later = _earliest_after([self._file_summary(f)[4] for f in self.files])
        for index, file in enumerate(self.files):
            for topic, t, raw in self._mcap_messages(file, wanted, True, since_ns=since_ns, keep=keep,
                                                     marks=later[index]):
                if topic is None:  # a chunk done: nothing earlier than t is still to come
                    while heap and heap[0][0] < t:
                        yield _popped(heap)
                elif since_ns is None or t >= since_ns or topic in keep:
                    heapq.heappush(heap, (t, seq, topic, raw))
                    seq += 1
        while heap:
            yield _popped(heap)

    def _windowed(self, messages, window: int):
        heap: list = []
        held = seq = 0
        last = None

        def earliest():
            nonlocal held, last
            t, _, topic, raw = heapq.heappop(heap)
            held -= len(raw)
            if last is not None and t < last:
                self.out_of_order += 1
            else:
                last = t
            return topic, t, raw

        for topic, t, raw in messages:
            heapq.heappush(heap, (t, seq, topic, raw))
            seq, held = seq + 1, held + len(raw)
            while held > window:
                yield earliest()
        while heap:
            yield earliest()

    def arrays(self, topics: Iterable[str]) -> dict[str, tuple[np.ndarray, np.ndarray | list[bytes]]]:
        """{topic: (log times [ns], messages)} of each topic that has messages, in recording
        order: the messages an (n, size) uint8 array where all have one size (the telemetry's),
        else a list of bytes. Faster than messages() for whole topics of a complete mcap bag (no
        Python object a message)."""
        wanted = set(topics)
        parts: dict[str, list] = {}
        if all(f.suffix == '.mcap' and self._file_summary(f) for f in self.files):
            for file in self.files:
                for topic, times, rows in self._mcap_messages(file, wanted, True, blocks=True):
                    parts.setdefault(topic, []).append((times, rows))
        else:
            collected: dict[str, tuple[list, list]] = {}
            for topic, t, raw in self.messages(wanted):
                times, raws = collected.setdefault(topic, ([], []))
                times.append(t)
                raws.append(raw)
            parts = {topic: [(np.array(times, dtype=np.int64), raws)] for topic, (times, raws) in collected.items()}
        out = {}
        for topic, blocks in parts.items():
            times = np.concatenate([t for t, _ in blocks])
            arrays = [rows for _, rows in blocks if isinstance(rows, np.ndarray)]
            if len(arrays) == len(blocks) and len({rows.shape[1] for rows in arrays}) == 1:
                out[topic] = (times, np.concatenate(arrays))
            else:
                out[topic] = (times, [bytes(r) for _, rows in blocks for r in rows])
        return out

    def deserialized(self, topic: str) -> list[tuple[int, object]]:
        """(log time, message) of every message on `topic`, deserialized by rosbags."""
        from ..telemetry.typestore import for_type
        info = self.topics.get(topic)
        if info is None:
            return []
        store = for_type(info.msgtype)
        return [(stamp, store.deserialize_cdr(raw, info.msgtype)) for _, stamp, raw in self.messages([topic])]

    def _scan(self, wanted, with_data: bool):
        for file in self.files:
            if file.suffix == '.db3':
                yield from self._sqlite_messages(file, wanted, with_data)
            else:
                yield from self._mcap_messages(file, wanted, with_data)

    def _mcap_messages(self, file: Path, wanted, with_data: bool, blocks: bool = False, since_ns: int | None = None,
                       keep=frozenset(), marks: dict[int, int] | None = None):
        """The messages of an mcap file up to its first incomplete record (a killed writer);
        with `blocks` (a complete file only), (topic, log times, messages) a chunk and topic.

        In a complete file (its summary read first) each chunk is read through the message
        indexes that follow it: a chunk without a wanted channel is not even decompressed, and
        the wanted messages are cut out by their offsets. A file cut short is walked record by
        record: its last indexes may be missing.

        With `since_ns`, a complete file's chunk whose messages are all before it gives only
        its `keep` topics' messages (none: not decompressed). With `marks` ({chunk offset: the
        earliest log time of any later chunk}), (None, that time, None) follows each chunk."""
        summary = self._file_summary(file)
        channels: dict[int, str] = summary[0] if summary else {}
        schemas: dict[int, str] = {}
        pending: tuple[bytes, list] | None = None  # a chunk of a complete file and its indexes so far
        with file.open('rb') as f:
            size = f.seek(0, 2)
            f.seek(0)
            start = f.read(len(MAGIC))
            if start != MAGIC[:len(start)]:
                raise BagError(f'{file}: not an mcap file')
            at = len(start)
            try:
                while True:
                    head = f.read(RECORD.size)
                    op, length = RECORD.unpack(head) if len(head) == RECORD.size else (None, 0)
                    if op is None or length > size - at - RECORD.size:
                        self.cut_at = f'{file}: cut short inside a record at byte {at}'  # what came before is whole
                        return
                    content = f.read(length)
                    at += RECORD.size + length
                    if op == OP_MESSAGE_INDEX and pending is not None:
                        pending[1].append(content)
                        continue
                    if pending is not None:
                        chunk, indexes, chunk_at = pending
                        chunk_wanted = wanted
                        if since_ns is not None and U64.unpack_from(chunk, 8)[0] < since_ns:  # its last message
                            chunk_wanted = keep if wanted is None else wanted & keep
                        if blocks:
                            yield from indexed_blocks(file, chunk, indexes, channels, chunk_wanted)
                        else:
                            yield from indexed(file, chunk, indexes, channels, chunk_wanted, with_data)
                        if marks is not None:
                            yield None, marks.get(chunk_at, 0), None
                        pending = None
                    if op == OP_CHUNK and summary:
                        pending = (content, [], at - RECORD.size - length)
                    elif op == OP_CHUNK:
                        yield from records(chunk_records(file, content), channels, schemas, self._channels,
                                           wanted, with_data)
                    elif op == OP_FOOTER:
                        if f.read(len(MAGIC)) != MAGIC:
                            self.cut_at = f'{file}: no closing record'  # everything before it was read
                        return
                    elif blocks:  # a message outside any chunk: a block of one
                        for topic, t, raw in records(head + content, channels, schemas, self._channels, wanted, with_data):
                            yield topic, np.array([t], dtype=np.int64), [raw]
                    else:
                        yield from records(head + content, channels, schemas, self._channels, wanted, with_data)
            except (struct.error, KeyError, UnicodeDecodeError, ValueError, IndexError, OverflowError) as exc:
                raise BagError(f'{file}: damaged near byte {at}: {type(exc).__name__}: {exc}') from None

    def _mcap_summary(self) -> tuple[dict[str, int], int, int] | None:
        """(messages per topic, first and last log time) of complete mcap files, from their
        summaries; None if one has none."""
        counts: dict[str, int] = {}
        first = last = None
        for file in self.files:
            summary = self._file_summary(file)
            if summary is None:
                return None
            channels, perchannel, start, end, _ = summary
            for channel, count in perchannel.items():
                if channel in channels:
                    counts[channels[channel]] = counts.get(channels[channel], 0) + count
            if perchannel:
                first = start if first is None else min(first, start)
                last = end if last is None else max(last, end)
        return counts, first or 0, last or 0

    def _file_summary(self, file: Path) -> tuple[dict[int, str], dict[int, int], int, int, list] | None:
        """(channel id -> topic, channel id -> messages, first and last log time, sorted
        (chunk offset, its first log time)) from the summary section of a complete mcap file
        (its Schema, Channel, Statistics and Chunk Index records); None for a file without one
        (cut short, or written without statistics)."""
        if file not in self._summaries:
            self._summaries[file] = read_summary(file, self._channels)
        return self._summaries[file]

    def _sqlite_messages(self, file: Path, wanted, with_data: bool):
        try:
            conn = sqlite3.connect(f'file:{file}?mode=ro', uri=True)
            rows = conn.execute('SELECT id, name, type, offered_qos_profiles FROM topics').fetchall()
        except sqlite3.DatabaseError as exc:
            raise BagError(f'{file}: unreadable sqlite3 bag: {exc}') from None
        names = {}
        for tid, name, msgtype, qos in rows:
            names[tid] = name
            self._channels[name] = (msgtype, qos)
        data = 'data' if with_data else 'NULL'
        try:
            for tid, stamp, raw in conn.execute(f'SELECT topic_id, timestamp, {data} FROM messages ORDER BY id'):
                if wanted is None or names[tid] in wanted:
                    yield names[tid], stamp, raw
        except sqlite3.DatabaseError as exc:  # a damaged file: what came before the damage
            self.cut_at = f'{file}: unreadable from there on ({exc})'
        finally:
            conn.close()

def _earliest_after(files: list[list[tuple[int, int]]]) -> list[dict[int, int]]:
    """Per file, {chunk offset: the earliest first log time of the chunks after it}, over this
    file's later chunks and every later file's (2**64 after the last)."""
    out, earliest = [], 2**64
    for chunks in reversed(files):
        marks = {}
        for at, first in reversed(chunks):
            marks[at] = earliest
            earliest = min(earliest, first)
        out.append(marks)
    return out[::-1]


def _popped(heap: list) -> tuple[str, int, bytes]:
    t, _, topic, raw = heapq.heappop(heap)
    return topic, t, raw


def _file_order(path: Path):
    """Files of a split bag in the order written: run_0, run_1, ..., run_10, then an open .part_N."""
    match = re.search(r'(\d+)$', path.stem)
    return (path.parent.name.startswith('.part_'), int(match.group(1)) if match else -1, path.name)


def parse_qos(text: str) -> TopicQos | None:
    """The first offered QoS profile recorded in a bag, as a TopicQos (None if unknown)."""
    try:
        profiles = yaml.load(text, Loader=SAFE_LOADER) if text else None
        first = profiles[0]
        reliable = first['reliability'] in (1, 'reliable')
        transient = first['durability'] in (1, 'transient_local')
        return TopicQos(reliable=reliable, depth=int(first.get('depth', 10)) or 10, transient_local=transient)
    except (yaml.YAMLError, TypeError, KeyError, IndexError, ValueError):
        return None
