"""Recordings in the formats test ranges use, read and written as named channels of timed samples:
CSV, HDF5 (h5py), NI TDMS (npTDMS), IRIG 106 Chapter 10 (pychapter10); no ROS.

    channels = read(path, names, time='t')          # {name: Series(t [s], values, unit)}
    write(path, {name: Series(...)})                 # the format from the suffix

A channel's name: CSV its column; HDF5 its dataset's path; TDMS `group/channel`; Chapter 10 its
TMATS data source name (R-1\\DSI-n) or its channel id, a PCM measurement its layout's name.
Each reader takes the time base the format carries: HDF5 a `t` dataset in the channel's group
(or the `time` given, or the `wf_start_offset` and `wf_increment` attributes), TDMS the
waveform properties (or a `t` channel of the group), Chapter 10 each packet's relative time
counter and the channel's sample rate (TMATS R-1\\ASR-n, else from the packets). No sample is
invented: an empty CSV cell is a sample that is not there.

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

import csv
import errno
import math
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np

from ..model.units import ConfigError
from . import FORMAT_NAMES

FORMATS = {'.csv': 'csv', '.h5': 'hdf5', '.hdf5': 'hdf5', '.tdms': 'tdms', '.ch10': 'ch10', '.c10': 'ch10'}  # (FORMAT_NAMES)
MAX_RECORDING_BYTES = 4 * 2**30  # a sled run at 20 kHz on 24 channels is about 0.5 GB as float64
TIME_NAMES = ('t', 'time', 'Time', 'TIME')  # a time channel found without being named
MAX_TIME_S = 2**31 - 1  # a ROS stamp (builtin_interfaces/Time: int32 seconds) holds 68 years
MAX_COLUMNS = 4096  # a CSV header of more is not a recording's (and would take minutes to refuse)
CH10_COUNT_BITS = 32
RTC_HZ = 10_000_000  # Chapter 10's relative time counter
RTC_LIMIT_S = 2**48 / RTC_HZ  # its 48 bits: 325 days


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


@dataclass
class Series:
    """One channel of a recording: its samples' times [s] and values, in its unit."""
    t: np.ndarray
    values: np.ndarray
    unit: str | None = None
    properties: dict = field(default_factory=dict)


def format_of(path: str | Path, given: str | None = None) -> str:
    if given:
        if given not in FORMAT_NAMES:
            raise ConfigError(f'--format {given}: one of {", ".join(FORMAT_NAMES)}')
        return given
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise ConfigError(f'{path}: cannot tell the format from {suffix or "no suffix"!r} ({", ".join(FORMATS)}; or '
                          '--format)')
    return FORMATS[suffix]


def check_file(path: str | Path) -> Path:
    """A recording to read: a regular file of at most MAX_RECORDING_BYTES, not empty."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(f'{path}: no such file')
    if not path.is_file():
        raise ConfigError(f'{path}: not a regular file')
    size = path.stat().st_size
    if size == 0:
        raise ConfigError(f'{path}: empty')
    if size > MAX_RECORDING_BYTES:
        raise ConfigError(f'{path}: {size / 2**30:.1f} GB: larger than a recording sled import reads '
                          f'({MAX_RECORDING_BYTES // 2**30} GB)')
    return path


def read(path: str | Path, names: Iterable[str] | None = None, time: str | None = None,
         fmt: str | None = None, pcm: Iterable[PcmLayout] = ()) -> dict[str, Series]:
    """The channels `names` (default every one) of a recording; ConfigError for a file that is
    not of its format or lacks a channel (naming those it has). `pcm`: where the measurements
    sit in a Chapter 10 file's PCM frames."""
    path = check_file(path)
    kind = format_of(path, fmt)
    names = None if names is None else list(dict.fromkeys(names))
    pcm = list(pcm)
    if pcm and kind != 'ch10':
        raise ConfigError(f'{path}: the map\'s pcm: describes Chapter 10 PCM frames; this is a {kind} file')
    try:
        found = _READERS[kind](path, names, time, pcm) if kind == 'ch10' else _READERS[kind](path, names, time)
    except ConfigError:
        raise
    except Exception as exc:  # noqa: BLE001 - each library's own errors for a file not of its format
        raise ConfigError(f'{path}: not a readable {kind} file ({type(exc).__name__}: {str(exc)[:200]})') from None
    if names is not None:
        missing = [n for n in names if n not in found]
        if missing:
            raise ConfigError(f'{path}: no channel {missing[0]!r} (it has {", ".join(sorted(found)[:12])}'
                              f'{", ..." if len(found) > 12 else ""})')
        found = {n: found[n] for n in names}
    for name, series in found.items():
        _check_time(path, name, series.t)
    return found


