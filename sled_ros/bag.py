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
import shutil
import sqlite3
import struct
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator, Sequence

import lz4.frame
import numpy as np
import yaml
import zstandard
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer

from .messages import TOPIC_TYPES, TYPESTORE
from .qos import TOPIC_QOS, TopicQos

STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
FLUSH_INTERVAL_S = 0.5  # at most this much is lost when the writer is killed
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
    """

    def __init__(self, path: str | Path, storage: str = 'mcap', flush_interval_s: float = FLUSH_INTERVAL_S):
        if storage not in STORAGES:
            raise BagError(f'storage must be one of {", ".join(STORAGES)}, not {storage!r}')
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f'{self.path}: exists already; a bag is never overwritten')
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.storage = storage
        self.flush_interval_s = flush_interval_s
        self._writer = Writer(self.path, version=9, storage_plugin=STORAGES[storage])
        try:
            self._writer.open()
        except OSError as exc:
            raise BagError(f'{self.path}: cannot create: {exc.strerror or exc}') from None
        self._connections = {}
        self._last_flush = time.monotonic()
        self.count = 0
        self.closed = False

    def add_topic(self, topic: str, msgtype: str | None = None, qos: TopicQos | None = None):
        """Register a topic (its type and offered QoS go into the bag's metadata)."""
        if topic not in self._connections:
            msgtype = msgtype or TOPIC_TYPES[topic]
            qos = qos or TOPIC_QOS.get(topic, TopicQos(reliable=True, depth=10))
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=TYPESTORE, offered_qos_profiles=rosbag_qos(qos))
        return self._connections[topic]

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        connection = self._connections.get(topic) or self.add_topic(topic)
        self._writer.write(connection, int(timestamp_ns), data)
        self.count += 1
        if time.monotonic() - self._last_flush >= self.flush_interval_s:
            self.flush()

    def write_many(self, topic: str, timestamps_ns: Sequence[int], messages: np.ndarray) -> None:
        """Messages as rows of a uint8 array (TelemetryEncoder output)."""
        connection = self._connections.get(topic) or self.add_topic(topic)
        write = self._writer.write
        for stamp, row in zip(np.asarray(timestamps_ns).tolist(), messages):
            write(connection, stamp, row.tobytes())
        self.count += len(messages)
        if time.monotonic() - self._last_flush >= self.flush_interval_s:
            self.flush()

    def flush(self) -> None:
        """Hand every message written so far to the operating system."""
        storage = self._writer.storage
        if storage is None:
            return
        if self.storage == 'mcap':
            if storage.chunk.bio.tell():
                storage.close_chunk()
            storage.bio.flush()
        else:
            storage.conn.commit()
        self._last_flush = time.monotonic()

    def maybe_flush(self) -> None:
        """Flush if the last flush is older than the interval (call it from a timer)."""
        if not self.closed and time.monotonic() - self._last_flush >= self.flush_interval_s:
            self.flush()

    def close(self) -> None:
        """Write the rest and the metadata: the bag is complete."""
        if not self.closed:
            self.closed = True
            self._writer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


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
            self.files = sorted(self.path.glob('*.mcap')) + sorted(self.path.glob('*.db3'))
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
