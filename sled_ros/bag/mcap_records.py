"""MCAP records (https://mcap.dev/spec) read with struct and numpy: a chunk decompressed and
checked against its CRC, the messages cut out of it through its message indexes, the records
of a file walked one by one, the summary section. What `Bag` reads an mcap file with."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

from .errors import BagError

MAGIC = b'\x89MCAP0\r\n'
OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS = (
    2, 3, 4, 5, 6, 7, 8, 11)
RECORD = struct.Struct('<BQ')  # opcode, content length
HEAD = struct.Struct('<BQHIQ')  # a message record's opcode, length, channel id, sequence, log time
MESSAGE_DATA = 22  # where a message's data starts in its content (after the publish time)
U16, U32, U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')


def wanted_indexes(indexes: list, channels: dict, wanted) -> list:
    """(channel, its (log time, offset) pairs) of each wanted channel in a chunk's message indexes."""
    picked = []
    for index in indexes:
        channel, = U16.unpack_from(index, 0)
        count = U32.unpack_from(index, 2)[0] // 16
        if count and (wanted is None or channels[channel] in wanted):
            picked.append((channel, np.frombuffer(index, dtype='<u8', count=2 * count, offset=6).reshape(-1, 2)))
    return picked


def indexed_blocks(file: Path, chunk: bytes, indexes: list, channels: dict, wanted):
    """(topic, log times, messages) of each wanted channel of a chunk, through its message
    indexes: the messages an (n, size) uint8 array if they have one size, else bytes."""
    picked = wanted_indexes(indexes, channels, wanted)
    if not picked:
        return
    raw = np.frombuffer(chunk_records(file, chunk), dtype=np.uint8)
    for channel, entries in picked:
        entries = entries[np.argsort(entries[:, 1], kind='stable')]
        offsets = entries[:, 1].astype(np.int64)
        lengths = record_lengths(raw, offsets)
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


def indexed(file: Path, chunk: bytes, indexes: list, channels: dict, wanted, with_data: bool):
    """A chunk's wanted messages, in the chunk's order, through its message indexes."""
    picked = wanted_indexes(indexes, channels, wanted)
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
    buf = chunk_records(file, chunk)
    raw = np.frombuffer(buf, dtype=np.uint8)
    lengths = record_lengths(raw, offsets)
    starts = (offsets + RECORD.size + MESSAGE_DATA).tolist()
    ends = (offsets + RECORD.size + lengths).tolist()
    yield from zip(topics, log_times, [buf[b:e] for b, e in zip(starts, ends)])


def records(buf: bytes, channels: dict, schemas: dict, seen: dict, wanted, with_data: bool):
    """(topic, log time, data or None) of the messages among the records in `buf`, noting
    schemas and channels on the way (each topic's type and offered QoS in `seen`)."""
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
            note_channel(buf, body, channels, schemas, seen)
        elif op == OP_SCHEMA:
            note_schema(buf, body, schemas)


def note_channel(buf: bytes, at: int, channels: dict, schemas: dict, seen: dict) -> None:
    """Note a Channel record: its id's topic in `channels`, the topic's type and offered QoS in `seen`."""
    channel, schema_id = struct.unpack_from('<HH', buf, at)
    topic, at = string(buf, at + 4)
    _, at = string(buf, at)  # message encoding
    size, = U32.unpack_from(buf, at)
    metadata, at, end = {}, at + 4, at + 4 + size
    while at < end:
        key, at = string(buf, at)
        metadata[key], at = string(buf, at)
    channels[channel] = topic
    seen[topic] = (schemas.get(schema_id, ''), metadata.get('offered_qos_profiles', ''))


def chunk_records(file: Path, content: bytes) -> bytes:
    """A chunk's records, decompressed, checked against the chunk's CRC where it has one
    (BagError: a damaged file, not data)."""
    compression, at = string(content, 28)  # after start and end time, uncompressed size and crc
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


def read_summary(file: Path, seen: dict) -> tuple[dict[int, str], dict[int, int], int, int, list] | None:
    """The summary section of a complete mcap file (Bag._file_summary says what it holds); None
    without one. The topics' types and offered QoS go in `seen`."""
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
            note_schema(buf, body, schemas)
        elif op == OP_CHANNEL:
            note_channel(buf, body, channels, schemas, seen)
        elif op == OP_STATISTICS:
            statistics = body
        elif op == OP_CHUNK_INDEX:
            first, _, at = struct.unpack_from('<QQQ', buf, body)
            chunks.append((at, first))
    if statistics is None:
        return None
    start, end = struct.unpack_from('<QQ', buf, statistics + 26)  # after the counts of everything
    size, = U32.unpack_from(buf, statistics + 42)
    perchannel = dict(struct.unpack_from('<HQ', buf, at) for at in range(statistics + 46, statistics + 46 + size, 10))
    return channels, perchannel, start, end, sorted(chunks)


def record_lengths(raw: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """The content length of the record at each offset of a chunk's records (its uint64 after
    the opcode)."""
    return raw[offsets[:, None] + 1 + np.arange(8)].copy().view('<u8').ravel().astype(np.int64)


def note_schema(buf: bytes, at: int, schemas: dict) -> None:
    """Note a Schema record's id and name (its encoding and data are not needed)."""
    schema_id, = U16.unpack_from(buf, at)
    schemas[schema_id], _ = string(buf, at + 2)


def string(buf: bytes, at: int) -> tuple[str, int]:
    """An MCAP string (uint32 length, UTF-8) at `at`, and where it ends."""
    size, = U32.unpack_from(buf, at)
    return buf[at + 4:at + 4 + size].decode(), at + 4 + size
