"""Measured recordings into bags and bags into recordings: `sled import` and `sled export` (no ROS).

    import_recording('run.tdms', 'bags/run', map_path='run_map.yaml', config='nominal.yaml')
    export_bag('bags/run', 'run.h5')

An imported bag holds a /sled/imu/<station> topic per station of the map (REP-145
sensor_msgs/Imu: specific force in body axes; no orientation, no gyro: their covariance[0] is
-1) stamped from the recording's own time from its first sample (or `t0_s`), and /sled/config
from the nominal file when given, so that `sled identify`, `sled srs`, `sled play` and
`sled bag info` read it (`sled analyze` reads a run of this emulator, with its odometry and
slipper forces). Nothing is invented: a gap stays a gap; a NaN and an inf are
kept; a saturated sample (where the map gives the sensor's full scale, `range`, and its channel
reaches it) is written as NaN, for it is not the acceleration. Each kind is named in one line,
and identification leaves such samples out.
"""

from __future__ import annotations

import json
import math
import shutil
from fractions import Fraction
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..analysis.summary import sample_rate
from ..model.channels import MAX_RATE_HZ
from ..model.parameters import resolve
from ..model.parameter_files import load_config, to_parameter_yaml
from ..model.units import ConfigError
from ..outputs import check_output, free_bytes, writing
from ..telemetry import topics
from ..telemetry.qos import TELEMETRY
from . import formats
from .maps import AXES, default_map, load_map
from .series import MAX_TIME_S, Series, even_step, iso_utc

GAP_FACTOR = 1.5  # a step this many times the median is a gap


def import_recording(source: str | Path, out: str | Path, map_path: str | Path | None = None,
                     config: str | Path | None = None, fmt: str | None = None, t0_s: float | None = None,
                     resample_hz: float | None = None, storage: str = 'mcap', compress: bool = False,
                     skip_bad_packets: bool = False) -> dict[str, Any]:
    """A measured recording as a bag.

    Parameters
    ----------
    source : path
        CSV, HDF5, TDMS or Chapter 10 (sled_ros.exchange.formats), its format from its suffix
        unless `fmt` is given.
    out : path
        The bag folder to create (never an existing path).
    map_path : path, optional
        The import map (sled_ros.exchange.maps); default: the channel names `sled export` writes,
        and then a run's `run.*` channels (sled_ros.exchange.run_channels) come back as its
        /sled/odom, /sled/accel and /sled/slippers.
    config : path, optional
        The nominal parameter file, written as the bag's /sled/config.
    t0_s : float, optional
        The recording time [s] of the run's start: the bag's time 0 (default: the first sample);
        samples before it are left out.
    resample_hz : float, optional
        Resample every station to this rate, band-limited (scipy.signal.resample_poly: a
        Kaiser-windowed FIR low-pass at the lower Nyquist frequency); refused across gaps or
        non-finite samples.
    compress : bool
        zstd-compressed mcap chunks.
    skip_bad_packets : bool
        Chapter 10 packets that fail a checksum are left out and counted, not refused.

    Returns
    -------
    dict
        ``bag``, ``format``, ``map``, ``t0_s``, ``start_time`` (the absolute time of the bag's
        t = 0, ISO-8601 UTC, where the file gives one), ``cut_short`` (where the file ends early),
        ``skipped`` (packets left out), ``stations`` ({name: {"samples", "rate_hz",
        "duration_s"}}), ``run_topics`` (the run's topics brought back), ``problems`` (one line
        each: gaps, NaN or inf, saturation, a cut, skipped packets) and ``config``. ConfigError for
        anything that cannot be imported, before anything is written.
    """
    from ..bag import BagWriter
    from ..bag.paths import check_bag_path
    from ..interrupt import deferred
    from .run_channels import messages_of_run

    if resample_hz is not None and not (math.isfinite(resample_hz) and 0 < resample_hz <= MAX_RATE_HZ):
        raise ConfigError(f'--resample {resample_hz!r}: a rate above 0 and at most {MAX_RATE_HZ:g} Hz')
    out = Path(out)
    check_bag_path(out, storage)
    if out.exists() or out.is_symlink():
        raise ConfigError(f'{out}: exists already; a bag is never overwritten')
    kind = formats.format_of(source, fmt)
    recording, mapping = _read(source, kind, map_path, skip_bad_packets)
    channels = recording.channels
    cfg = resolve(load_config(config)) if config else None
    start, stations, problems = _stations_from_t0(source, recording, mapping, t0_s, resample_hz)
    if recording.cut_short:
        problems.append(f'the file is {recording.cut_short}: imported to where it is whole')
    if recording.skipped:
        problems.append(f'{len(recording.skipped)} packet(s) left out, failing a checksum (the first: '
                        f'{recording.skipped[0]})')
    start_ns = None if recording.start_ns is None else recording.start_ns + round(start * 1e9)
    offset_ns = start_ns if mapping.absolute_stamps and start_ns is not None else 0
    if mapping.absolute_stamps and start_ns is None:
        raise ConfigError(f'{source}: the map asks for absolute stamps, and the file gives no absolute time')
    start_time = None if start_ns is None else iso_utc(start_ns)
    run = {} if map_path else messages_of_run(_run_from(channels, start), source, offset_ns, problems)
    summary = {'source': str(source), 'format': kind, 'map': mapping.source, 't0_s': start, 'start_time': start_time,
               'absolute_stamps': bool(offset_ns), 'cut_short': recording.cut_short, 'skipped': recording.skipped,
               'problems': problems}
    with deferred():
        writer = BagWriter(out, storage=storage, compress=compress)
    try:
        _write_import(writer, cfg, stations, run, offset_ns, summary)
    except BaseException:  # Ctrl-C, SIGTERM, a full disk: no bag that would read as the whole recording
        shutil.rmtree(out, ignore_errors=True)
        raise
    return {'bag': str(out), 'format': kind, 'map': mapping.source, 't0_s': start, 'start_time': start_time,
            'cut_short': recording.cut_short, 'skipped': recording.skipped, 'problems': problems,
            'config': str(config) if config else None, 'run_topics': sorted(run),
            'stations': {name: {'samples': len(t), 'rate_hz': round(sample_rate(t), 6), 'duration_s': float(t[-1] - t[0])}
                         for name, (t, _) in stations.items()}}


