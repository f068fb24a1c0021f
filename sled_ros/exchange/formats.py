"""Recordings by their format: which room reads and writes a file (by its suffix, or `--format`),
the checks of a file before it is read, and the checks of what every reader hands back (no ROS).

    recording = read(path, names, time='t')          # Recording: {name: Series(t [s], values, unit)}, ...
    write(path, {group: {name: Series(...)}})        # the format from the suffix

One room per format, each on its own library: csv.py (the csv module, numpy), hdf5.py (h5py),
tdms.py (npTDMS), chapter10.py (pychapter10, behind a packet walker of its own). Each reader
takes the time base its format carries, says where a file is cut short and keeps the
recording's absolute start where the file gives one. No sample is invented: an empty CSV cell
is a sample that is not there.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Mapping

from ..model.units import ConfigError
from . import FORMAT_NAMES
from .chapter10 import PcmLayout
from .csv import CsvLayout
from .series import Recording, Series, check_time

FORMATS = {'.csv': 'csv', '.h5': 'hdf5', '.hdf5': 'hdf5', '.tdms': 'tdms', '.ch10': 'ch10', '.c10': 'ch10'}  # (FORMAT_NAMES)
MAX_RECORDING_BYTES = 4 * 2**30  # a sled run at 20 kHz on 24 channels is about 0.5 GB as float64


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


def read(path: str | Path, names: Iterable[str] | None = None, time: str | None = None, fmt: str | None = None,
         pcm: Iterable[PcmLayout] = (), csv: CsvLayout = CsvLayout(), skip_bad: bool = False) -> Recording:
    """The channels `names` (default every one) of a recording; ConfigError for a file that is
    not of its format or lacks a channel (naming those the file has). `pcm`: where the
    measurements sit in a Chapter 10 file's PCM frames; `csv`: a CSV file's layout and every
    format's time format; `skip_bad`: Chapter 10 packets that fail a checksum are left out
    (counted in the Recording), not refused."""
    path = check_file(path)
    kind = format_of(path, fmt)
    names = None if names is None else list(dict.fromkeys(names))
    pcm = list(pcm)
    if pcm and kind != 'ch10':
        raise ConfigError(f'{path}: the map\'s pcm: describes Chapter 10 PCM frames; this is a {kind} file')
    try:
        recording = _read(path, kind, names, time, pcm, csv, skip_bad)
    except ConfigError:
        raise
    except Exception as exc:  # noqa: BLE001 - each library's own errors for a file not of its format
        first = str(exc).splitlines()[0][:200] if str(exc) else ''
        raise ConfigError(f'{path}: not a readable {kind} file ({type(exc).__name__}: {first})') from None
    found = recording.channels
    if names is not None:
        missing = [n for n in names if n not in found]
        if missing:
            raise ConfigError(f'{path}: no channel {missing[0]!r}; the file has: {_listed(path, kind, pcm, csv)}')
        recording.channels = {n: found[n] for n in names}
    for name, series in recording.channels.items():
        check_time(path, name, series.t)
    return recording


def _read(path: Path, kind: str, names, time, pcm, layout: CsvLayout, skip_bad: bool) -> Recording:
    from . import chapter10, csv, hdf5, tdms
    if kind == 'csv':
        return csv.read(path, names, time, layout)
    if kind == 'hdf5':
        return hdf5.read(path, names, time, layout.time_format, layout.timezone)
    if kind == 'tdms':
        return tdms.read(path, names, time)
    return chapter10.read(path, names, time, pcm, skip_bad)


def _listed(path: Path, kind: str, pcm, layout: CsvLayout) -> str:
    """The file's own channel names, the first dozen."""
    try:
        found = sorted(_read(path, kind, None, None, pcm, layout, True).channels)
    except Exception:  # noqa: BLE001 - a file whose channels cannot all be read: say so
        return '(its channels cannot be listed)'
    if not found:
        return 'no channel'
    return ', '.join(found[:12]) + (f', ... ({len(found)} in all)' if len(found) > 12 else '')


def write(path: str | Path, groups: Mapping[str, Mapping[str, Series]], fmt: str | None = None,
          start_time: str | None = None) -> Path:
    """Write channels grouped by time base ({group: {name: Series}}) in the format of the suffix
    (CSV and Chapter 10: one table or one channel list, names `group.name`... as given), with the
    recording's absolute start (ISO-8601 UTC) where it is known."""
    from . import chapter10, csv, hdf5, tdms
    path = Path(path)
    kind = format_of(path, fmt)
    if kind == 'hdf5':
        hdf5.write(path, groups, start_time)
    elif kind == 'tdms':
        tdms.write(path, groups, start_time)
    else:
        flat = {name: s for channels in groups.values() for name, s in channels.items()}
        (csv.write if kind == 'csv' else chapter10.write)(path, flat, start_time)
    return path


__all__ = ['FORMATS', 'CsvLayout', 'PcmLayout', 'Recording', 'Series', 'check_file', 'format_of', 'read', 'write']
