"""The part of the bag code that relies on rosbags' internals, alone: a rosbags upgrade breaks
this file and `test/test_bag_storage.py` says so.

rosbags' mcap and sqlite3 storages, each with two additions: `write_block`, a block of
equal-sized messages of one topic written as numpy rows (byte for byte what rosbags' `write`
writes message by message, at a fraction of the cost), and `flush`, which hands everything
written so far to the operating system (mcap: the pending chunk is closed; sqlite3: committed).
Both storages and the Writer say `ros_distro: kilted` where rosbag2's tools read it.
The names of rosbags' internals used here: McapWriter.chunk (PendingChunk: bio, msgs,
message_start_time, message_end_time), McapWriter.bio, .chunks, .compressor, .compression,
.channel_stats, .message_start_time, .message_end_time, .close_chunk; Sqlite3Writer.cursor,
.conn; Writer.STORAGE_PLUGINS, .storage, .connections, .counts, .min_timestamp,
.max_timestamp, .compression_mode, .metapath.
"""

from __future__ import annotations

import io
import zlib
from collections import defaultdict

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.enums import CompressionMode
from rosbags.rosbag2.storage_mcap import (McapWriter, PendingChunk, write_record, write_string, write_uint16,
                                          write_uint32, write_uint64)
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer

ROS_DISTRO = 'kilted'  # what the bag says it was recorded with (rosbags writes its own name)
MCAP_CHUNK_BYTES = 2**20  # rosbags closes a chunk once it holds more than this


def _as_kilted(metadata: str) -> str:
    return metadata.replace('ros_distro: rosbags', f'ros_distro: {ROS_DISTRO}')


def _mcap_message_records(size: int) -> np.dtype:
    """An MCAP Message record (opcode 0x05) with `size` bytes of data, as one packed row."""
    return np.dtype([('opcode', 'u1'), ('length', '<u8'), ('channel', '<u2'), ('sequence', '<u4'),
                     ('log_time', '<u8'), ('publish_time', '<u8'), ('data', 'u1', (size,))])


class McapStorage(McapWriter):
    """rosbags' mcap storage, with `write_block`: a block of equal-sized messages of one topic
    written as numpy rows, byte for byte what `write` would write message by message, at
    a fraction of the cost (docs/performance.md)."""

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
        records = chunk.bio.getvalue()
        write_uint32(rec, zlib.crc32(records))  # the records' CRC: a reader tells damage from data
        compressed = self.compressor(records)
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

    def flush(self) -> None:
        if self.chunk.bio.tell():
            self.close_chunk()
        self.bio.flush()

    def close(self, version: int, metadata: str) -> None:
        super().close(version, _as_kilted(metadata))  # the metadata record inside the file


class Sqlite3Storage(Sqlite3Writer):
    def write_block(self, connection, stamps: np.ndarray, messages: np.ndarray) -> None:
        self.cursor.executemany('INSERT INTO messages (topic_id, timestamp, data) VALUES(?, ?, ?)',
                                zip([connection.id] * len(stamps), stamps.tolist(), map(np.ndarray.tobytes, messages)))

    def flush(self) -> None:
        self.conn.commit()

    def close(self, version: int, metadata: str) -> None:
        self.cursor.execute('UPDATE schema SET ros_distro = ?', (ROS_DISTRO,))
        super().close(version, _as_kilted(metadata))


class FastWriter(Writer):
    """rosbags' Writer, with ros_distro `kilted` in metadata.yaml and in the storage file,
    where rosbag2's own tools (`ros2 bag info`) read it."""
    STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: McapStorage,
                       StoragePlugin.SQLITE3: Sqlite3Storage}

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

    def flush(self) -> None:
        """Hand every message written so far to the operating system (no-op before open)."""
        if self.storage is not None:
            self.storage.flush()

    def close(self) -> None:
        super().close()
        self.metapath.write_text(_as_kilted(self.metapath.read_text()))
