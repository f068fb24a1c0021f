"""IRIG 106 Chapter 10 recordings: a packet walker of its own that checks every header and data
checksum and says where a file is cut short, the TMATS setup record, Analog F1 and PCM F1 data,
Time F1 packets for the recording's absolute time (pychapter10 decodes each packet's body); and
the file `sled export` writes, checksummed. No ROS.

    recording = read(path, names=None, pcm=[PcmLayout(...)], skip_bad=False)
    write(path, {name: Series(...)})

A channel's name: its TMATS data source name (R-1\\DSI-n) or its channel id, a PCM measurement
its layout's name.

Chapter 10 as written here: a TMATS setup record (Computer F1) naming each channel (R-1\\TK1-n
its id, R-1\\DSI-n its name, R-1\\CDT-n ANAIN, R-1\\ASR-n its sample rate, R-1\\AMN-n its unit,
R-1\\ASF-n its units per count), then Analog F1 packets of 32-bit signed counts, a packet per
channel and second (and at every gap); the count is the channel's largest |value| / (2^31 - 1),
so a value comes back within half of it (5e-10 of the channel's peak).

Chapter 10 PCM (PCM F1 packets, data type 0x09) is read where a PcmLayout says where each
measurement sits in its minor frame (the import map's `pcm:`, sled_ros.exchange.maps): unpacked
16-bit words, little-endian, an intra-packet header (time stamp and data header) before each
minor frame, the frame as the packet stores it from its sync words on; a measurement's samples
are its words at `word`, `word + every`, ... of each frame, timed by the frame's time stamp
(the later words of a supercommutated one by their place after its first). Packed and
throughput mode and 32-bit alignment are refused; each 16-bit field is read whole (words of
fewer bits, padded, are not unpadded).
"""

from __future__ import annotations

import io
import math
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

from ..model.units import ConfigError
from .series import Recording, Series

CH10_COUNT_BITS = 32
RTC_HZ = 10_000_000  # Chapter 10's relative time counter
RTC_LIMIT_S = 2**48 / RTC_HZ  # its 48 bits: 325 days
SYNC = 0xEB25
HEADER = struct.Struct('<HHIIBBBB6sH')  # sync, channel id, packet and data length, version, sequence, flags, type, rtc, sum
SECONDARY = 12  # a secondary header's bytes (its checksum last)
CHECKSUM_BYTES = (0, 1, 2, 4)  # by the flags' low two bits: none, 8-, 16-, 32-bit
TMATS, PCM, TIME, ANALOG = 0x01, 0x09, 0x11, 0x21
DATA_CHECKSUM = 2  # what `write` puts in every packet: a 16-bit sum of its body
T0_COMMENT = 'sled_ros: t = 0 at'  # TMATS G\\COM: the recording's absolute start, where written


@dataclass(frozen=True)
class PcmWord:
    """A measurement in a PCM minor frame: the value at 1-based word `word` of the frame as
    stored (its sync's first word is 1), and every `every` words after it (supercommutated; 0:
    once a frame); value = offset + scale * count, the count signed (two's complement) or not."""
    word: int
    every: int = 0
    signed: bool = True
    scale: float = 1.0
    offset: float = 0.0
    unit: str | None = None


@dataclass(frozen=True)
class PcmLayout:
    """The minor frames of one Chapter 10 PCM channel: `frame_words` 16-bit words each (the
    sync words included), and the measurements in them by name."""
    channel_id: int
    frame_words: int
    measurements: Mapping[str, PcmWord]


def _tmats(text: str) -> dict[str, str]:
    out = {}
    for item in text.replace('\r', '').replace('\n', '').split(';'):
        if ':' in item:
            key, value = item.split(':', 1)
            out[key.strip()] = value.strip()
    return out


@dataclass(frozen=True)
class Packet:
    """One packet whose checksums hold: where it is, its header's fields, its bytes."""
    index: int  # 1-based, in file order
    offset: int  # its first byte in the file
    channel_id: int
    data_type: int
    rtc: int
    raw: bytes


