"""Reading and writing rosbag2 bags: the project's only bag code.

Writing goes through rosbags' Writer (mcap by default, sqlite3 on request), with one addition
that makes a bag survive a SIGKILL: `flush()` hands everything written so far to the
operating system (for mcap it closes the pending chunk; for sqlite3 it commits), and the
writer calls it at least every `flush_interval_s`. A killed recording therefore lacks only
its last fraction of a second and its metadata.yaml.

Reading (`Bag`) works on complete bags and on such cut-short ones: mcap files are scanned
record by record up to the first incomplete record, sqlite3 databases are queried directly.
`repair()` turns a cut-short bag into a complete one that any rosbag2 reader opens.
"""

from __future__ import annotations

import io
import re
import shutil
import sqlite3
import struct
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator, Sequence

import lz4.frame
import numpy as np
import yaml
import zstandard
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.rosbag2.storage_mcap import (McapWriter, PendingChunk, write_record, write_string, write_uint16,
                                          write_uint32, write_uint64)
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer

from .messages import TOPIC_TYPES, TYPESTORE
from .qos import TOPIC_QOS, TopicQos

STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
FLUSH_INTERVAL_S = 0.5  # at most this much is lost when the writer is killed
ROS_DISTRO = 'kilted'  # what the bag says it was recorded with (rosbags writes its own name)


def _as_kilted(metadata: str) -> str:
    return metadata.replace('ros_distro: rosbags', f'ros_distro: {ROS_DISTRO}')


MCAP_CHUNK_BYTES = 2**20  # rosbags closes a chunk once it holds more than this


def _mcap_message_records(size: int) -> np.dtype:
    """An MCAP Message record (opcode 0x05) with `size` bytes of data, as one packed row."""
    return np.dtype([('opcode', 'u1'), ('length', '<u8'), ('channel', '<u2'), ('sequence', '<u4'),
                     ('log_time', '<u8'), ('publish_time', '<u8'), ('data', 'u1', (size,))])


class _McapStorage(McapWriter):
    """rosbags' mcap storage, with `write_block`: a block of equal-sized messages of one topic
    written as numpy rows, byte for byte what `write` would write message by message, at about
    a seventh of the cost (a reference run's 165 000 messages took most of `sled run`'s time)."""

    def write_block(self, connection, stamps: np.ndarray, messages: np.ndarray) -> None:
        n, size = messages.shape
        records = np.zeros(n, _mcap_message_records(size))
        records['opcode'] = 0x05
        records['length'] = records.itemsize - 9  # everything after opcode and length
        records['channel'] = connection.id
        records['log_time'] = records['publish_time'] = stamps
        records['data'] = messages
        self.message_start_time = min(int(stamps[0]), self.message_start_time)
        self.message_end_time = max(int(stamps[-1]), self.message_end_time)
        self.channel_stats[connection.id] += n
        start = 0
        while start < n:
            chunk = self.chunk
            # as many as fill the chunk past its size, as message-by-message writing would
            room = max(MCAP_CHUNK_BYTES - chunk.bio.tell(), 0) // records.itemsize + 1
            part = records[start:start + room]
            offsets = chunk.bio.tell() + records.itemsize * np.arange(len(part), dtype=np.uint64)
            chunk.msgs[connection.id].append(np.column_stack((part['log_time'], offsets)))
            chunk.message_start_time = min(int(part['log_time'][0]), chunk.message_start_time)
            chunk.message_end_time = max(int(part['log_time'][-1]), chunk.message_end_time)
            chunk.bio.write(part.tobytes())
            start += len(part)
            if chunk.bio.tell() > MCAP_CHUNK_BYTES:
                self.close_chunk()

    def close_chunk(self) -> None:
        """rosbags' close_chunk, with each channel's message index written as one array: the
        chunk record, a message index record per channel, the chunk's index entry kept for the
        summary (MCAP specification, "Chunk", "Message Index", "Chunk Index")."""
        chunk = self.chunk
        rec = io.BytesIO()
        for value in (chunk.message_start_time, chunk.message_end_time, chunk.bio.tell()):
            write_uint64(rec, value)
        write_uint32(rec, 0)  # no CRC
        compressed = self.compressor(chunk.bio.getvalue())
        write_string(rec, self.compression)
        write_uint64(rec, len(compressed))
        rec.write(compressed)
        chunk_start = self.bio.tell()
        write_record(self.bio, 0x06, rec)
        chunk_end = self.bio.tell()

        offsets = []
        for cid, entries in chunk.msgs.items():
            # write() appends (log_time, offset) tuples, write_block (k, 2) arrays
            index = np.concatenate([np.asarray(entry, dtype='<u8').reshape(-1, 2) for entry in entries])
            offsets.append((cid, self.bio.tell()))
            rec = io.BytesIO()
            write_uint16(rec, cid)
            write_uint32(rec, index.nbytes)
            rec.write(index.tobytes())
            write_record(self.bio, 0x07, rec)

        rec = io.BytesIO()
        for value in (chunk.message_start_time, chunk.message_end_time, chunk_start, chunk_end - chunk_start):
            write_uint64(rec, value)
        write_uint32(rec, len(offsets) * 10)
        for cid, offset in offsets:
            write_uint16(rec, cid)
            write_uint64(rec, offset)
        write_uint64(rec, self.bio.tell() - chunk_end)
        write_string(rec, self.compression)
        write_uint64(rec, len(compressed))
        write_uint64(rec, chunk.bio.tell())
        self.chunks.append(rec)
        self.chunk = PendingChunk(2**63 - 1, 0, io.BytesIO(), defaultdict(list))

    def close(self, version: int, metadata: str) -> None:
        super().close(version, _as_kilted(metadata))  # the metadata record inside the file


