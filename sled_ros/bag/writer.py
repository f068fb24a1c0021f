"""Writing rosbag2 bags: `BagWriter`, the split/merge of multi-file bags, QoS metadata.

Writing goes through rosbags' Writer (mcap by default, sqlite3 on request) with the project's
fast storages (`fast_storage.py`). `flush()` hands everything written so far to the operating
system, and the writer calls it at least every `flush_interval_s`, so a killed recording
lacks only its last fraction of a second and its metadata.yaml (`repair.py` restores those).
"""

from __future__ import annotations

import sqlite3
import time
from pathlib import Path
from typing import Sequence

import numpy as np
import yaml
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, WriterError
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

from ..telemetry.typestore import for_type
from ..telemetry.qos import TOPIC_QOS, TopicQos
from ..telemetry.topics import TOPIC_TYPES
from .errors import BagError
from .fast_storage import FastWriter
from .paths import check_bag_path
from .reader import SAFE_LOADER

STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
SAFE_DUMPER = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)  # libyaml's: 6x faster, the same text
FLUSH_INTERVAL_S = 0.5  # at most this much is lost when the writer is killed
HELD_MESSAGES = 2000  # messages written one by one, held to go to the storage as a block a topic
_INFINITE = QosTime(2147483647, 4294967295)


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

    Messages written one at a time (a recorder's) are held, up to HELD_MESSAGES, and go to the
    storage as one block a topic (write_many's path: a fraction of the cost a message), at the
    latest with the next flush; a file is then grouped by topic within each block, as `sled
    run`'s are, and every reader orders by log time.
    """

    def __init__(self, path: str | Path, storage: str = 'mcap', flush_interval_s: float = FLUSH_INTERVAL_S,
                 split_duration_s: float = 0.0, split_size_bytes: int = 0, compress: bool = False):
        if storage not in STORAGES:
            raise BagError(f'storage must be one of {", ".join(STORAGES)}, not {storage!r}')
        self.path = Path(path)
        check_bag_path(self.path, storage)  # (exists() itself fails on a name too long)
        if self.path.exists() or self.path.is_symlink():  # a dangling link too: it names something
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
        self.custom_data: dict[str, str] = {}  # the metadata's custom_data, written at close
        self.count = 0
        self.bytes = 0
        self.closed = False
        self._held: dict[str, tuple[list[int], list[bytes]]] = {}  # topic -> (log times, messages) not written yet
        self._held_count = 0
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
        self._writer = FastWriter(self._part_dir(index), version=9, storage_plugin=STORAGES[self.storage])
        if self.compress:
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        try:
            self._writer.open()
        except (OSError, WriterError) as exc:
            raise BagError(f'{self.path}: cannot create: {getattr(exc, "strerror", None) or exc}') from None
        self._connections = {}
        for topic, (msgtype, qos) in self._topics.items():
            self._connect(topic, msgtype, qos)
        self._part_start: int | None = None
        self._part_bytes = 0
        self._last_flush = time.monotonic()

    def _connect(self, topic: str, msgtype: str, qos: TopicQos):
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=for_type(msgtype), offered_qos_profiles=rosbag_qos(qos))
        return self._connections[topic]

    def add_topic(self, topic: str, msgtype: str | None = None, qos: TopicQos | None = None):
        """Register a topic (its type and offered QoS go into the bag's metadata)."""
        if topic not in self._topics:
            self._write_held()  # (a new topic's records follow what was written before it)
            self._topics[topic] = (msgtype or TOPIC_TYPES[topic],
                                   qos or TOPIC_QOS.get(topic, TopicQos(reliable=True, depth=10)))
            self._connect(topic, *self._topics[topic])
        return self._connections[topic]

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        timestamp_ns = int(timestamp_ns)
        if not 0 <= timestamp_ns < 2**63:
            raise BagError(f'{self.path}: {topic}: a stamp of {timestamp_ns} ns: a bag\'s log times are 0 to 2^63 ns')
        if topic not in self._connections:
            self.add_topic(topic)
        if self.splitting:  # a split may fall at any message: each written at once
            self._maybe_split(timestamp_ns)
            self._write_one(topic, timestamp_ns, data)
        else:
            held = self._held.get(topic)
            if held is not None and (len(data) != len(held[1][0]) or timestamp_ns < held[0][-1]):
                self._write_held(topic)  # a block is of one size, oldest first
                held = None
            if held is None:
                held = self._held[topic] = ([], [])
            held[0].append(timestamp_ns)
            held[1].append(data)
            self._held_count += 1
            if self._held_count >= HELD_MESSAGES:
                self._write_held()
        self.count += 1
        self.bytes += len(data)
        self._part_bytes += len(data)
        if time.monotonic() - self._last_flush >= self.flush_interval_s:
            self.flush()

    def _write_one(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        try:
            self._writer.write(self._connections[topic], timestamp_ns, data)
        except OSError as exc:
            raise BagError(f'{self.path}: cannot write: {exc.strerror or exc}') from None

    def _write_held(self, topic: str | None = None) -> None:
        """The held messages (of `topic`, else all) to the storage: a block a topic."""
        for name in [topic] if topic is not None else list(self._held):
            stamps, messages = self._held.pop(name, ((), ()))
            self._held_count -= len(stamps)
            if len(stamps) == 1 or (stamps and not len(messages[0])):
                for stamp, data in zip(stamps, messages):
                    self._write_one(name, stamp, data)
            elif stamps:
                rows = np.frombuffer(b''.join(messages), dtype=np.uint8).reshape(len(stamps), -1)
                try:
                    self._writer.write_block(self._connections[name], np.array(stamps, dtype=np.int64), rows)
                except OSError as exc:
                    raise BagError(f'{self.path}: cannot write: {exc.strerror or exc}') from None

    def write_many(self, topic: str, timestamps_ns: Sequence[int], messages: np.ndarray) -> None:
        """Messages as rows of a uint8 array (TelemetryEncoder output), oldest first."""
        self._write_held()  # (what was written one by one before goes first)
        stamps = np.asarray(timestamps_ns, dtype=np.int64)
        if self.splitting:  # a split may fall inside the block: message by message
            for stamp, row in zip(stamps.tolist(), messages):
                self.write(topic, stamp, row.tobytes())
            return
        if not len(stamps):
            return
        if stamps.min() < 0:
            raise BagError(f'{self.path}: {topic}: a stamp of {stamps.min()} ns: a bag\'s log times are 0 to 2^63 ns')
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
        self._write_held()
        try:
            self._writer.flush()
        except (OSError, sqlite3.Error) as exc:
            raise BagError(f'{self.path}: cannot write: {getattr(exc, "strerror", None) or exc}') from None
        self._last_flush = time.monotonic()

    def maybe_flush(self) -> None:
        """Flush if the last flush is older than the interval (call it from a timer)."""
        if not self.closed and time.monotonic() - self._last_flush >= self.flush_interval_s:
            self.flush()

    def set_custom_data(self, key: str, value: str) -> None:
        """A key of the bag's custom_data (rosbag2 metadata): strings, written when it closes."""
        self.custom_data[key] = str(value)

    def _close_part(self) -> None:
        self._write_held()
        for key, value in self.custom_data.items():
            self._writer.set_custom_data(key, value)
        try:
            self._writer.close()
        except (OSError, sqlite3.Error) as exc:
            raise BagError(f'{self.path}: cannot close: {getattr(exc, "strerror", None) or exc}') from None
        if not self.splitting:
            return
        folder = self._part_dir(len(self._parts))
        info = yaml.load((folder / 'metadata.yaml').read_text(), Loader=SAFE_LOADER)['rosbag2_bagfile_information']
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
            merged = {**_merge_metadata(self._parts), 'custom_data': self.custom_data or None}
            (self.path / 'metadata.yaml').write_text(yaml.dump({'rosbag2_bagfile_information': merged},
                                                               Dumper=SAFE_DUMPER, sort_keys=False))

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


def add_custom_data(path: str | Path, items: dict[str, str]) -> None:
    """Add keys to the custom_data of a complete bag's metadata.yaml (written whole beside it,
    then moved over it: a crash leaves the old one)."""
    meta = Path(path) / 'metadata.yaml'
    try:
        doc = yaml.load(meta.read_text(), Loader=SAFE_LOADER)
        info = doc['rosbag2_bagfile_information']
        info['custom_data'] = {**(info.get('custom_data') or {}), **{k: str(v) for k, v in items.items()}}
        part = meta.with_name('.metadata.yaml.part')
        part.write_text(yaml.dump(doc, Dumper=SAFE_DUMPER, sort_keys=False))
        part.replace(meta)
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise BagError(f'{path}: cannot add to its metadata: {getattr(exc, "strerror", None) or exc}') from None