def packets(path: Path, skip_bad: bool = False) -> tuple[list[Packet], str | None, list[str]]:
    """(the file's packets, where it is cut short or None, the packets left out): each packet's
    header checksum (the 16-bit sum of its first 11 words), its secondary header's and its data
    checksum (over the body after the headers, by the flags' kind) checked. A packet that fails
    one is refused (ConfigError with its place) or, with `skip_bad`, left out and counted (the
    walk resumes at the next sync pattern whose header holds)."""
    data = path.read_bytes()
    if data[:2] != b'\x25\xeb':  # the packet sync pattern, little-endian
        raise ConfigError(f'{path}: not a Chapter 10 file (no packet sync pattern at its start)')
    out, skipped, at, index = [], [], 0, 0
    while at < len(data):
        index += 1
        problem, length = _problem(data, at)
        if problem == 'cut':
            rtc = out[-1].rtc if out else 0
            return out, f'cut short in packet {index} at byte {at} (after {index - 1} whole packets)', skipped
        if problem:
            where = f'{path}: packet {index} at byte {at}'
            if not skip_bad:
                raise ConfigError(f'{where}: {problem}: the file is damaged (--skip-bad-packets leaves such packets out)')
            skipped.append(f'packet {index} at byte {at}: {problem}')
            if length is None:  # a header that cannot be trusted: on to the next sync pattern
                following = data.find(b'\x25\xeb', at + 1)
                at = following if following >= 0 else len(data)
            else:
                at += length
            continue
        sync, channel, length, _, _, _, flags, kind, rtc, _ = HEADER.unpack_from(data, at)
        out.append(Packet(index, at, channel, kind, int.from_bytes(rtc, 'little'), data[at:at + length]))
        at += length
    return out, None, skipped