class _Sqlite3Storage(Sqlite3Writer):
    def write_block(self, connection, stamps: np.ndarray, messages: np.ndarray) -> None:
        self.cursor.executemany('INSERT INTO messages (topic_id, timestamp, data) VALUES(?, ?, ?)',
                                zip([connection.id] * len(stamps), stamps.tolist(), map(np.ndarray.tobytes, messages)))

    def close(self, version: int, metadata: str) -> None:
        self.cursor.execute('UPDATE schema SET ros_distro = ?', (ROS_DISTRO,))
        super().close(version, _as_kilted(metadata))


class _Writer(Writer):
    """rosbags' Writer, with ros_distro `kilted` in metadata.yaml and in the storage file,
    where rosbag2's own tools (`ros2 bag info`) read it."""
    STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: _McapStorage,
                       StoragePlugin.SQLITE3: _Sqlite3Storage}

    def write_block(self, connection, stamps: np.ndarray, messages: np.ndarray) -> None:
        """Equal-sized messages of one topic, oldest first, as rows of a uint8 array."""
        if connection not in self.connections:
            raise WriterError(f'Tried to write to unknown connection {connection!r}.')
        if self.compression_mode == CompressionMode.MESSAGE:  # each message compressed alone: one by one
            for stamp, row in zip(stamps.tolist(), messages):
                self.write(connection, stamp, row.tobytes())
            return
        self.storage.write_block(connection, stamps, messages)
        self.counts[connection.id] += len(stamps)
        self.min_timestamp = min(int(stamps[0]), self.min_timestamp)
        self.max_timestamp = max(int(stamps[-1]), self.max_timestamp)

    def close(self) -> None:
        super().close()
        self.metapath.write_text(_as_kilted(self.metapath.read_text()))
_INFINITE = QosTime(2147483647, 4294967295)


class BagError(RuntimeError):
    """A bag that cannot be written or read; the message names the path."""


