"""NI TDMS recordings (npTDMS), as LabVIEW writes them: groups of channels with waveform properties
(`wf_start_time`, `wf_start_offset`, `wf_increment`) or a `t` channel, in any number of segments,
cut short or not; and the groups `sled export` writes. No ROS.

A channel's name: `group/channel`.

    recording = read(path, names=None, time=None)
    write(path, {group: {name: Series(...)}}, start_time='2026-12-25T08:00:00.000000000Z')
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping

import numpy as np

from ..model.units import ConfigError
from .series import TIME_NAMES, Recording, Series, even_step, text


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


def read(path: Path, names=None, time: str | None = None) -> Recording:
    with _Warnings() as warned:
        out, start_ns = _channels(path, names, time)
    cut = next((m for m in warned.messages if 'less data than expected' in m or 'metadata is incomplete' in m), None)
    if cut is None and _cut_in_lead_in(path):
        cut = 'lead-in'
    if cut is None:
        return Recording(out, start_ns)
    # a file cut in its last segment: its channels are read to the end of the file, each as far
    # as it goes; what every channel of a group has (to the earliest end) is kept, marked
    ends: dict[str, float] = {}
    for name, series in out.items():
        group, end = name.rpartition('/')[0], float(series.t[-1]) if len(series.t) else -math.inf
        ends[group] = min(ends.get(group, end), end)
    for name, series in out.items():
        keep = series.t <= ends[name.rpartition('/')[0]]
        out[name] = Series(series.t[keep], series.values[keep], series.unit, series.properties)
    where = {'lead-in': 'in its last segment\'s lead-in (that segment is lost)'}.get(
        cut, 'in its last segment\'s metadata' if 'metadata' in cut else 'in its last segment\'s data')
    last = max((float(s.t[-1]) for s in out.values() if len(s.t)), default=None)
    said = f'cut short {where}' + (f': its samples end at {last:.6f} s' if last is not None else ': no whole channel')
    return Recording(out, start_ns, cut_short=said)


LEAD_IN = 28  # a segment's lead-in: 'TDSm', its table of contents, version, next segment and raw data offsets


def _cut_in_lead_in(path: Path) -> bool:
    """Whether the file ends inside a segment's lead-in (npTDMS reads the segments before it and
    says nothing): the segments walked by their lead-ins' next-segment offsets."""
    import struct
    size = path.stat().st_size
    at = 0
    with path.open('rb') as f:
        while at < size:
            if size - at < LEAD_IN:
                return True
            f.seek(at)
            head = f.read(LEAD_IN)
            if head[:4] != b'TDSm':
                return False  # not a lead-in where one should be: npTDMS's to judge
            next_offset = struct.unpack('<Q' if not (struct.unpack('<I', head[4:8])[0] & (1 << 6)) else '>Q',
                                        head[12:20])[0]
            at += LEAD_IN + next_offset
    return False


def _channels(path: Path, names, time) -> tuple[dict[str, Series], int | None]:
    from nptdms import TdmsFile
    out, start_ns = {}, None
    with TdmsFile.open(path, raw_timestamps=True) as f:  # (its 2^-64 s fractions: to the ns, not the us)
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
                    try:
                        source = f[t_group or group.name][t_name]
                    except KeyError:
                        raise ConfigError(f'{path}: no time channel {time!r} for {name}') from None
                    t = np.asarray(source[:], dtype=float)
                elif 'wf_increment' in props:
                    t = float(props.get('wf_start_offset', 0.0)) + np.arange(len(values)) * float(props['wf_increment'])
                    if start_ns is None and 'wf_start_time' in props:
                        start_ns = _ns(props['wf_start_time'])
                else:
                    found = next((channels[n] for n in TIME_NAMES if n in channels), None)
                    if found is None:
                        raise ConfigError(f'{path}: {name}: no time base (wf_increment, a `t` channel of its group, '
                                          'or the map\'s `time:`)')
                    t = np.asarray(found[:], dtype=float)
                if len(t) != len(values):
                    raise ConfigError(f'{path}: {name}: {len(values)} samples, its time {len(t)}')
                out[name] = Series(t, values, text(props.get('unit_string')))
    return out, start_ns


LABVIEW_EPOCH_S = 2082844800  # 1904-01-01 to 1970-01-01 (TDMS timestamps count from 1904, UTC)


def _ns(stamp) -> int | None:
    """A TDMS timestamp (seconds since 1904 and 2^-64 fractions) as ns since 1970 (UTC); None for
    LabVIEW's zero time (no time set)."""
    seconds, fractions = getattr(stamp, 'seconds', None), getattr(stamp, 'second_fractions', 0)
    if not seconds:
        return None
    return (seconds - LABVIEW_EPOCH_S) * 10**9 + (fractions * 10**9 + 2**63) // 2**64


def _stamp(iso: str):
    """ISO-8601 UTC as a TDMS timestamp, to the ns (npTDMS writes a datetime64 to the us)."""
    from nptdms.timestamp import TdmsTimestamp
    seconds, rest = divmod(int(np.datetime64(iso.rstrip('Z'), 'ns').astype(np.int64)), 10**9)
    return TdmsTimestamp(seconds + LABVIEW_EPOCH_S, -(-rest * 2**64 // 10**9))  # (up: a truncating reader gets the ns)


def write(path: Path, groups: Mapping[str, Mapping[str, Series]], start_time: str | None = None) -> None:
    """A group per time base; each channel with `unit_string` and, when its samples are evenly
    spaced, the waveform properties (`wf_start_offset`, `wf_increment`, and `wf_start_time`
    where the recording's absolute start is known: never a made-up one), else a `t` channel [s]
    beside it."""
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
                props.update(wf_start_offset=float(t[0]), wf_increment=step)
                if start_time:
                    props['wf_start_time'] = _stamp(start_time)
            objects.append(ChannelObject(group_name, name, series.values, properties=props))
    with TdmsWriter(path) as writer:
        writer.write_segment(objects)