def _problem(data: bytes, at: int) -> tuple[str | None, int | None]:
    """(what is wrong with the packet at `at` or None, its length where its header holds); 'cut'
    where the file ends inside it."""
    if len(data) - at < HEADER.size:
        return 'cut', None
    sync, _, length, data_length, _, _, flags, _, _, stored = HEADER.unpack_from(data, at)
    if sync != SYNC:
        return f'no sync pattern (0x{sync:04x})', None
    total = int(np.frombuffer(data, '<u2', 11, at).sum()) & 0xFFFF
    if total != stored:
        return f'its header checksum is 0x{stored:04x}, its header sums to 0x{total:04x}', None
    head = HEADER.size + (SECONDARY if flags & 0x80 else 0)
    if length < head + data_length:
        return f'a packet length of {length} bytes, under its headers and data ({head + data_length})', None
    if at + length > len(data):
        return 'cut', None
    if flags & 0x80:
        total = int(np.frombuffer(data, '<u2', 5, at + HEADER.size).sum()) & 0xFFFF
        stored = struct.unpack_from('<H', data, at + HEADER.size + 10)[0]
        if total != stored:
            return f'its secondary header checksum is 0x{stored:04x}, it sums to 0x{total:04x}', length
    size = CHECKSUM_BYTES[flags & 0x3]
    if size:
        body = data[at + head:at + length - size]
        kind = {1: '<u1', 2: '<u2', 4: '<u4'}[size]
        total = int(np.frombuffer(body[:len(body) // size * size], kind).sum(dtype=np.uint64)) & ((1 << 8 * size) - 1)
        stored = int.from_bytes(data[at + length - size:at + length], 'little')
        if total != stored:
            return f'its data checksum is 0x{stored:x}, its data sums to 0x{total:x}', length
    return None, length


def _decoded(packet: Packet):
    """The packet as pychapter10 decodes it (its type's class), from its checked bytes."""
    from chapter10.c10 import TYPES
    from chapter10.packet import Packet as C10Packet
    header = C10Packet.FORMAT.unpack(packet.raw[:HEADER.size])
    return TYPES[packet.data_type](io.BytesIO(packet.raw[HEADER.size:]), **header)


def read(path: Path, names=None, time: str | None = None, pcm=(), skip_bad: bool = False) -> Recording:
    from chapter10 import analog
    walked, cut, skipped = packets(path, skip_bad)
    setup: dict[str, str] = {}
    chunks: dict[int, list] = {}  # analog channel id: (rtc, samples) of its packets
    frames: dict[int, list] = {}  # PCM channel id: its packets' frame bytes
    clock = None  # (rtc, absolute ns) of the first time packet
    for packet in walked:
        if packet.data_type == TMATS and not setup:
            head = HEADER.size + (SECONDARY if packet.raw[14] & 0x80 else 0)
            length = struct.unpack_from('<I', packet.raw, 8)[0]
            setup = _tmats(packet.raw[head + 4:head + length].decode('ascii', errors='replace'))
        elif packet.data_type == ANALOG:
            decoded = _decoded(packet)
            if not decoded.same or len(decoded.subchannels) != 1:
                raise ConfigError(f'{path}: channel {packet.channel_id}: analog packets of several subchannels are '
                                  'not read (one channel a packet)')
            bits = decoded.subchannels[0]['length'] or 64
            if bits not in (8, 16, 32, 64):
                raise ConfigError(f'{path}: channel {packet.channel_id}: {bits}-bit samples are not read (8 to 64)')
            raw = decoded.data.bytes
            samples = np.frombuffer(raw[:len(raw) // (bits // 8) * (bits // 8)], dtype=f'<i{bits // 8}')
            chunks.setdefault(packet.channel_id, []).append((packet.rtc, samples))
        elif packet.data_type == PCM:
            frames.setdefault(packet.channel_id, []).append(_pcm_body(path, _decoded(packet)))
        elif packet.data_type == TIME and clock is None:
            stamp = _decoded(packet).time  # (UTC, as ranges keep it)
            clock = (packet.rtc, int(np.datetime64(stamp.replace(tzinfo=None), 'ns').astype(np.int64)))
    by_id = {}
    for key, value in setup.items():  # R-1\TK1-n: the channel id of entry n
        if key.startswith('R-1\\TK1-'):
            by_id[int(value)] = key.split('-')[-1]
    out = {}
    first_frames = [int.from_bytes(b[0][1][:8], 'little') for b in frames.values() if b and len(b[0][1]) >= 8]
    rtc0 = min([*(p[0][0] for p in chunks.values()), *first_frames], default=0)  # the recording's time 0
    for channel_id, parts in chunks.items():
        n = by_id.get(channel_id)
        name = setup.get(f'R-1\\DSI-{n}', str(channel_id)) if n else str(channel_id)
        rate = float(setup[f'R-1\\ASR-{n}']) if n and f'R-1\\ASR-{n}' in setup else _rate_of(parts)
        if not rate:
            raise ConfigError(f'{path}: channel {channel_id}: no sample rate (TMATS R-1\\ASR-n, or two packets)')
        scale = float(setup.get(f'R-1\\ASF-{n}', 1.0)) if n else 1.0
        t = np.concatenate([(rtc - rtc0) / RTC_HZ + np.arange(len(s)) / rate for rtc, s in parts])
        values = np.concatenate([s.astype(float) for _, s in parts]) * scale
        series = Series(t, values, setup.get(f'R-1\\AMN-{n}') if n else None, {'channel_id': channel_id})
        out[name] = series
        if name != str(channel_id):
            out.setdefault(str(channel_id), series)  # by its id too
    for layout in pcm:
        if layout.channel_id not in frames:
            raise ConfigError(f'{path}: the map\'s pcm: channel {layout.channel_id}: no PCM packets of that channel id '
                              f'(PCM channels here: {", ".join(map(str, sorted(frames))) or "none"})')
        out.update(_pcm_measurements(path, layout, frames[layout.channel_id], rtc0))
    unmapped = sorted(set(frames) - {layout.channel_id for layout in pcm})
    if names is not None and unmapped and any(n not in out for n in names):
        missing = next(n for n in names if n not in out)
        raise ConfigError(f'{path}: no channel {missing!r}: PCM channel {", ".join(map(str, unmapped))} holds '
                          'measurements only a layout can name (the map\'s pcm:, docs/interface.md)')
    if cut is not None:  # what every channel has, to the earliest end (the cut packet's channel ends there)
        end = min((float(s.t[-1]) for s in out.values() if len(s.t)), default=None)
        if end is not None:
            out = {name: Series(s.t[s.t <= end], s.values[s.t <= end], s.unit, s.properties) for name, s in out.items()}
            cut += f': its samples end at {end:.6f} s'
    start_ns = None if clock is None else clock[1] - (clock[0] - rtc0) * (1_000_000_000 // RTC_HZ)
    if start_ns is None and setup.get('G\\COM', '').startswith(T0_COMMENT):
        start_ns = int(np.datetime64(setup['G\\COM'][len(T0_COMMENT):].strip().rstrip('Z'), 'ns').astype(np.int64))
    return Recording(out, start_ns, cut_short=cut, skipped=skipped)


def _pcm_body(path: Path, packet) -> tuple[bool, bytes]:
    """(whether the packet starts at a minor frame, its minor frames with their headers) of a
    PCM F1 packet in the one mode read here (unpacked, 16-bit aligned, a header per frame, time
    stamps from the relative time counter)."""
    where = f'{path}: PCM channel {packet.channel_id}'
    if packet.throughput or packet.packed or not packet.unpacked:
        raise ConfigError(f'{where}: {"throughput" if packet.throughput else "packed"} mode is not read (unpacked only)')
    if packet.alignment or not packet.iph:
        raise ConfigError(f'{where}: frames without an intra-packet header, or 32-bit aligned, are not read')
    if packet.ipts_source:
        raise ConfigError(f'{where}: time stamps in the secondary header\'s time are not read (the relative time counter '
                          'only)')
    packet.buffer.seek((36 if packet.secondary_header else 24) + 4)
    return bool(packet.minor_frame_indicator), packet.buffer.read(packet.data_length - 4)


def _pcm_measurements(path: Path, layout: PcmLayout, bodies, rtc0: int) -> dict[str, Series]:
    """The measurements of `layout` from its channel's packets: each frame's words, timed by the
    frame's time stamp, as a decommutator tags a minor frame (so the measurements of one frame
    share their stamps), a supercommutated one's later words by their place after its first at
    the frames' median period."""
    n = layout.frame_words
    # a frame's intra-packet header, 16-bit aligned (its time stamp, 8 bytes; its data header, 2), then its words
    record = np.dtype([('ipts', '<u8'), ('ipdh', '<u2'), ('words', '<u2', (n,))])
    chunks = []
    for starts_frame, body in bodies:
        if not starts_frame or len(body) % record.itemsize:
            raise ConfigError(f'{path}: PCM channel {layout.channel_id}: a packet of {len(body)} bytes is not whole '
                              f'minor frames of {n} words (frame_words in the map\'s pcm:)')
        chunks.append(np.frombuffer(body, dtype=record))
    table = np.concatenate(chunks)  # (a layout's channel has a packet: _read_ch10 checks)
    if len(table) < 2:
        raise ConfigError(f'{path}: PCM channel {layout.channel_id}: {len(table)} minor frame: too few to time')
    frame_t = (table['ipts'].astype(np.int64) - rtc0) / RTC_HZ
    period = float(np.median(np.diff(frame_t)))
    out = {}
    for name, m in layout.measurements.items():
        at = np.arange(m.word - 1, n, m.every) if m.every else np.array([m.word - 1])
        counts = table['words'][:, at]
        counts = counts.view(np.int16) if m.signed else counts
        t = (frame_t[:, None] + (at - at[0])[None, :] * (period / n)).ravel()
        out[name] = Series(t, m.offset + m.scale * counts.astype(float).ravel(), m.unit,
                           {'channel_id': layout.channel_id, 'word': m.word})
    return out


def _rate_of(chunks) -> float | None:
    """Samples per second from consecutive packets of a channel: a packet's samples over the
    time to the next."""
    for (rtc, samples), (later, _) in zip(chunks, chunks[1:]):
        if later > rtc and len(samples):
            return len(samples) * RTC_HZ / (later - rtc)
    return None


def write(path: Path, channels: Mapping[str, Series], start_time: str | None = None) -> None:
    """The TMATS setup record, then each channel's Analog F1 packets (32-bit counts), a packet a
    channel and second of samples, split at every gap (a packet's samples are evenly spaced;
    its time, the 10-MHz relative time counter: 100 ns), in time order; every packet with a 16-bit data
    checksum. No time packet: the recording's absolute start goes in the TMATS comment where
    known (never a made-up time)."""
    from chapter10 import analog, computer
    for name, series in channels.items():
        _check_ch10(path, name, series)
    entries, body = [], []
    for n, (name, series) in enumerate(channels.items(), 1):
        step = _median_step(series.t)
        rate = round(1.0 / step, 6) or 1.0 / step  # (whole microhertz: 200, not 200.00000000000426)
        peak = float(np.max(np.abs(series.values))) if len(series.values) else 0.0
        lsb = peak / (2**(CH10_COUNT_BITS - 1) - 1) if peak > 0 else 1.0
        entries += [f'R-1\\TK1-{n}:{n};', f'R-1\\DSI-{n}:{name};', f'R-1\\CDT-{n}:ANAIN;',
                    f'R-1\\ASR-{n}:{rate!r};', f'R-1\\AMN-{n}:{series.unit or ""};', f'R-1\\ASF-{n}:{lsb!r};']
        counts = np.rint(series.values / lsb).astype('<i4')
        for k, (start, stop) in enumerate(_even_runs(series.t, step, int(math.ceil(1.0 / step)))):
            packet = analog.AnalogF1(channel_id=n, data_type=0x21, rtc=int(round(series.t[start] * RTC_HZ)),
                                     length=CH10_COUNT_BITS, mode=0, subchannel=0, subchannel_count=1, same=1,
                                     factor=0, sequence_number=k % 256, data_version=6,
                                     data_checksum=DATA_CHECKSUM)
            packet.append(analog.AnalogF1.Message(counts[start:stop].tobytes(), parent=packet))
            body.append((packet.rtc, n, bytes(packet)))
    comment = [f'G\\COM:{T0_COMMENT} {start_time};'] if start_time else []
    text = '\r\n'.join(['G\\PN:sled_ros export;', 'G\\106:17;', *comment, f'R-1\\N:{len(channels)};', *entries]) + '\r\n'
    setup = computer.ComputerF1(channel_id=0, data_type=0x01, rtc=0, version=12, sequence_number=0, data_version=6,
                                data=text.encode('ascii'), data_checksum=DATA_CHECKSUM)
    with path.open('wb') as handle:
        handle.write(bytes(setup))
        for _, _, raw in sorted(body):  # in time, as a recorder writes them: a cut loses the same of every channel
            handle.write(raw)


def _check_ch10(path: Path, name: str, series: Series) -> None:
    """ConfigError for what Chapter 10's analog packets cannot carry: a NaN or an inf (integer
    counts), a time before 0 or past the 48-bit relative time counter, samples at one time."""
    bad = ~np.isfinite(series.values)
    if bad.any():
        raise ConfigError(f'{path}: channel {name}: {int(bad.sum())} of {len(bad)} samples are NaN or inf (the first at '
                          f'{series.t[np.argmax(bad)]:.6f} s): Chapter 10\'s integer counts cannot carry them (.csv, '
                          '.h5 and .tdms keep them)')
    if len(series.t) and not (0 <= series.t[0] and series.t[-1] < RTC_LIMIT_S):
        raise ConfigError(f'{path}: channel {name}: times from {series.t[0]:.6g} to {series.t[-1]:.6g} s: Chapter 10\'s '
                          f'relative time counter holds 0 to {RTC_LIMIT_S:.6g} s')
    if len(series.t) > 1 and not _median_step(series.t) > 0:
        raise ConfigError(f'{path}: channel {name}: most of its samples share a time: no sample rate to write')


def _median_step(t: np.ndarray) -> float:
    return float(np.median(np.diff(t))) if len(t) > 1 else 1.0


def _even_runs(t: np.ndarray, step: float, most: int):
    """(start, stop) of runs of samples `step` apart (to 1 % of it), at most `most` long."""
    breaks = np.nonzero(np.abs(np.diff(t) - step) > 0.01 * step)[0] + 1
    edges = [0, *breaks.tolist(), len(t)]
    for a, b in zip(edges[:-1], edges[1:]):
        for start in range(a, b, most):
            yield start, min(start + most, b)