def _check_time(path: Path, name: str, t: np.ndarray) -> None:
    if len(t) and not np.all(np.isfinite(t)):
        raise ConfigError(f'{path}: {name}: its time holds a value that is not a number')
    if len(t) and float(np.max(np.abs(t))) > MAX_TIME_S:
        raise ConfigError(f'{path}: {name}: its time reaches {float(np.max(np.abs(t))):.3g} s: more than a ROS stamp '
                          f'holds ({MAX_TIME_S:.4g} s, 68 years): give its time in seconds')
    back = np.nonzero(np.diff(t) <= 0)[0]
    if len(back):
        raise ConfigError(f'{path}: {name}: its time goes back or repeats at sample {back[0] + 1} '
                          f'({t[back[0]]!r} s, then {t[back[0] + 1]!r} s)')


# ---- CSV ---------------------------------------------------------------------------------
def _unit_of_header(text: str) -> tuple[str, str | None]:
    """'nose.ax [m/s^2]' -> ('nose.ax', 'm/s^2')."""
    text = text.strip()
    if text.endswith(']') and ' [' in text:
        name, unit = text[:-1].rsplit(' [', 1)
        return name.strip(), unit
    return text, None


def _number(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def _read_csv(path: Path, names, time) -> dict[str, Series]:
    head, skip = [], 0  # the header and a units row, if any: the first lines that are not comments
    with path.open(encoding='utf-8-sig', errors='replace', newline='') as handle:  # (a BOM is not the header's)
        for line in handle:
            text = line.strip()
            if text and not text.startswith('#'):
                row = next(csv.reader([text]))
                if head and any(_number(cell) for cell in row if cell.strip()):
                    break  # data: no units row
                head.append(row)
                if len(head) == 2:
                    skip += 1
                    break
            skip += 1
    if not head or all(_number(cell) for cell in head[0]):
        raise ConfigError(f'{path}: no header row of channel names')
    if len(head[0]) > MAX_COLUMNS:
        raise ConfigError(f'{path}: a header of {len(head[0])} columns: more than a recording has ({MAX_COLUMNS} at most)')
    columns = [_unit_of_header(cell) for cell in head[0]]
    seen: dict[str, int] = {}
    for i, (name, _) in enumerate(columns):
        if name in seen:
            raise ConfigError(f'{path}: column {name!r} is given twice (columns {seen[name] + 1} and {i + 1})')
        seen[name] = i
    if len(head) > 1:  # a units row
        columns = [(name, unit or (head[1][i].strip() if i < len(head[1]) and head[1][i].strip() else None))
                   for i, (name, unit) in enumerate(columns)]
    width = len(columns)
    table, present = _fast_table(path, skip, width)
    if table is None:  # empty cells, quotes or ragged rows: cell by cell
        body = path.read_text(errors='replace').splitlines()[skip:]
        table, present = _cell_table(path, [line for line in body if line.strip() and not line.lstrip().startswith('#')],
                                     width, [name for name, _ in columns])
    names_only = [name for name, _ in columns]
    time_name = time or next((n for n in TIME_NAMES if n in names_only), None)
    if time_name is None or time_name not in names_only:
        raise ConfigError(f'{path}: no time column ({time or "t or time"}; name it with the map\'s `time:`)')
    k = names_only.index(time_name)
    if not present[:, k].all():
        raise ConfigError(f'{path}: the time column {time_name!r} has an empty cell (row '
                          f'{int(np.argmin(present[:, k])) + 1} of the data)')
    t = table[:, k]
    out = {}
    for c, (name, unit) in enumerate(columns):
        if c != k:
            keep = present[:, c]  # an empty cell: no sample there (a gap), not a NaN
            out[name] = Series(t[keep], table[keep, c], unit)
    return out


def _fast_table(path: Path, skip: int, width: int):
    """(values, present) of the rows after the first `skip` lines, `width` numbers each, no cell
    empty: numpy's C reader over the file; (None, None) for anything else (an empty cell,
    quotes, a ragged row)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')  # (a header without data: said by the caller, in its words)
            table = np.loadtxt(path, delimiter=',', comments='#', skiprows=skip, dtype=float, ndmin=2)
    except ValueError:
        return None, None
    if table.shape[1:] != (width,) or not len(table):
        return None, None
    return table, np.ones(table.shape, dtype=bool)


def _cell_table(path: Path, body: list[str], width: int, names: list[str]):
    table = np.full((len(body), width), np.nan)
    present = np.zeros((len(body), width), dtype=bool)
    for r, row in enumerate(csv.reader(body)):
        for c, cell in enumerate(row[:width]):
            cell = cell.strip()
            if cell:
                try:
                    table[r, c] = float(cell)
                except ValueError:
                    raise ConfigError(f'{path}: row {r + 1} of the data, column {names[c]!r}: {cell[:40]!r} is '
                                      'not a number') from None
                present[r, c] = True
    return table, present


def write_csv(path: Path, channels: Mapping[str, Series]) -> None:
    """One table: a `t [s]` column over every channel's times, each channel `name [unit]`, a cell
    left empty where a channel has no sample; values as Python writes floats (repr: exact)."""
    stamps = np.unique(np.concatenate([s.t for s in channels.values()])) if channels else np.zeros(0)
    columns = []
    for series in channels.values():
        column = np.full(len(stamps), None, dtype=object)
        column[np.searchsorted(stamps, series.t)] = [repr(float(v)) for v in series.values]
        columns.append(column)
    with path.open('w', newline='') as handle:
        handle.write('# sled_ros export: specific force in body axes (REP-103, REP-145); an empty cell: no sample\n')
        out = csv.writer(handle)
        out.writerow(['t [s]', *(f'{name} [{s.unit}]' if s.unit else name for name, s in channels.items())])
        for i, t in enumerate(stamps.tolist()):
            out.writerow([repr(t), *('' if col[i] is None else col[i] for col in columns)])


# ---- HDF5 --------------------------------------------------------------------------------
def _read_hdf5(path: Path, names, time) -> dict[str, Series]:
    import h5py
    out = {}
    with h5py.File(path, 'r') as f:
        datasets = {}
        f.visititems(lambda name, obj: datasets.__setitem__(name, obj) if isinstance(obj, h5py.Dataset) else None)
        wanted = {n: n.lstrip('/') for n in names} if names is not None else {
            n: n for n in datasets if n.rsplit('/', 1)[-1] not in TIME_NAMES and datasets[n].ndim == 1}
        for key, name in wanted.items():
            if name not in datasets:
                continue
            data = datasets[name]
            if data.ndim != 1 or data.dtype.kind not in 'fiu':
                raise ConfigError(f'{path}: {name}: not a one-dimensional numeric dataset')
            values = data[()].astype(float)
            unit = data.attrs.get('unit', data.attrs.get('units'))
            unit = unit.decode() if isinstance(unit, bytes) else unit
            if time:
                t = _hdf5_time(path, datasets, time.lstrip('/'), name)
            elif 'wf_increment' in data.attrs:
                t = float(data.attrs.get('wf_start_offset', 0.0)) + np.arange(len(values)) * float(data.attrs['wf_increment'])
            else:
                group = name.rsplit('/', 1)[0] + '/' if '/' in name else ''
                found = next((group + n for n in TIME_NAMES if group + n in datasets), None)
                if found is None:
                    raise ConfigError(f'{path}: {name}: no time base (a `t` dataset beside it, wf_increment, or '
                                      'the map\'s `time:`)')
                t = _hdf5_time(path, datasets, found, name)
            if len(t) != len(values):
                raise ConfigError(f'{path}: {name}: {len(values)} samples, its time {len(t)}')
            out[key] = Series(t, values, unit)
    return out


def _hdf5_time(path, datasets, name, of):
    if name not in datasets:
        raise ConfigError(f'{path}: no time dataset {name!r} for {of}')
    return datasets[name][()].astype(float)


def write_hdf5(path: Path, groups: Mapping[str, Mapping[str, Series]]) -> None:
    """A group per time base: its `t` [s] and a dataset per channel (attribute `unit`). A write
    that fails (a full disk) is an OSError of the file: HDF5's own report is a page of its
    internals, and its clean-up's, printed as it goes."""
    import contextlib
    import gc
    import io
    code = 0
    with contextlib.redirect_stderr(io.StringIO()):  # (h5py prints its objects' failed clean-up there)
        try:
            _write_hdf5(path, groups)
        except (OSError, RuntimeError) as exc:
            code = errno.ENOSPC if 'errno = 28' in str(exc) else getattr(exc, 'errno', None) or errno.EIO
        finally:
            gc.collect()  # h5py's objects of a failed write end here, their reports unprinted
    if code:
        raise OSError(code, os.strerror(code), str(path))


def _write_hdf5(path: Path, groups: Mapping[str, Mapping[str, Series]]) -> None:
    import h5py
    with h5py.File(path, 'w') as f:
        f.attrs['description'] = 'sled_ros export: specific force in body axes (REP-103, REP-145)'
        for group_name, channels in groups.items():
            group = f.create_group(group_name)
            first = next(iter(channels.values()))
            group.create_dataset('t', data=first.t).attrs['unit'] = 's'
            for name, series in channels.items():
                group.create_dataset(name, data=series.values).attrs['unit'] = series.unit or ''


# ---- TDMS --------------------------------------------------------------------------------
class _Warnings:
    """npTDMS's warnings, kept instead of printed (its console handler's records, while open)."""

    def __init__(self):
        from nptdms.log import log_manager
        self.handler, self.messages = log_manager.console_handler, []

    def filter(self, record) -> bool:
        self.messages.append(record.getMessage())
        return False

    def __enter__(self):
        self.handler.addFilter(self)
        return self

    def __exit__(self, *exc):
        self.handler.removeFilter(self)


def _read_tdms(path: Path, names, time) -> dict[str, Series]:
    with _Warnings() as warned:
        out = _read_tdms_channels(path, names, time)
    if any('less data than expected' in m for m in warned.messages):
        # a file cut in its last segment: its channels are read to the end of the file, each as
        # far as it goes; what every channel of a group has (to the earliest end) is kept, marked
        ends: dict[str, float] = {}
        for name, series in out.items():
            group, end = name.rpartition('/')[0], float(series.t[-1]) if len(series.t) else -math.inf
            ends[group] = min(ends.get(group, end), end)
        for name, series in out.items():
            keep = series.t <= ends[name.rpartition('/')[0]]
            out[name] = Series(series.t[keep], series.values[keep], series.unit, {**series.properties, 'cut_short': True})
    return out


def _read_tdms_channels(path: Path, names, time) -> dict[str, Series]:
    from nptdms import TdmsFile
    out = {}
    with TdmsFile.open(path) as f:
        for group in f.groups():
            channels = {c.name: c for c in group.channels()}
            for channel in channels.values():
                name = f'{group.name}/{channel.name}'
                if (names is not None and name not in names) or (names is None and channel.name in TIME_NAMES):
                    continue
                values = np.asarray(channel[:], dtype=float)
                props = channel.properties
                if time:
                    t_group, _, t_name = time.rpartition('/')
                    source = f[t_group or group.name][t_name]
                    t = np.asarray(source[:], dtype=float)
                elif 'wf_increment' in props:
                    t = float(props.get('wf_start_offset', 0.0)) + np.arange(len(values)) * float(props['wf_increment'])
                else:
                    found = next((channels[n] for n in TIME_NAMES if n in channels), None)
                    if found is None:
                        raise ConfigError(f'{path}: {name}: no time base (wf_increment, a `t` channel of its group, '
                                          'or the map\'s `time:`)')
                    t = np.asarray(found[:], dtype=float)
                if len(t) != len(values):
                    raise ConfigError(f'{path}: {name}: {len(values)} samples, its time {len(t)}')
                out[name] = Series(t, values, props.get('unit_string'))
    return out


def write_tdms(path: Path, groups: Mapping[str, Mapping[str, Series]]) -> None:
    """A group per time base; each channel with `unit_string` and, when its samples are evenly
    spaced, the waveform properties (`wf_start_time`, `wf_start_offset`, `wf_increment`), else
    a `t` channel [s] beside it."""
    from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter
    objects = [RootObject(properties={'description': 'sled_ros export: specific force in body axes (REP-103, '
                                                     'REP-145)'})]
    for group_name, channels in groups.items():
        objects.append(GroupObject(group_name))
        t = next(iter(channels.values())).t
        step = even_step(t)
        if step is None:
            objects.append(ChannelObject(group_name, 't', t, properties={'unit_string': 's'}))
        for name, series in channels.items():
            props = {'unit_string': series.unit or ''}
            if step is not None:
                props.update(wf_start_time=np.datetime64(0, 's'), wf_start_offset=float(t[0]), wf_increment=step)
            objects.append(ChannelObject(group_name, name, series.values, properties=props))
    with TdmsWriter(path) as writer:
        writer.write_segment(objects)


def even_step(t: np.ndarray) -> float | None:
    """The step [s] of times evenly spaced to the nanosecond (t0 + k step), else None."""
    if len(t) < 2:
        return None
    step = (t[-1] - t[0]) / (len(t) - 1)
    rebuilt = t[0] + np.arange(len(t)) * step
    return float(step) if np.all(np.abs(rebuilt - t) < 0.25e-9) else None


# ---- IRIG 106 Chapter 10 -----------------------------------------------------------------------
def _tmats(text: str) -> dict[str, str]:
    out = {}
    for item in text.replace('\r', '').replace('\n', '').split(';'):
        if ':' in item:
            key, value = item.split(':', 1)
            out[key.strip()] = value.strip()
    return out


def _read_ch10(path: Path, names, time, pcm=()) -> dict[str, Series]:
    from chapter10 import C10, analog, computer
    from chapter10.pcm import PCMF1
    setup: dict[str, str] = {}
    packets: dict[int, list] = {}
    counts: dict[int, int] = {}
    frames: dict[int, list] = {}  # PCM channel id: its packets' frame bytes
    with path.open('rb') as handle:
        if handle.read(2) != b'\x25\xeb':  # the packet sync pattern, little-endian
            raise ConfigError(f'{path}: not a Chapter 10 file (no packet sync pattern at its start)')
    for packet in C10(str(path)):
        if isinstance(packet, computer.ComputerF1) and not setup:
            setup = _tmats(packet.data.decode('ascii', errors='replace') if isinstance(packet.data, bytes)
                           else str(packet.data))
        elif isinstance(packet, analog.AnalogF1):
            if not packet.same or len(packet.subchannels) != 1:
                raise ConfigError(f'{path}: channel {packet.channel_id}: analog packets of several subchannels are '
                                  'not read (one channel a packet)')
            bits = packet.subchannels[0]['length'] or 64
            if bits not in (8, 16, 32, 64):
                raise ConfigError(f'{path}: channel {packet.channel_id}: {bits}-bit samples are not read (8 to 64)')
            raw = packet.data.bytes
            samples = np.frombuffer(raw[:len(raw) // (bits // 8) * (bits // 8)], dtype=f'<i{bits // 8}')
            packets.setdefault(packet.channel_id, []).append((packet.rtc, samples))
            counts[packet.channel_id] = bits
        elif isinstance(packet, PCMF1):
            frames.setdefault(packet.channel_id, []).append(_pcm_body(path, packet))
    by_id = {}
    for key, value in setup.items():  # R-1\TK1-n: the channel id of entry n
        if key.startswith('R-1\\TK1-'):
            by_id[int(value)] = key.split('-')[-1]
    out = {}
    first_frames = [int.from_bytes(b[0][1][:8], 'little') for b in frames.values() if b and len(b[0][1]) >= 8]
    rtc0 = min([*(p[0][0] for p in packets.values()), *first_frames], default=0)  # the recording's time 0
    for channel_id, chunks in packets.items():
        n = by_id.get(channel_id)
        name = setup.get(f'R-1\\DSI-{n}', str(channel_id)) if n else str(channel_id)
        rate = float(setup[f'R-1\\ASR-{n}']) if n and f'R-1\\ASR-{n}' in setup else _rate_of(chunks)
        if not rate:
            raise ConfigError(f'{path}: channel {channel_id}: no sample rate (TMATS R-1\\ASR-n, or two packets)')
        scale = float(setup.get(f'R-1\\ASF-{n}', 1.0)) if n else 1.0
        t = np.concatenate([(rtc - rtc0) / RTC_HZ + np.arange(len(s)) / rate for rtc, s in chunks])
        values = np.concatenate([s.astype(float) for _, s in chunks]) * scale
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
    return out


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


def write_ch10(path: Path, channels: Mapping[str, Series]) -> None:
    """The TMATS setup record, then each channel's Analog F1 packets (32-bit counts), a packet a
    channel and second of samples, split at every gap (a packet's samples are evenly spaced;
    its time, the 10-MHz relative time counter: 100 ns)."""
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
        for start, stop in _even_runs(series.t, step, int(math.ceil(1.0 / step))):
            packet = analog.AnalogF1(channel_id=n, data_type=0x21, rtc=int(round(series.t[start] * RTC_HZ)),
                                     length=CH10_COUNT_BITS, mode=0, subchannel=0, subchannel_count=1, same=1,
                                     factor=0, sequence_number=len(body) % 256, data_version=6)
            packet.append(analog.AnalogF1.Message(counts[start:stop].tobytes(), parent=packet))
            body.append(bytes(packet))
    text = '\r\n'.join(['G\\PN:sled_ros export;', 'G\\106:17;', f'R-1\\N:{len(channels)};', *entries]) + '\r\n'
    setup = computer.ComputerF1(channel_id=0, data_type=0x01, rtc=0, version=12, sequence_number=0, data_version=6,
                                data=text.encode('ascii'))
    with path.open('wb') as handle:
        handle.write(bytes(setup))
        for raw in body:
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


_READERS = {'csv': _read_csv, 'hdf5': _read_hdf5, 'tdms': _read_tdms, 'ch10': _read_ch10}


def write(path: str | Path, groups: Mapping[str, Mapping[str, Series]], fmt: str | None = None) -> Path:
    """Write channels grouped by time base ({group: {name: Series}}) in the format of the suffix
    (CSV and Chapter 10: one table or one channel list, names `group.name`... as given)."""
    path = Path(path)
    kind = format_of(path, fmt)
    if kind == 'hdf5':
        write_hdf5(path, groups)
    elif kind == 'tdms':
        write_tdms(path, groups)
    else:
        flat = {name: s for channels in groups.values() for name, s in channels.items()}
        (write_csv if kind == 'csv' else write_ch10)(path, flat)
    return path