def rosbag_qos(qos: TopicQos) -> list[Qos]:
    return [Qos(QosHistory.KEEP_LAST, qos.depth,
                QosReliability.RELIABLE if qos.reliable else QosReliability.BEST_EFFORT,
                QosDurability.TRANSIENT_LOCAL if qos.transient_local else QosDurability.VOLATILE,
                _INFINITE, _INFINITE, QosLiveliness.AUTOMATIC, _INFINITE, False)]


class BagWriter:
    """A rosbag2 bag being written. Refuses an existing path.

        with BagWriter('bags/run1') as bag:
            bag.write('/sled/slippers', stamp_ns, raw_cdr_bytes)

    With split_duration_s or split_size_bytes the bag is written as several files (one
    folder, one metadata.yaml listing them all, as rosbag2 splits): each file is written by
    its own rosbags Writer in a hidden sub-folder, moved beside the metadata when it closes.
    """

    def __init__(self, path: str | Path, storage: str = 'mcap', flush_interval_s: float = FLUSH_INTERVAL_S,
                 split_duration_s: float = 0.0, split_size_bytes: int = 0, compress: bool = False):
        if storage not in STORAGES:
            raise BagError(f'storage must be one of {", ".join(STORAGES)}, not {storage!r}')
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f'{self.path}: exists already; a bag is never overwritten')
        if compress and storage != 'mcap':
            raise BagError('compression needs the mcap storage')
        self.storage = storage
        self.compress = compress  # zstd chunks (mcap)
        self.flush_interval_s = flush_interval_s
        self.split_duration_ns = int(split_duration_s * 1e9)
        self.split_size_bytes = int(split_size_bytes)
        self.splitting = bool(self.split_duration_ns or self.split_size_bytes)
        self._topics: dict[str, tuple[str, TopicQos]] = {}
        self._parts: list[dict] = []  # metadata of the closed files
        self.count = 0
        self.bytes = 0
        self.closed = False
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            if self.splitting:
                self.path.mkdir()
        except OSError as exc:
            raise BagError(f'{self.path}: cannot create: {exc.strerror or exc}') from None
        self._open_part()

    @property
    def files(self) -> int:
        return len(self._parts) + (0 if self.closed else 1)

    def _part_dir(self, index: int) -> Path:
        return self.path / f'.part_{index}' if self.splitting else self.path

    def _open_part(self) -> None:
        index = len(self._parts)
        self._writer = _Writer(self._part_dir(index), version=9, storage_plugin=STORAGES[self.storage])
        if self.compress:
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        try:
            self._writer.open()
        except OSError as exc:
            raise BagError(f'{self.path}: cannot create: {exc.strerror or exc}') from None
        self._connections = {}
        for topic, (msgtype, qos) in self._topics.items():
            self._connect(topic, msgtype, qos)
        self._part_start: int | None = None
        self._part_bytes = 0
        self._last_flush = time.monotonic()

    def _connect(self, topic: str, msgtype: str, qos: TopicQos):
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=TYPESTORE, offered_qos_profiles=rosbag_qos(qos))
        return self._connections[topic]

    def add_topic(self, topic: str, msgtype: str | None = None, qos: TopicQos | None = None):
        """Register a topic (its type and offered QoS go into the bag's metadata)."""
        if topic not in self._topics:
            self._topics[topic] = (msgtype or TOPIC_TYPES[topic],
                                   qos or TOPIC_QOS.get(topic, TopicQos(reliable=True, depth=10)))
            self._connect(topic, *self._topics[topic])
        return self._connections[topic]

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        timestamp_ns = int(timestamp_ns)
        if self.splitting:
            self._maybe_split(timestamp_ns)
        connection = self._connections.get(topic) or self.add_topic(topic)
        try:
            self._writer.write(connection, timestamp_ns, data)
        except OSError as exc:
            raise BagError(f'{self.path}: cannot write: {exc.strerror or exc}') from None
        self.count += 1
        self.bytes += len(data)
        self._part_bytes += len(data)
        if time.monotonic() - self._last_flush >= self.flush_interval_s:
            self.flush()

    def write_many(self, topic: str, timestamps_ns: Sequence[int], messages: np.ndarray) -> None:
        """Messages as rows of a uint8 array (TelemetryEncoder output), oldest first."""
        stamps = np.asarray(timestamps_ns, dtype=np.int64)
        if self.splitting:  # a split may fall inside the block: message by message
            for stamp, row in zip(stamps.tolist(), messages):
                self.write(topic, stamp, row.tobytes())
            return
        if not len(stamps):
            return
        connection = self._connections.get(topic) or self.add_topic(topic)
        try:
            self._writer.write_block(connection, stamps, messages)
        except OSError as exc:
            raise BagError(f'{self.path}: cannot write: {exc.strerror or exc}') from None
        self.count += len(stamps)
        self.bytes += messages.size
        self._part_bytes += messages.size
        if time.monotonic() - self._last_flush >= self.flush_interval_s:
            self.flush()

    def _maybe_split(self, timestamp_ns: int) -> None:
        if self._part_start is None:
            self._part_start = timestamp_ns
            return
        if ((self.split_duration_ns and timestamp_ns - self._part_start >= self.split_duration_ns)
                or (self.split_size_bytes and self._part_bytes >= self.split_size_bytes)):
            self._close_part()
            self._open_part()
            self._part_start = timestamp_ns

    def flush(self) -> None:
        """Hand every message written so far to the operating system."""
        storage = self._writer.storage
        if storage is None:
            return
        try:
            if self.storage == 'mcap':
                if storage.chunk.bio.tell():
                    storage.close_chunk()
                storage.bio.flush()
            else:
                storage.conn.commit()
        except (OSError, sqlite3.Error) as exc:
            raise BagError(f'{self.path}: cannot write: {getattr(exc, "strerror", None) or exc}') from None
        self._last_flush = time.monotonic()

    def maybe_flush(self) -> None:
        """Flush if the last flush is older than the interval (call it from a timer)."""
        if not self.closed and time.monotonic() - self._last_flush >= self.flush_interval_s:
            self.flush()

    def _close_part(self) -> None:
        try:
            self._writer.close()
        except (OSError, sqlite3.Error) as exc:
            raise BagError(f'{self.path}: cannot close: {getattr(exc, "strerror", None) or exc}') from None
        if not self.splitting:
            return
        folder = self._part_dir(len(self._parts))
        info = yaml.safe_load((folder / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        (old,) = info['relative_file_paths']
        name = f'{self.path.name}_{len(self._parts)}{Path(old).suffix}'
        (folder / old).rename(self.path / name)
        (folder / 'metadata.yaml').unlink()
        folder.rmdir()
        for entry in info['files']:
            entry['path'] = name
        info['relative_file_paths'] = [name]
        self._parts.append(info)

    def close(self) -> None:
        """Write the rest and the metadata: the bag is complete."""
        if self.closed:
            return
        self.closed = True
        self._close_part()
        if self.splitting:
            (self.path / 'metadata.yaml').write_text(yaml.safe_dump(
                {'rosbag2_bagfile_information': _merge_metadata(self._parts)}, sort_keys=False))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _merge_metadata(parts: list[dict]) -> dict:
    """One bag's metadata from the metadata of its files."""
    merged = dict(parts[0])
    starts = [p['starting_time']['nanoseconds_since_epoch'] for p in parts if p['message_count']]
    ends = [p['starting_time']['nanoseconds_since_epoch'] + p['duration']['nanoseconds'] for p in parts if p['message_count']]
    start = min(starts) if starts else 0
    merged['starting_time'] = {'nanoseconds_since_epoch': start}
    merged['duration'] = {'nanoseconds': (max(ends) - start) if ends else 0}
    merged['message_count'] = sum(p['message_count'] for p in parts)
    merged['relative_file_paths'] = [name for p in parts for name in p['relative_file_paths']]
    merged['files'] = [entry for p in parts for entry in p['files']]
    topics: dict[str, dict] = {}
    for part in parts:
        for entry in part['topics_with_message_count']:
            name = entry['topic_metadata']['name']
            if name in topics:
                topics[name]['message_count'] += entry['message_count']
            else:
                topics[name] = {'message_count': entry['message_count'], 'topic_metadata': entry['topic_metadata']}
    merged['topics_with_message_count'] = list(topics.values())
    return merged


# ---- reading ---------------------------------------------------------------------------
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
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not self.path.exists():
            raise BagError(f'{self.path}: no such bag')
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
                    info = yaml.safe_load(meta.read_text())['rosbag2_bagfile_information']
                    listed = [self.path / name for name in info.get('relative_file_paths') or []]
                except (yaml.YAMLError, KeyError, TypeError):
                    raise BagError(f'{meta}: not rosbag2 metadata') from None
                self.files = [f for f in listed if f.exists()] or self.files
        if not self.files:
            raise BagError(f'{self.path}: not a bag (no .mcap or .db3 file)')
        self._channels: dict[str, tuple[str, str]] = {}  # topic -> (msgtype, offered QoS)
        self._topics: dict[str, Topic] | None = None

    @property
    def topics(self) -> dict[str, Topic]:
        if self._topics is None:
            counts: dict[str, int] = {}
            for topic, _, _ in self._scan(None, with_data=False):
                counts[topic] = counts.get(topic, 0) + 1
            self._topics = {name: Topic(name, msgtype, counts.get(name, 0), qos)
                            for name, (msgtype, qos) in self._channels.items()}
        return self._topics

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time [ns], serialized message) in recording order."""
        return self._scan(None if topics is None else set(topics), with_data=True)

    def deserialized(self, topic: str) -> list[tuple[int, object]]:
        """(log time, message) of every message on `topic`, deserialized by rosbags."""
        info = self.topics.get(topic)
        if info is None:
            return []
        return [(stamp, TYPESTORE.deserialize_cdr(raw, info.msgtype)) for _, stamp, raw in self.messages([topic])]

    def _scan(self, wanted, with_data: bool):
        for file in self.files:
            if file.suffix == '.db3':
                yield from self._sqlite_messages(file, wanted, with_data)
            else:
                with file.open('rb') as f:
                    if f.read(8) != MCAP_MAGIC:
                        raise BagError(f'{file}: not an mcap file')
                    channels: dict[int, str] = {}
                    schemas: dict[int, str] = {}
                    for op, body in _mcap_records(f):
                        yield from self._mcap_record(op, body, channels, schemas, wanted, with_data)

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
        finally:
            conn.close()

    def _mcap_record(self, op, body, channels, schemas, wanted, with_data):
        if op == 0x03:  # Schema
            sid, = struct.unpack_from('<H', body)
            schemas[sid] = _mcap_string(body, 2)[0]
        elif op == 0x04:  # Channel
            cid, sid = struct.unpack_from('<HH', body)
            topic, pos = _mcap_string(body, 4)
            pos = _mcap_string(body, pos)[1]  # message encoding
            end = pos + 4 + struct.unpack_from('<I', body, pos)[0]
            pos, qos = pos + 4, ''
            while pos < end:
                key, pos = _mcap_string(body, pos)
                value, pos = _mcap_string(body, pos)
                if key == 'offered_qos_profiles':
                    qos = value
            channels[cid] = topic
            self._channels[topic] = (schemas.get(sid, ''), qos)
        elif op == 0x05:  # Message
            cid, _, log_time = struct.unpack_from('<HIQ', body)
            topic = channels[cid]
            if wanted is None or topic in wanted:
                yield topic, log_time, (bytes(body[22:]) if with_data else None)
        elif op == 0x06:  # Chunk: the records inside, decompressed
            size = struct.unpack_from('<Q', body, 16)[0]
            compression, pos = _mcap_string(body, 28)
            length, = struct.unpack_from('<Q', body, pos)
            data = body[pos + 8:pos + 8 + length]
            if compression == 'zstd':
                data = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
            elif compression == 'lz4':
                data = lz4.frame.decompress(data)
            elif compression:
                raise BagError(f'unsupported mcap chunk compression {compression!r}')
            for sub_op, sub_body in _mcap_records(io.BytesIO(data)):
                yield from self._mcap_record(sub_op, sub_body, channels, schemas, wanted, with_data)


def _file_order(path: Path):
    """Files of a split bag in the order written: run_0, run_1, ..., run_10, then an open .part_N."""
    match = re.search(r'(\d+)$', path.stem)
    return (path.parent.name.startswith('.part_'), int(match.group(1)) if match else -1, path.name)


MCAP_MAGIC = b'\x89MCAP0\r\n'


def _mcap_string(body, pos: int) -> tuple[str, int]:
    n, = struct.unpack_from('<I', body, pos)
    return bytes(body[pos + 4:pos + 4 + n]).decode(), pos + 4 + n


def _mcap_records(f) -> Iterator[tuple[int, memoryview]]:
    """(opcode, body) of each complete record of the data section; stops quietly at a
    truncated record (a killed writer) or where the summary begins."""
    while True:
        head = f.read(9)
        if len(head) < 9:
            return
        op, length = struct.unpack('<BQ', head)
        if op in (0x02, 0x0F):  # Footer, Data End
            return
        body = f.read(length)
        if len(body) < length:
            return
        yield op, memoryview(body)


def repair(path: str | Path) -> Path:
    """Make a cut-short bag complete: its readable messages are rewritten by rosbags into a
    new bag at `path`; the original is kept beside it as `<path>.orig`. Returns that path."""
    path = Path(path)
    bag = Bag(path)
    storage = 'sqlite3' if bag.files[0].suffix == '.db3' else 'mcap'
    original = path.with_name(path.name + '.orig')
    if original.exists():
        raise BagError(f'{original}: exists already; move it away first')
    workdir = path.with_name(f'.{path.name}.repairing')
    shutil.rmtree(workdir, ignore_errors=True)
    fresh = workdir / path.name  # rosbags names the storage file after the folder
    with BagWriter(fresh, storage=storage) as out:
        for name, info in bag.topics.items():
            out.add_topic(name, info.msgtype, _parse_qos(info.offered_qos) or TOPIC_QOS.get(name))
        for topic, stamp, raw in bag.messages():
            out.write(topic, stamp, raw)
    path.rename(original)
    fresh.rename(path)
    workdir.rmdir()
    return original


def _parse_qos(text: str) -> TopicQos | None:
    """The first offered QoS profile recorded in a bag, as a TopicQos (None if unknown)."""
    try:
        profiles = yaml.safe_load(text) if text else None
        first = profiles[0]
        reliable = first['reliability'] in (1, 'reliable')
        transient = first['durability'] in (1, 'transient_local')
        return TopicQos(reliable=reliable, depth=int(first.get('depth', 10)) or 10, transient_local=transient)
    except (yaml.YAMLError, TypeError, KeyError, IndexError, ValueError):
        return None


# ---- a recorded run, as the analysis wants it ---------------------------------------------
@dataclass
class RecordedRun:
    path: Path
    telemetry: dict[str, np.ndarray]  # 't' [s] and the fields of sled_ros.analysis.summary
    configs: list[tuple[int, dict]]  # (log time, configuration) of every /sled/config
    model: str  # lateral, vertical or both, from the recorded joints
    rate_hz: float
    complete: bool  # the bag was closed cleanly (else: cut short, read as far as it goes)
    stations: dict = field(default_factory=dict)  # station -> (t [s], acceleration (n, 3) in body axes)

    @property
    def config(self) -> dict:
        """The configuration the run started with (the reference one if none was recorded)."""
        from .model.parameters import defaults
        return self.configs[0][1] if self.configs else defaults()


def read_station(path: str | Path, station: str) -> tuple[np.ndarray, np.ndarray]:
    """(t [s], acceleration (n, 3) [m/s^2] in body axes: along, lateral, vertical) of a
    station's /sled/imu/<station> in a bag; BagError naming the stations it has if not there."""
    from .messages import imu_topic, is_imu_topic
    bag = Bag(path)
    topic = imu_topic(station)
    if topic not in bag.topics:
        have = sorted(t.rsplit('/', 1)[1] for t in bag.topics if is_imu_topic(t))
        raise BagError(f'{path}: no station {station!r} (/sled/imu/{station}); it has '
                       f'{", ".join(have) if have else "no stations"}')
    return _station_series([raw for _, _, raw in bag.messages([topic])], station)


def _station_series(raws, station: str) -> tuple[np.ndarray, np.ndarray]:
    """(t [s], acceleration (n, 3)) of a station's messages, in stamp order."""
    from .messages import decode_imu
    f = decode_imu(raws, station)
    order = np.argsort(f['stamp'], kind='stable')
    return f['stamp'][order] / 1e9, np.column_stack([f['ax'], f['ay'], f['az']])[order]


def read_run(path: str | Path) -> RecordedRun:
    """The telemetry of a bag made by `sled run` or by the recorder, samples aligned by stamp."""
    from .analysis.summary import sample_rate
    from .messages import ACCEL, CONFIG, IMU_PREFIX, ODOM, SLIPPERS, TelemetryDecoder, deserialize, is_imu_topic
    from .model.parameters import ConfigError, parse_parameters, resolve

    bag = Bag(path)
    imu = [t for t in bag.topics if is_imu_topic(t)]
    raws: dict[str, list[bytes]] = {SLIPPERS: [], ODOM: [], ACCEL: [], **{t: [] for t in imu}}
    configs = []
    for topic, stamp, raw in bag.messages([SLIPPERS, ODOM, ACCEL, CONFIG, *imu]):
        if topic == CONFIG:
            try:
                configs.append((stamp, resolve(parse_parameters(deserialize(raw, CONFIG).data, 'sled_params'))))
            except ConfigError:
                pass
        else:
            raws[topic].append(raw)
    if not raws[SLIPPERS]:
        raise BagError(f'{bag.path}: no /sled/slippers messages: not a sled_ros run')
    decoder = TelemetryDecoder()
    slippers = decoder.decode(SLIPPERS, raws[SLIPPERS])
    order = np.argsort(slippers['stamp'], kind='stable')
    stamps = slippers['stamp'][order]
    tel = {key: value[order] for key, value in slippers.items() if key != 'stamp'}
    for topic in (ODOM, ACCEL):
        if raws[topic]:
            fields = decoder.decode(topic, raws[topic])
            index = np.searchsorted(fields['stamp'], stamps)
            index = np.clip(index, 0, len(fields['stamp']) - 1)
            matched = fields['stamp'][index] == stamps
            for key, value in fields.items():
                if key != 'stamp':
                    tel[key] = np.where(matched, value[index], np.nan)
    tel['t'] = stamps / 1e9
    joints = decoder.joints or []
    model = 'both' if 'front_vertical' in joints and 'front_beam' in joints else \
        'vertical' if 'front_vertical' in joints else 'lateral'
    for key in ('y', 'y_rate', 'psi', 'psi_rate', 'y_accel', 'psi_accel') if model == 'vertical' else ():
        tel.pop(key, None)
    for key in ('z', 'z_rate', 'theta', 'theta_rate', 'z_accel', 'theta_accel') if model == 'lateral' else ():
        tel.pop(key, None)
    stations = {topic[len(IMU_PREFIX):]: _station_series(raws[topic], topic[len(IMU_PREFIX):]) for topic in imu}
    return RecordedRun(bag.path, tel, configs, model, sample_rate(tel['t']), bag.complete, stations)
