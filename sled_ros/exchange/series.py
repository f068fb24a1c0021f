"""A recording as the format readers hand it over: named channels of timed samples (`Series`), the
recording's absolute start and where it was cut short (`Recording`), and the checks every reader
shares (no ROS; numpy).

    recording = Recording({'nose.ax': Series(t, values, 'm/s^2')}, start_ns=..., cut_short='...')
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime, timezone

import numpy as np

from ..model.units import ConfigError

TIME_NAMES = ('t', 'time', 'Time', 'TIME')  # a time channel found without being named
MAX_TIME_S = 2**31 - 1  # a ROS stamp (builtin_interfaces/Time: int32 seconds) holds 68 years


@dataclass
class Series:
    """One channel of a recording: its samples' times [s] and values, in its unit."""
    t: np.ndarray
    values: np.ndarray
    unit: str | None = None
    properties: dict = field(default_factory=dict)


@dataclass
class Recording:
    """The channels of a recording ({name: Series}, times relative to `start_ns` where the file
    gives an absolute time), and what the reader found of the file as a whole."""
    channels: dict[str, Series]
    start_ns: int | None = None  # the absolute time [ns since 1970, UTC] of the times' 0
    cut_short: str | None = None  # where the file ends before it says it does, in one line
    skipped: list[str] = field(default_factory=list)  # packets left out (a failed checksum, with the option)


def iso_utc(ns: int) -> str:
    """ns since 1970 (UTC) as '2026-12-25T08:00:00.123456789Z'."""
    seconds, rest = divmod(int(ns), 1_000_000_000)
    return datetime.fromtimestamp(seconds, timezone.utc).strftime('%Y-%m-%dT%H:%M:%S') + f'.{rest:09d}Z'


def check_time(path, name: str, t: np.ndarray) -> None:
    """ConfigError for a channel's time that is not a number, goes back or repeats, or reaches
    past what a ROS stamp holds; `name` says whose time it is (its channel, or its time column)."""
    if len(t) and not np.all(np.isfinite(t)):
        raise ConfigError(f'{path}: {name}: a time that is not a number (at sample {int(np.argmin(np.isfinite(t))) + 1})')
    if len(t) and float(np.max(np.abs(t))) > MAX_TIME_S:
        raise ConfigError(f'{path}: {name}: its time reaches {float(np.max(np.abs(t))):.3g} s: more than a ROS stamp '
                          f'holds ({MAX_TIME_S:.4g} s, 68 years): give its time in seconds')
    back = np.nonzero(np.diff(t) <= 0)[0]
    if len(back):
        raise ConfigError(f'{path}: {name}: its time goes back or repeats at sample {back[0] + 2} '
                          f'({float(t[back[0]]):.9g} s, then {float(t[back[0] + 1]):.9g} s)')


def even_step(t: np.ndarray) -> float | None:
    """The step [s] of times evenly spaced to the nanosecond (t0 + k step), else None."""
    if len(t) < 2:
        return None
    step = (t[-1] - t[0]) / (len(t) - 1)
    rebuilt = t[0] + np.arange(len(t)) * step
    return float(step) if np.all(np.abs(rebuilt - t) < 0.25e-9) else None


def text(value) -> str | None:
    """A unit or a name as a file stores it: a string, bytes, or a one-element array of either."""
    if isinstance(value, np.ndarray):
        if value.size != 1:
            return None
        value = value.reshape(-1)[0]
    if isinstance(value, (bytes, np.bytes_)):
        value = bytes(value).decode('utf-8', errors='replace')
    return None if value is None else str(value).strip() or None


TIME_FORMATS = ('seconds', 'iso8601', 'epoch_s', 'epoch_ms', 'epoch_us', 'epoch_ns')  # the map's time_format
_EPOCH_NS = {'epoch_s': 1_000_000_000, 'epoch_ms': 1_000_000, 'epoch_us': 1_000, 'epoch_ns': 1}


def zone_offset_ns(zone: str | None) -> int | None:
    """'UTC', 'Z', '+02:00', '-0530' as ns east of UTC; None for None; ConfigError otherwise."""
    if zone is None:
        return None
    if zone in ('UTC', 'Z', 'utc'):
        return 0
    import re
    match = re.fullmatch(r'([+-])(\d{2}):?(\d{2})', zone)
    if not match:
        raise ConfigError(f'timezone {zone!r}: UTC or an offset such as +02:00')
    sign = 1 if match.group(1) == '+' else -1
    return sign * (int(match.group(2)) * 3600 + int(match.group(3)) * 60) * 1_000_000_000


def absolute_times(path, name: str, cells: np.ndarray, fmt: str, zone: str | None = None) -> tuple[np.ndarray, int]:
    """(times [s] from the first, the first's absolute time [ns since 1970, UTC]) of a time
    channel in `fmt`: ISO-8601 text (a zone of its own, Z or +hh:mm, else `zone`) or epoch
    numbers (epoch_s, _ms, _us, _ns). ConfigError naming the channel and the first bad cell."""
    if fmt in _EPOCH_NS:
        values = np.asarray(cells, dtype=float)
        if not np.all(np.isfinite(values)):
            raise ConfigError(f'{path}: {name}: a time that is not a number (at sample {int(np.argmin(np.isfinite(values))) + 1})')
        scale = _EPOCH_NS[fmt]
        whole = np.floor(values)  # (whole units exactly, then the fraction: 1.8e18 ns is past a float's 2^53)
        ns = whole.astype(np.int64) * scale + np.rint((values - whole) * scale).astype(np.int64)
    else:
        ns = _iso_ns(path, name, np.asarray(cells, dtype=str), zone_offset_ns(zone))
    start = int(ns[0]) if len(ns) else 0
    return (ns - start) / 1e9, start


def _iso_ns(path, name: str, cells: np.ndarray, zone_ns: int | None) -> np.ndarray:
    """ISO-8601 stamps as ns since 1970 (UTC): numpy's parser on the stamps without their zone,
    the zone (one for all, as a logger writes them) subtracted."""
    import re
    if not len(cells):
        return np.zeros(0, dtype=np.int64)
    first = cells[0].strip()
    match = re.search(r'(Z|[+-]\d{2}:?\d{2})$', first) if re.search(r'\d[T ]\d', first) else None
    suffix = match.group(1) if match else ''
    if suffix and not np.all(np.char.endswith(cells, suffix)):
        bad = int(np.argmin(np.char.endswith(cells, suffix)))
        raise ConfigError(f'{path}: {name}: sample {bad + 1} ({cells[bad][:40]!r}) is not in the zone of the first ({suffix})')
    offset = zone_offset_ns(suffix) if suffix else zone_ns
    if offset is None:
        raise ConfigError(f'{path}: {name}: ISO-8601 times without a zone ({first[:40]!r}): give the map\'s timezone '
                          '(UTC, +02:00, ...)')
    bare = np.char.replace(np.char.strip(cells), ' ', 'T') if not suffix else \
        np.char.replace(np.array([c.strip()[:-len(suffix)] for c in cells]), ' ', 'T')
    try:
        ns = bare.astype('datetime64[ns]').astype(np.int64)
    except ValueError as exc:
        raise ConfigError(f'{path}: {name}: not an ISO-8601 time: {str(exc)[:80]}') from None
    return ns - offset
