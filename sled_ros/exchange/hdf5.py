"""HDF5 recordings (h5py), as loggers write them: a dataset per channel, a 2-D dataset of columns
(named by a column-name attribute, or by index), a compound dataset of fields; each with its
time (a `t` beside it, a time column or field, the map's `time:`, or `wf_increment`); and the
groups `sled export` writes. No ROS.

A channel's name: a dataset's path (`acq/ch_1`), a column or field of one in brackets
(`acq/data[nose_x]`, `acq/data[3]`).

    recording = read(path, names=None, time=None)
    write(path, {group: {name: Series(...)}})
"""

from __future__ import annotations

import contextlib
import errno
import gc
import io
import os
import re
from pathlib import Path
from typing import Mapping

import numpy as np

from ..model.units import ConfigError
from .series import TIME_NAMES, Recording, Series, text

COLUMN_NAME_ATTRS = ('column_names', 'columns', 'channel_names', 'names', 'labels', 'fields')
UNIT_ATTRS = ('unit', 'units', 'unit_string')
START_ATTRS = ('start_time', 'wf_start_time')  # an ISO-8601 start (UTC), where a file gives one
INDEXED = re.compile(r'^(.*)\[([^\[\]]+)\]$')


def _column_names(data) -> list[str] | None:
    """A 2-D dataset's column names, from the first attribute that lists one per column."""
    for key in COLUMN_NAME_ATTRS:
        if key in data.attrs:
            names = [text(v) for v in np.atleast_1d(data.attrs[key])]
            if len(names) == data.shape[1] and all(names):
                return names
    return None


def _units(data, count: int) -> list[str | None]:
    """Each column's unit: an attribute of one (a string, bytes, a one-element array) for all,
    or one per column."""
    for key in UNIT_ATTRS:
        if key in data.attrs:
            value = data.attrs[key]
            if isinstance(value, np.ndarray) and value.size == count and count > 1:
                return [text(v) for v in value.reshape(-1)]
            return [text(value)] * count
    return [None] * count


def _channels(f) -> dict[str, tuple]:
    """{channel name: (dataset, column or field or None)} of every numeric channel in the file."""
    import h5py
    found: dict[str, tuple] = {}

    def visit(name, obj):
        if not isinstance(obj, h5py.Dataset):
            return
        if obj.dtype.names:  # compound: a channel a numeric field
            for field in obj.dtype.names:
                if obj.dtype[field].kind in 'fiu' and obj.ndim == 1:
                    found[f'{name}[{field}]'] = (obj, field)
        elif obj.ndim == 1 and obj.dtype.kind in 'fiuSUO':
            found[name] = (obj, None)
        elif obj.ndim == 2 and obj.dtype.kind in 'fiu':
            names = _column_names(obj) or [str(i) for i in range(obj.shape[1])]
            for i, column in enumerate(names):
                found[f'{name}[{column}]'] = (obj, i)
    f.visititems(visit)
    return found


def _values(data, part) -> np.ndarray:
    if part is None:
        return data[()]
    if isinstance(part, str):
        return data[part]
    return data[:, part]


def read(path: Path, names=None, time: str | None = None, time_format: str = 'seconds',
         timezone: str | None = None) -> Recording:
    import h5py
    try:
        f = h5py.File(path, 'r')
    except OSError as exc:
        if 'truncated file' in str(exc):
            sizes = re.search(r'eof = (\d+), sblock->base_addr = \d+, stored_eof = (\d+)', str(exc))
            where = f' at byte {sizes.group(1)} of its {sizes.group(2)}' if sizes else ''
            raise ConfigError(f'{path}: cut short{where}: an HDF5 file cut short cannot be read') from None
        raise
    with f:
        channels = _channels(f)
        wanted = list(names) if names is not None else [
            n for n, (data, part) in channels.items()
            if _base(n) not in TIME_NAMES and (part is not None or data.dtype.kind in 'fiu')]
        start_ns = _start(f)
        out = {}
        for name in wanted:
            key = name.lstrip('/')
            if key not in channels:
                continue
            data, part = channels[key]
            values = np.asarray(_values(data, part))
            if values.dtype.kind not in 'fiu':
                raise ConfigError(f'{path}: {key}: not numbers ({values.dtype})')
            count = data.shape[1] if data.ndim == 2 else 1
            unit = _units(data, count)[part if isinstance(part, int) else 0]
            if isinstance(part, str):
                unit = text(data.attrs.get(f'{part}_unit')) or unit
            t, found_start = _time(path, f, channels, key, data, part, time, len(values), time_format, timezone)
            start_ns = found_start if found_start is not None else start_ns
            out[name] = Series(t, values.astype(float), unit)
    return Recording(out, start_ns)


