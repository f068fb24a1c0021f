"""Reading rosbag2 bags, complete or cut short by a crash: `Bag`, on the `mcap` library's stream
reader (which reads a killed file as far as it is whole) and on sqlite3.
"""

from __future__ import annotations

import re
import sqlite3
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator

import yaml
from mcap.exceptions import EndOfFile, InvalidMagic, McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader

from ..telemetry.cdr import TYPESTORE
from ..telemetry.qos import TopicQos
from .errors import BagError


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
        self.start_ns = self.end_ns = 0  # the first and the last log time, once scanned
        self.cut_at: str | None = None  # the file that ends inside a record, and where, once read so far

    @property
    def topics(self) -> dict[str, Topic]:
        if self._topics is None:
            counts: dict[str, int] = {}
            first = last = None
            for topic, t, _ in self._scan(None, with_data=False):
                counts[topic] = counts.get(topic, 0) + 1
                first, last = (t, t) if first is None else (min(first, t), max(last, t))
            self.start_ns, self.end_ns = first or 0, last or 0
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
                yield from self._mcap_messages(file, wanted, with_data)

    def _mcap_messages(self, file: Path, wanted, with_data: bool):
        """The messages of an mcap file up to its first incomplete record (a killed writer)."""
        schemas: dict[int, str] = {}
        channels: dict[int, str] = {}
        with file.open('rb') as f:
            records = StreamReader(f, validate_crcs=False).records
            try:
                for record in records:
                    if isinstance(record, Message):
                        topic = channels[record.channel_id]
                        if wanted is None or topic in wanted:
                            yield topic, record.log_time, (record.data if with_data else None)
                    elif isinstance(record, Channel):
                        channels[record.id] = record.topic
                        self._channels[record.topic] = (schemas.get(record.schema_id, ''),
                                                        record.metadata.get('offered_qos_profiles', ''))
                    elif isinstance(record, Schema):
                        schemas[record.id] = record.name
            except InvalidMagic:
                if f.tell() <= 8:
                    raise BagError(f'{file}: not an mcap file') from None
                self.cut_at = f'{file}: no closing record'  # everything before it was read
            except EndOfFile:
                self.cut_at = f'{file}: cut short inside a record at byte {f.tell()}'  # what came before is whole
            except McapError as exc:
                raise BagError(f'{file}: unreadable mcap file: {exc}') from None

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

def _file_order(path: Path):
    """Files of a split bag in the order written: run_0, run_1, ..., run_10, then an open .part_N."""
    match = re.search(r'(\d+)$', path.stem)
    return (path.parent.name.startswith('.part_'), int(match.group(1)) if match else -1, path.name)


def parse_qos(text: str) -> TopicQos | None:
    """The first offered QoS profile recorded in a bag, as a TopicQos (None if unknown)."""
    try:
        profiles = yaml.safe_load(text) if text else None
        first = profiles[0]
        reliable = first['reliability'] in (1, 'reliable')
        transient = first['durability'] in (1, 'transient_local')
        return TopicQos(reliable=reliable, depth=int(first.get('depth', 10)) or 10, transient_local=transient)
    except (yaml.YAMLError, TypeError, KeyError, IndexError, ValueError):
        return None