def _read(source, kind: str, map_path, skip_bad: bool):
    """(the recording, its map): read through the map given, else every channel read and the
    map made from the names `sled export` writes."""
    if map_path:
        mapping = load_map(map_path)
        return formats.read(source, mapping.channels, time=mapping.time, fmt=kind, pcm=mapping.pcm, csv=mapping.layout,
                            skip_bad=skip_bad), mapping
    recording = formats.read(source, fmt=kind, skip_bad=skip_bad)
    try:
        return recording, default_map(list(recording.channels))
    except ConfigError as exc:
        raise ConfigError(f'{source}: {exc}') from None


def _stations_from_t0(source, recording, mapping, t0_s: float | None, resample_hz: float | None):
    """(t0 [s], {station: (t [s] from t0, acceleration [m/s^2])}, problems): each station's
    samples from t0 on, full-scale readings as NaN, resampled if asked; ConfigError for a
    station with too little."""
    channels = recording.channels
    stations = {s.name: _station_series(s, channels, source, common=bool(recording.skipped)) for s in mapping.stations}
    for station in mapping.stations:
        if not len(stations[station.name][0]):
            raise ConfigError(f'{source}: station {station.name}: its channels hold no samples '
                              f'({", ".join(station.axes[axis].channel for axis in AXES)})')
    start = t0_s if t0_s is not None else min(float(t[0]) for t, _, _ in stations.values() if len(t))
    problems: list[str] = []
    for name, (t, accel, clipped) in list(stations.items()):
        keep = t >= start - 1e-12
        if not keep.all():
            problems.append(f'station {name}: {int((~keep).sum())} samples before t0 {start:g} s left out')
            t, accel, clipped = t[keep], accel[keep], clipped[keep]
        t = t - start if start else t
        if not len(t):
            raise ConfigError(f'{source}: station {name}: no sample at or after t0 {start:g} s')
        if t[-1] > MAX_TIME_S:
            raise ConfigError(f'{source}: station {name}: {t[-1]:.3g} s from t0: more than a ROS stamp holds '
                              f'({MAX_TIME_S:.4g} s)')
        problems += _problems(name, t, accel, clipped)
        if clipped.any():
            accel = np.where(clipped, np.nan, accel)  # a reading at full scale is not the acceleration
        if resample_hz:
            t, accel = _resampled(name, t, accel, resample_hz)
        stations[name] = (t, accel)
    for name, (t, _) in stations.items():
        if len(t) < 2:
            raise ConfigError(f'{source}: station {name}: {len(t)} sample: too little to be a run')
    return start, stations, problems


