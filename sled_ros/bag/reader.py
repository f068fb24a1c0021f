"""Reading rosbag2 bags, complete or cut short by a crash: `Bag`, on an mcap record walker of its
own (it reads a killed file as far as it is whole, and a complete file's topics from its
summary) and on sqlite3.

The walker reads the MCAP records it needs (https://mcap.dev/spec: Schema, Channel, Message,
Chunk, Chunk Index, Statistics, Footer) with struct and skips the rest; the `mcap` library's stream reader,
a Python object per record, took about 2 s for the 1.6-MB reference bag, most of
`sled analyze` (docs/performance.md).
"""

from __future__ import annotations

import heapq
import re
import sqlite3
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np
import yaml

from ..telemetry.qos import TopicQos
from .errors import BagError

MAGIC = b'\x89MCAP0\r\n'
OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS = (
    2, 3, 4, 5, 6, 7, 8, 11)
RECORD = struct.Struct('<BQ')  # opcode, content length
HEAD = struct.Struct('<BQHIQ')  # a message record's opcode, length, channel id, sequence, log time
MESSAGE_DATA = 22  # where a message's data starts in its content (after the publish time)
U16, U32, U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')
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
                        take = self._indexed_blocks if blocks else self._indexed
                        yield from take(file, chunk, indexes, channels, chunk_wanted, with_data)
                        if marks is not None:
                            yield None, marks.get(chunk_at, 0), None
                        pending = None
                    if op == OP_CHUNK and summary:
                        pending = (content, [], at - RECORD.size - length)
                    elif op == OP_CHUNK:
                        yield from self._records(self._chunk_records(file, content), channels, schemas, wanted,
                                                 with_data)
                    elif op == OP_FOOTER:
                        if f.read(len(MAGIC)) != MAGIC:
                            self.cut_at = f'{file}: no closing record'  # everything before it was read
                        return
                    elif blocks:  # a message outside any chunk: a block of one
                        for topic, t, raw in self._records(head + content, channels, schemas, wanted, with_data):
                            yield topic, np.array([t], dtype=np.int64), [raw]
                    else:
                        yield from self._records(head + content, channels, schemas, wanted, with_data)
            except (struct.error, KeyError, UnicodeDecodeError, ValueError, IndexError, OverflowError) as exc:
                raise BagError(f'{file}: damaged near byte {at}: {type(exc).__name__}: {exc}') from None

    @staticmethod
    def _picked(indexes: list, channels: dict, wanted) -> list:
        """(channel, its (log time, offset) pairs) of each wanted channel in a chunk's message indexes."""
        picked = []
        for index in indexes:
            channel, = U16.unpack_from(index, 0)
            count = U32.unpack_from(index, 2)[0] // 16
            if count and (wanted is None or channels[channel] in wanted):
                picked.append((channel, np.frombuffer(index, dtype='<u8', count=2 * count, offset=6).reshape(-1, 2)))
        return picked

    def _indexed_blocks(self, file: Path, chunk: bytes, indexes: list, channels: dict, wanted, with_data: bool):
        """(topic, log times, messages) of each wanted channel of a chunk, through its message
        indexes: the messages an (n, size) uint8 array if they have one size, else bytes."""
        picked = self._picked(indexes, channels, wanted)
        if not picked:
            return
        raw = np.frombuffer(self._chunk_records(file, chunk), dtype=np.uint8)
        for channel, entries in picked:
            entries = entries[np.argsort(entries[:, 1], kind='stable')]
            offsets = entries[:, 1].astype(np.int64)
            lengths = _record_lengths(raw, offsets)
            starts = offsets + RECORD.size + MESSAGE_DATA
            size = int(lengths[0]) - MESSAGE_DATA
            if np.all(lengths == lengths[0]) and np.all(np.diff(offsets) == RECORD.size + lengths[0]):
                # back to back, one size (a chunk of one topic): a strided view of the chunk
                rows = np.lib.stride_tricks.as_strided(raw[starts[0]:], (len(starts), size),
                                                       (RECORD.size + int(lengths[0]), 1), writeable=False)
            elif np.all(lengths == lengths[0]):
                rows = raw[starts[:, None] + np.arange(size)]
            else:
                rows = [raw[b:b + n - MESSAGE_DATA].tobytes() for b, n in zip(starts.tolist(), lengths.tolist())]
            yield channels[channel], entries[:, 0].astype(np.int64), rows

    def _indexed(self, file: Path, chunk: bytes, indexes: list, channels: dict, wanted, with_data: bool):
        """A chunk's wanted messages, in the chunk's order, through its message indexes."""
        picked = self._picked(indexes, channels, wanted)
        if not picked:
            return
        entries = np.concatenate([e for _, e in picked])
        ids = np.concatenate([np.full(len(e), c) for c, e in picked])
        order = np.argsort(entries[:, 1], kind='stable')
        log_times, offsets, ids = entries[order, 0].tolist(), entries[order, 1].astype(np.int64), ids[order].tolist()
        topics = [channels[c] for c in ids]
        if not with_data:
            yield from zip(topics, log_times, [None] * len(topics))
            return
        buf = self._chunk_records(file, chunk)
        raw = np.frombuffer(buf, dtype=np.uint8)
        lengths = _record_lengths(raw, offsets)
        starts = (offsets + RECORD.size + MESSAGE_DATA).tolist()
        ends = (offsets + RECORD.size + lengths).tolist()
        yield from zip(topics, log_times, [buf[b:e] for b, e in zip(starts, ends)])

    def _records(self, buf: bytes, channels: dict, schemas: dict, wanted, with_data: bool):
        """(topic, log time, data or None) of the messages among the records in `buf`, noting
        schemas and channels on the way."""
        off, end = 0, len(buf)
        head, record = HEAD.unpack_from, RECORD.unpack_from
        while off + RECORD.size <= end:
            if off + HEAD.size <= end:  # most records are messages: one unpack reads what they need
                op, length, channel, _, log_time = head(buf, off)
            else:
                op, length = record(buf, off)
            body, off = off + RECORD.size, off + RECORD.size + length
            if op == OP_MESSAGE:
                topic = channels[channel]
                if wanted is None or topic in wanted:
                    yield topic, log_time, (buf[body + MESSAGE_DATA:off] if with_data else None)
            elif op == OP_CHANNEL:
                self._channel(buf, body, channels, schemas)
            elif op == OP_SCHEMA:
                _schema(buf, body, schemas)

    def _channel(self, buf: bytes, at: int, channels: dict, schemas: dict) -> None:
        channel, schema_id = struct.unpack_from('<HH', buf, at)
        topic, at = _string(buf, at + 4)
        _, at = _string(buf, at)  # message encoding
        size, = U32.unpack_from(buf, at)
        metadata, at, end = {}, at + 4, at + 4 + size
        while at < end:
            key, at = _string(buf, at)
            metadata[key], at = _string(buf, at)
        channels[channel] = topic
        self._channels[topic] = (schemas.get(schema_id, ''), metadata.get('offered_qos_profiles', ''))

    @staticmethod
    def _chunk_records(file: Path, content: bytes) -> bytes:
        """A chunk's records, decompressed, checked against the chunk's CRC where it has one
        (BagError: a damaged file, not data)."""
        compression, at = _string(content, 28)  # after start and end time, uncompressed size and crc
        size, = U64.unpack_from(content, at)
        data = content[at + 8:at + 8 + size]
        start_ns, crc = U64.unpack_from(content, 0)[0], U32.unpack_from(content, 24)[0]
        try:
            if compression == 'zstd':
                import zstandard
                data = zstandard.ZstdDecompressor().decompress(data, max_output_size=U64.unpack_from(content, 16)[0])
            elif compression == 'lz4':
                import lz4.frame
                data = lz4.frame.decompress(data)
            elif compression:
                raise BagError(f'{file}: unreadable mcap file: chunk compression {compression!r}')
        except BagError:
            raise
        except Exception as exc:  # noqa: BLE001 - each decompressor's own error for bytes that are not its
            raise BagError(f'{file}: damaged: the chunk of messages from {start_ns / 1e9:.3f} s does not decompress '
                           f'({type(exc).__name__})') from None
        if crc and zlib.crc32(data) != crc:
            raise BagError(f'{file}: damaged: the chunk of messages from {start_ns / 1e9:.3f} s fails its CRC')
        return data

    def _mcap_summary(self) -> tuple[dict[str, int], int, int] | None:
        """(messages per topic, first and last log time) of complete mcap files, from their
        summaries; None if one has none."""
        counts: dict[str, int] = {}
        first = last = None
        for file in self.files:
            summary = self._file_summary(file)
            if summary is None:
                return None
            channels, per_channel, start, end, _ = summary
            for channel, count in per_channel.items():
                if channel in channels:
                    counts[channels[channel]] = counts.get(channels[channel], 0) + count
            if per_channel:
                first = start if first is None else min(first, start)
                last = end if last is None else max(last, end)
        return counts, first or 0, last or 0

    def _file_summary(self, file: Path) -> tuple[dict[int, str], dict[int, int], int, int, list] | None:
        """(channel id -> topic, channel id -> messages, first and last log time, sorted
        (chunk offset, its first log time)) from the summary section of a complete mcap file
        (its Schema, Channel, Statistics and Chunk Index records); None for a file without one
        (cut short, or written without statistics)."""
        if file not in self._summaries:
            self._summaries[file] = self._read_summary(file)
        return self._summaries[file]

    def _read_summary(self, file: Path) -> tuple[dict[int, str], dict[int, int], int, int, list] | None:
        tail_size = len(MAGIC) + 20 + RECORD.size  # the footer: summary start, summary offset start, crc
        with file.open('rb') as f:
            size = f.seek(0, 2)
            if size < len(MAGIC) + tail_size:
                return None
            f.seek(size - tail_size)
            tail = f.read()
            if tail[-len(MAGIC):] != MAGIC or tail[0] != OP_FOOTER:
                return None
            summary_start, = U64.unpack_from(tail, RECORD.size)
            if not len(MAGIC) <= summary_start < size - tail_size:
                return None
            f.seek(summary_start)
            buf = f.read(size - tail_size - summary_start)
        channels: dict[int, str] = {}
        schemas: dict[int, str] = {}
        statistics = None
        chunks = []  # (chunk record offset, its first log time) from the Chunk Index records
        off = 0
        while off + RECORD.size <= len(buf):
            op, length = RECORD.unpack_from(buf, off)
            body, off = off + RECORD.size, off + RECORD.size + length
            if op == OP_SCHEMA:
                _schema(buf, body, schemas)
            elif op == OP_CHANNEL:
                self._channel(buf, body, channels, schemas)
            elif op == OP_STATISTICS:
                statistics = body
            elif op == OP_CHUNK_INDEX:
                first, _, at = struct.unpack_from('<QQQ', buf, body)
                chunks.append((at, first))
        if statistics is None:
            return None
        start, end = struct.unpack_from('<QQ', buf, statistics + 26)  # after the counts of everything
        size, = U32.unpack_from(buf, statistics + 42)
        per_channel = dict(struct.unpack_from('<HQ', buf, at) for at in range(statistics + 46, statistics + 46 + size, 10))
        return channels, per_channel, start, end, sorted(chunks)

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


def _record_lengths(raw: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """The content length of the record at each offset of a chunk's records (its uint64 after
    the opcode)."""
    return raw[offsets[:, None] + 1 + np.arange(8)].copy().view('<u8').ravel().astype(np.int64)


def _schema(buf: bytes, at: int, schemas: dict) -> None:
    """Note a Schema record's id and name (its encoding and data are not needed)."""
    schema_id, = U16.unpack_from(buf, at)
    schemas[schema_id], _ = _string(buf, at + 2)


def _string(buf: bytes, at: int) -> tuple[str, int]:
    """An MCAP string (uint32 length, UTF-8) at `at`, and where it ends."""
    size, = U32.unpack_from(buf, at)
    return buf[at + 4:at + 4 + size].decode(), at + 4 + size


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