def _base(name: str) -> str:
    match = INDEXED.match(name)
    return match.group(2) if match else name.rsplit('/', 1)[-1]


def _start(f) -> int | None:
    for key in START_ATTRS:
        if key in f.attrs:
            value = text(f.attrs[key])
            if value:
                try:
                    return int(np.datetime64(value.rstrip('Z'), 'ns').astype(np.int64))
                except ValueError:
                    return None
    return None


def _time(path, f, channels, key, data, part, time, n, time_format, timezone):
    """(times [s], the absolute start [ns] or None) of channel `key`: the map's `time:`, else a
    time column or field of its own dataset, its `wf_increment`, or a `t` dataset in its group."""
    from .series import absolute_times
    if time:
        source = time.lstrip('/')
        if source not in channels:
            raise ConfigError(f'{path}: no time channel {time!r} for {key} (it has {_listed(channels)})')
        raw = np.asarray(_values(*channels[source]))
        name = source
    elif part is not None and (column := _time_part(data, part)) is not None:
        raw, name = np.asarray(_values(data, column)), f'{data.name.lstrip("/")}[{column}]'
    elif 'wf_increment' in data.attrs:
        start = float(data.attrs.get('wf_start_offset', 0.0))
        return start + np.arange(n) * float(data.attrs['wf_increment']), None
    else:
        group = key.rsplit('/', 1)[0] + '/' if '/' in key else ''
        name = next((group + t for t in TIME_NAMES if group + t in channels), None)
        if name is None:
            raise ConfigError(f'{path}: {key}: no time base (a `t` dataset beside it, a time column, wf_increment, or '
                              'the map\'s `time:`)')
        raw = np.asarray(_values(*channels[name]))
    if len(raw) != n:
        raise ConfigError(f'{path}: {key}: {n} samples, its time {name} {len(raw)}')
    if raw.dtype.kind in 'SUO':  # ISO-8601 text
        raw = np.array([text(v) or '' for v in raw])
        return absolute_times(path, f'time {name}', raw, 'iso8601', timezone)
    if time_format != 'seconds':
        return absolute_times(path, f'time {name}', raw.astype(float), time_format, timezone)
    return raw.astype(float), None


def _time_part(data, part):
    """The time column or field of a 2-D or compound dataset, if it has one."""
    if isinstance(part, str):
        return next((n for n in TIME_NAMES if n in data.dtype.names and n != part), None)
    names = _column_names(data) or []
    return next((names.index(n) for n in TIME_NAMES if n in names and names.index(n) != part), None)


def _listed(channels) -> str:
    names = sorted(channels)
    return ', '.join(names[:12]) + (f', ... ({len(names)} in all)' if len(names) > 12 else '')


def write(path: Path, groups: Mapping[str, Mapping[str, Series]], start_time: str | None = None) -> None:
    """A group per time base: its `t` [s] and a dataset per channel (attribute `unit`); the
    recording's absolute start, where known, as the file's `start_time` (ISO-8601, UTC). A
    write that fails (a full disk) is an OSError of the file: HDF5's own report is a page of its
    internals, and its clean-up's, printed as it goes."""
    code = 0
    with contextlib.redirect_stderr(io.StringIO()):  # (h5py prints its objects' failed clean-up there)
        try:
            _write(path, groups, start_time)
        except (OSError, RuntimeError) as exc:
            code = errno.ENOSPC if 'errno = 28' in str(exc) else getattr(exc, 'errno', None) or errno.EIO
        finally:
            gc.collect()  # h5py's objects of a failed write end here, their reports unprinted
    if code:
        raise OSError(code, os.strerror(code), str(path))


def _write(path: Path, groups: Mapping[str, Mapping[str, Series]], start_time: str | None) -> None:
    import h5py
    with h5py.File(path, 'w') as f:
        f.attrs['description'] = 'sled_ros export: specific force in body axes (REP-103, REP-145)'
        if start_time:
            f.attrs['start_time'] = start_time
        for group_name, channels in groups.items():
            group = f.create_group(group_name)
            first = next(iter(channels.values()))
            group.create_dataset('t', data=first.t).attrs['unit'] = 's'
            for name, series in channels.items():
                group.create_dataset(name, data=series.values).attrs['unit'] = series.unit or ''