def _run_from(channels: Mapping[str, Series], start: float) -> dict[str, Series]:
    """The run's `run.*` channels from recording time `start` on, their times from it."""
    out = {}
    for name, s in channels.items():
        if not name.rsplit('/', 1)[-1].startswith('run.'):
            continue
        keep = s.t >= start - 1e-12
        out[name] = Series(s.t[keep] - start, s.values[keep], s.unit, s.properties)
    return out


def _write_import(writer, cfg, stations: Mapping[str, tuple], run: Mapping[str, tuple], offset_ns: int,
                  summary: Mapping[str, Any]) -> None:
    from ..telemetry.cdr import ImuEncoder
    from ..telemetry.diagnostics import string_message
    with writer:
        if cfg is not None:
            writer.add_topic(topics.CONFIG)
            writer.write(topics.CONFIG, offset_ns, string_message(to_parameter_yaml(cfg)))
        for name, (t, accel) in stations.items():
            topic = topics.imu_topic(name)
            writer.add_topic(topic, topics.IMU_TYPE, TELEMETRY)
            stamps = np.rint(t * 1e9).astype(np.int64) + offset_ns
            writer.write_many(topic, stamps, ImuEncoder(name).encode_measured(accel, stamps))
        for topic, (stamps, rows) in run.items():
            writer.add_topic(topic)
            writer.write_many(topic, stamps, rows)
        writer.set_custom_data(topics.IMPORT_KEY, json.dumps(summary))


def _station_series(station, channels: Mapping[str, Series], source,
                    common: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t [s], specific force (n, 3) [m/s^2] in body axes, which samples are saturated) of a
    station, from its map; with `common`, at the times all three axes have (the packets left
    out of a Chapter 10 file take some samples of one channel: a gap of the station)."""
    series = {axis: channels[station.axes[axis].channel] for axis in AXES}
    if common:
        stamps = {axis: np.rint(s.t * 1e9).astype(np.int64) for axis, s in series.items()}
        shared = stamps['x']
        for axis in AXES[1:]:
            shared = np.intersect1d(shared, stamps[axis])
        kept = {axis: np.isin(stamps[axis], shared) for axis in AXES}
        series = {axis: Series(s.t[kept[axis]], s.values[kept[axis]], s.unit) for axis, s in series.items()}
    t = series['x'].t
    for axis in AXES[1:]:
        other = series[axis].t
        if len(other) != len(t) or not (np.array_equal(other, t) or np.allclose(other, t, rtol=0, atol=1e-9)):
            raise ConfigError(f'{source}: station {station.name}: its x and {axis} channels '
                              f'({station.axes["x"].channel}, {station.axes[axis].channel}) are not sampled '
                              'together')
    accel = np.column_stack([series[axis].values * station.axes[axis].scale for axis in AXES])
    for axis in AXES:  # a file that names the channel's unit must name the map's
        unit, wanted = series[axis].unit, station.axes[axis].unit
        if unit and unit.replace('²', '^2') != wanted:
            raise ConfigError(f'{source}: channel {station.axes[axis].channel} is in {unit}, the map says {wanted}')
    if not station.gravity_included:
        accel = accel + np.asarray(station.gravity)
    clipped = np.zeros(accel.shape, dtype=bool)
    for i, axis in enumerate(AXES):
        full_scale = station.axes[axis].range
        if full_scale is not None:
            clipped[:, i] = np.abs(series[axis].values) >= full_scale
    return np.asarray(t, dtype=float), accel, clipped


def _problems(name: str, t: np.ndarray, accel: np.ndarray, clipped: np.ndarray) -> list[str]:
    """One line per kind of trouble in a station's record: gaps, NaN or inf, saturation."""
    out = []
    steps = np.diff(t)
    step = float(np.median(steps)) if len(steps) else 0.0
    gaps = np.nonzero(steps > GAP_FACTOR * step)[0] if step > 0 else np.zeros(0, int)
    if len(gaps):
        missing = int(np.sum(np.rint(steps[gaps] / step) - 1))
        out.append(f'station {name}: {len(gaps)} gap(s), about {missing} samples missing (the first after '
                   f'{t[gaps[0]]:.6f} s): kept as gaps')
    bad = ~np.isfinite(accel)
    if bad.any():
        rows = np.nonzero(bad.any(axis=1))[0]
        out.append(f'station {name}: {int(bad.sum())} samples NaN or inf (the first at {t[rows[0]]:.6f} s): '
                   'kept, and left out of an identification')
    if clipped.any():
        out.append(f'station {name}: {int(clipped.sum())} samples saturated (at the sensor\'s full scale; the first at '
                   f'{t[np.argmax(clipped.any(axis=1))]:.6f} s): written as NaN, left out of an identification')
    return out


def _resampled(name: str, t: np.ndarray, accel: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    from scipy.signal import resample_poly
    if not np.all(np.isfinite(accel)):
        raise ConfigError(f'--resample: station {name} has NaN or inf samples: a band-limited resampling would '
                          'spread them')
    step = even_step(t)
    if step is None:
        raise ConfigError(f'--resample: station {name}\'s samples are not evenly spaced (a gap): resampling would '
                          'invent the samples of the gap')
    ratio = Fraction(rate_hz * step).limit_denominator(1000)
    if abs(float(ratio) - rate_hz * step) > 1e-9 * rate_hz * step:
        raise ConfigError(f'--resample {rate_hz:g}: not a ratio of at most 1000 to {1 / step:g} Hz')
    out = resample_poly(accel, ratio.numerator, ratio.denominator, axis=0)
    return t[0] + np.arange(len(out)) / rate_hz, out


EXPORT_BYTES = {'csv': 26, 'hdf5': 8, 'tdms': 8, 'ch10': 4}  # a value's bytes in each format (CSV: repr and a comma)


def _check_room(out: Path, kind: str, groups: Mapping[str, Mapping[str, Series]]) -> None:
    """OSError (ENOSPC, naming the file) where the export would not fit on its disk: found before
    the write, not amid it (a failed HDF5 write leaves its library's state unsound in the process)."""
    import errno
    import os
    values = sum(len(s.values) + len(s.t) for channels in groups.values() for s in channels.values())
    if values * EXPORT_BYTES[kind] + 2**16 > free_bytes(out):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(out))


def export_bag(bag: str | Path, out: str | Path, topic_names: Sequence[str] | None = None,
               fmt: str | None = None) -> dict[str, Any]:
    """A bag's stations (and, for a run of this emulator, its odometry and slipper forces) as a
    recording a range's tools read (sled_ros.exchange.formats).

    Parameters
    ----------
    bag : path
    out : path
        The file to create (.csv, .h5, .tdms, .ch10; never an existing path).
    topic_names : sequence of str, optional
        /sled/imu/<station>, /sled/odom, /sled/accel and /sled/slippers to export (default: each
        the bag has).

    Returns
    -------
    dict
        ``file``, ``format``, ``cut_short``, ``start_time`` (the absolute time of t = 0 written,
        where the bag has one: an import's), ``channels`` ({name: unit}), ``samples``. Channels:
        `<station>.ax`, `.ay`, `.az` [m/s^2] (specific force, body axes), and of a run its
        odometry, acceleration and slipper states (sled_ros.exchange.run_channels), each with
        its unit.
    """
    from ..analysis.recorded import read_station
    from ..bag import Bag
    from .run_channels import channels_of_run

    out = check_output(out, what='recording', fresh=True)
    kind = formats.format_of(out, fmt)
    recorded = Bag(bag)
    present = set(recorded.topics)
    wanted = set(topic_names) if topic_names else present
    unknown = sorted(wanted - present)
    if unknown:
        raise ConfigError(f'{bag}: no topic {unknown[0]} (it has {", ".join(sorted(present))})')
    groups: dict[str, dict[str, Series]] = {}
    for topic in sorted(t for t in wanted if topics.is_imu_topic(t)):
        station = topics.station_of(topic)
        t, accel = read_station(bag, station)
        groups[station] = {f'{station}.a{axis}': Series(t, accel[:, i], 'm/s^2') for i, axis in enumerate(AXES)}
    for topic, group in channels_of_run(recorded, wanted).items():  # a group, a time base, a topic each
        groups[f'run_{topic.rsplit("/", 1)[-1]}'] = group
    groups = {g: c for g, c in groups.items() if c}
    if not groups:
        raise ConfigError(f'{bag}: nothing to export (no /sled/imu/<station>, /sled/odom, /sled/accel or '
                          '/sled/slippers)')
    imported = json.loads(recorded.custom_data.get(topics.IMPORT_KEY, '{}'))
    _check_room(out, kind, groups)
    try:
        with writing(out):
            formats.write(out, groups, kind, start_time=imported.get('start_time'))
    except BaseException:
        out.unlink(missing_ok=True)  # no half-written file
        raise
    return {'file': str(out), 'format': kind, 'cut_short': recorded.cut_short(), 'start_time': imported.get('start_time'),
            'channels': {name: s.unit for channels in groups.values() for name, s in channels.items()},
            'samples': sum(len(s.t) for channels in groups.values() for s in channels.values())}
