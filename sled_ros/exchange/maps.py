"""Import maps: which channel of a measured recording is which station's body axis, in what unit
and sign, and whether gravity is in the signal (YAML; no ROS).

    time: t                        # the time channel (CSV, HDF5; TDMS and Chapter 10 carry their own)
    time_format: iso8601           # seconds (default), iso8601, epoch_s, epoch_ms, epoch_us, epoch_ns
    timezone: UTC                  # of ISO-8601 stamps without a zone of their own (UTC, +02:00, ...)
    absolute_stamps: false         # true: the bag's stamps are the absolute time (default: from t0)
    csv: {delimiter: ';', decimal: ',', preamble: 12}   # or preamble_until: '[Data]'; default: detected
    stations:
      nose:
        gravity: included          # DC-coupled: the signal holds gravity; `added`: AC-coupled
        x: {channel: ch_3, unit: g, sign: -1, range: 50}  # along the track (REP-103 x, forward); full scale 50 g
        y: {channel: ch_1, unit: m/s^2}                   # lateral (y, left)
        z: {channel: ch_2, unit: mV, sensitivity: 10.0}   # vertical (z, up); mV with mV/g
    pcm:                           # Chapter 10 PCM channels: where each measurement sits in a minor frame
      - channel_id: 3
        frame_words: 64            # 16-bit words a minor frame, its sync words included
        measurements:              # a word 1-based from the frame's first (sync) word; every: supercommutated
          ch_1: {word: 5, every: 16, scale: 0.01, offset: 0.0, signed: true, unit: g}  # words 5, 21, 37, 53

The body axes are REP-103's (x forward, y left, z up) and the values specific force, as
REP-145's sensor_msgs/Imu carries them (+9.80665 m/s^2 on z at rest). An AC-coupled
(piezoelectric) accelerometer passes no steady acceleration: `gravity: added` adds the level
sled's gravity, (0, 0, +g) or `gravity_vector` [m/s^2] in body axes, and nothing restores the
rest of what it lost below its high-pass corner (docs/identification.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..model.parameters import STATION_NAME
from ..model.parameter_files import load_yaml, read_text
from ..model.units import FT, G, ConfigError
from .chapter10 import PcmLayout, PcmWord
from .csv import DELIMITERS, CsvLayout
from .series import TIME_FORMATS, zone_offset_ns

AXES = ('x', 'y', 'z')  # body axes (REP-103): along, lateral, vertical
# a unit's factor to m/s^2; mV and V also need the accelerometer's sensitivity [mV/g]
UNITS = {'m/s^2': 1.0, 'm/s2': 1.0, 'mm/s^2': 1e-3, 'g': G, 'ft/s^2': FT}
VOLTAGE_UNITS = {'mV': 1.0, 'V': 1e3}  # in mV
GRAVITY = (0.0, 0.0, G)  # a level sled's gravity as specific force in body axes [m/s^2]
MAX_MAP_BYTES = 1_000_000


@dataclass(frozen=True)
class AxisSource:
    channel: str
    unit: str = 'm/s^2'
    sign: float = 1.0
    sensitivity: float | None = None  # mV/g, for a unit of mV or V
    range: float | None = None  # the sensor's full scale, in the channel's unit: |value| at it is saturated

    @property
    def scale(self) -> float:
        """m/s^2 per unit of the channel, the sign included."""
        if self.unit in VOLTAGE_UNITS:
            return self.sign * VOLTAGE_UNITS[self.unit] * G / self.sensitivity
        return self.sign * UNITS[self.unit]


@dataclass(frozen=True)
class StationMap:
    name: str
    axes: dict[str, AxisSource]  # body axis -> its source
    gravity_included: bool = True
    gravity: tuple[float, float, float] = GRAVITY  # added where it is not included [m/s^2]


@dataclass(frozen=True)
class ImportMap:
    stations: list[StationMap]
    time: str | None = None  # the time channel, where the format does not carry its own
    source: str = 'the default map'
    pcm: tuple[PcmLayout, ...] = ()  # where Chapter 10 PCM frames hold the measurements
    layout: CsvLayout = CsvLayout()  # a CSV file's layout, and every format's time format
    absolute_stamps: bool = False  # the bag's stamps: the recording's absolute time (else from t0)

    @property
    def channels(self) -> list[str]:
        return [axis.channel for s in self.stations for axis in s.axes.values()]


def load_map(path: str | Path) -> ImportMap:
    """An import map from its YAML file; ConfigError naming the key for anything wrong."""
    text = read_text(path, MAX_MAP_BYTES)
    try:
        data = load_yaml(text)
    except Exception as exc:  # noqa: BLE001 - yaml's errors: one line
        raise ConfigError(f'{path}: not YAML: {str(exc).splitlines()[0]}') from None
    return parse_map(data, str(path))


def parse_map(data: Any, where: str = 'the map') -> ImportMap:
    if not isinstance(data, Mapping) or not isinstance(data.get('stations'), Mapping) or not data['stations']:
        raise ConfigError(f'{where}: expected `stations:` with at least one station (docs/interface.md, sled import)')
    keys = ('time', 'time_format', 'timezone', 'absolute_stamps', 'csv', 'stations', 'pcm')
    unknown = set(data) - set(keys)
    if unknown:
        raise ConfigError(f'{where}: unknown key {sorted(unknown)[0]!r} ({", ".join(keys)})')
    time = data.get('time')
    if time is not None and not isinstance(time, str):
        raise ConfigError(f'{where}: time: the name of the time channel')
    layouts = data.get('pcm', [])
    if not isinstance(layouts, list):
        raise ConfigError(f'{where}: pcm: a list of PCM channels ({{channel_id, frame_words, measurements}})')
    absolute = data.get('absolute_stamps', False)
    if not isinstance(absolute, bool):
        raise ConfigError(f'{where}: absolute_stamps: true or false')
    return ImportMap([_station(name, spec, where) for name, spec in data['stations'].items()], time, where,
                     tuple(_pcm(spec, f'{where}: pcm[{i}]') for i, spec in enumerate(layouts)),
                     _layout(data, where), absolute)


def _layout(data: Mapping, where: str) -> CsvLayout:
    """The map's `csv:` section, `time_format` and `timezone`."""
    fmt = data.get('time_format', 'seconds')
    if fmt not in TIME_FORMATS:
        raise ConfigError(f'{where}: time_format: {fmt!r}: one of {", ".join(TIME_FORMATS)}')
    zone = data.get('timezone')
    if zone is not None:
        if not isinstance(zone, str):
            raise ConfigError(f'{where}: timezone: UTC or an offset such as +02:00')
        try:
            zone_offset_ns(zone)
        except ConfigError as exc:
            raise ConfigError(f'{where}: {exc}') from None
    spec = data.get('csv', {}) or {}
    if not isinstance(spec, Mapping):
        raise ConfigError(f'{where}: csv: {{delimiter, decimal, preamble or preamble_until}}')
    unknown = set(spec) - {'delimiter', 'decimal', 'preamble', 'preamble_until'}
    if unknown:
        raise ConfigError(f'{where}: csv: unknown key {sorted(unknown)[0]!r} (delimiter, decimal, preamble, '
                          'preamble_until)')
    delimiter = spec.get('delimiter')
    if delimiter == 'tab':
        delimiter = '\t'
    if delimiter is not None and delimiter not in DELIMITERS:
        raise ConfigError(f'{where}: csv.delimiter: {delimiter!r}: one of ",", ";", tab')
    decimal = spec.get('decimal')
    if decimal is not None and (decimal not in ('.', ',') or decimal == delimiter):
        raise ConfigError(f'{where}: csv.decimal: {decimal!r}: "." or "," (not the delimiter)')
    preamble, until = spec.get('preamble'), spec.get('preamble_until')
    if preamble is not None:
        _whole(preamble, f'{where}: csv.preamble', 0, 10_000)
    if until is not None and (not isinstance(until, str) or not until.strip() or preamble is not None):
        raise ConfigError(f'{where}: csv.preamble_until: the text the line before the header starts with (not with '
                          'preamble)')
    return CsvLayout(delimiter, decimal, preamble, until, fmt, zone)


def _whole(value: Any, at: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ConfigError(f'{at}: {value!r}: a whole number from {low} to {high}')
    return value


def _pcm(spec: Any, at: str) -> PcmLayout:
    if not isinstance(spec, Mapping) or not isinstance(spec.get('measurements'), Mapping) or not spec['measurements']:
        raise ConfigError(f'{at}: expected {{channel_id: ID, frame_words: N, measurements: {{NAME: {{word: W}}}}}}')
    unknown = set(spec) - {'channel_id', 'frame_words', 'measurements'}
    if unknown:
        raise ConfigError(f'{at}: unknown key {sorted(unknown)[0]!r} (channel_id, frame_words, measurements)')
    channel_id = _whole(spec.get('channel_id'), f'{at}.channel_id', 1, 0xFFFF)
    frame_words = _whole(spec.get('frame_words'), f'{at}.frame_words', 2, 8192)
    measurements = {}
    for name, m in spec['measurements'].items():
        where = f'{at}.measurements.{name}'
        if not isinstance(m, Mapping):
            raise ConfigError(f'{where}: expected {{word: W, every: E, scale: S, offset: O, signed: true, unit: U}}')
        unknown = set(m) - {'word', 'every', 'scale', 'offset', 'signed', 'unit'}
        if unknown:
            raise ConfigError(f'{where}: unknown key {sorted(unknown)[0]!r} (word, every, scale, offset, signed, unit)')
        word = _whole(m.get('word'), f'{where}.word', 1, frame_words)
        every = _whole(m.get('every', 0), f'{where}.every', 0, frame_words)
        numbers = {key: m.get(key, default) for key, default in (('scale', 1.0), ('offset', 0.0))}
        for key, value in numbers.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
                raise ConfigError(f'{where}.{key}: {value!r}: a number (value = offset + scale * count)')
        signed = m.get('signed', True)
        if not isinstance(signed, bool):
            raise ConfigError(f'{where}.signed: true (two\'s complement) or false')
        unit = m.get('unit')
        if unit is not None and not isinstance(unit, str):
            raise ConfigError(f'{where}.unit: a unit\'s name')
        measurements[str(name)] = PcmWord(word, every, signed, float(numbers['scale']), float(numbers['offset']), unit)
    return PcmLayout(channel_id, frame_words, measurements)


def _station(name: str, spec: Any, where: str) -> StationMap:
    at = f'{where}: stations.{name}'
    if not isinstance(name, str) or not STATION_NAME.fullmatch(name):
        raise ConfigError(f'{at}: a station name is lower case letters, digits and _ (up to 32)')
    if not isinstance(spec, Mapping):
        raise ConfigError(f'{at}: expected x, y, z and gravity')
    unknown = set(spec) - {*AXES, 'gravity', 'gravity_vector'}
    if unknown:
        raise ConfigError(f'{at}: unknown key {sorted(unknown)[0]!r} (x, y, z, gravity, gravity_vector)')
    missing = [axis for axis in AXES if axis not in spec]
    if missing:
        raise ConfigError(f'{at}: no {missing[0]} axis (every station has x, y and z)')
    gravity = spec.get('gravity', 'included')
    if gravity not in ('included', 'added'):
        raise ConfigError(f'{at}.gravity: {gravity!r}: included (DC-coupled) or added (AC-coupled)')
    vector = spec.get('gravity_vector', GRAVITY)
    if (not isinstance(vector, Sequence) or len(vector) != 3
            or not all(isinstance(v, (int, float)) and np.isfinite(v) for v in vector)):
        raise ConfigError(f'{at}.gravity_vector: three numbers [m/s^2], body axes')
    return StationMap(name, {axis: _axis(spec[axis], f'{at}.{axis}') for axis in AXES}, gravity == 'included',
                      tuple(float(v) for v in vector))


def _axis(spec: Any, at: str) -> AxisSource:
    if isinstance(spec, str):
        spec = {'channel': spec}
    if not isinstance(spec, Mapping) or not isinstance(spec.get('channel'), (str, int)):
        raise ConfigError(f'{at}: expected {{channel: NAME, unit: UNIT, sign: 1 or -1}}')
    unknown = set(spec) - {'channel', 'unit', 'sign', 'sensitivity', 'range'}
    if unknown:
        raise ConfigError(f'{at}: unknown key {sorted(unknown)[0]!r} (channel, unit, sign, sensitivity, range)')
    full_scale = spec.get('range')
    if full_scale is not None and not (isinstance(full_scale, (int, float)) and full_scale > 0):
        raise ConfigError(f'{at}.range: the sensor\'s full scale in the channel\'s unit, a positive number')
    unit = spec.get('unit', 'm/s^2')
    if unit not in UNITS and unit not in VOLTAGE_UNITS:
        raise ConfigError(f'{at}.unit: {unit!r}: not a unit sled import knows ({", ".join([*UNITS, *VOLTAGE_UNITS])})')
    sign = spec.get('sign', 1)
    if sign not in (1, -1):
        raise ConfigError(f'{at}.sign: {sign!r}: 1 or -1')
    sensitivity = spec.get('sensitivity')
    if unit in VOLTAGE_UNITS and not (isinstance(sensitivity, (int, float)) and sensitivity > 0):
        raise ConfigError(f'{at}.sensitivity: a unit of {unit} needs the sensitivity [mV/g], a positive number')
    return AxisSource(str(spec['channel']), unit, float(sign), None if sensitivity is None else float(sensitivity),
                      None if full_scale is None else float(full_scale))


def default_map(channels: Sequence[str]) -> ImportMap:
    """The map of a file `sled export` wrote: channels <station>.ax, .ay, .az in m/s^2, gravity in
    them (their time: each format's own, `t` in CSV and HDF5)."""
    found = {}
    for name in channels:
        base = name.rsplit('/', 1)[-1]
        if base.endswith(']') and '[' in base:  # a column of a 2-D or compound HDF5 dataset: data[nose.ax]
            base = base[base.rindex('[') + 1:-1]
        station, _, axis = base.rpartition('.')
        if axis in ('ax', 'ay', 'az') and STATION_NAME.fullmatch(station):
            found.setdefault(station, {})[axis[1]] = name
    stations = [StationMap(s, {axis: AxisSource(found[s][axis]) for axis in AXES}) for s in sorted(found)
                if set(found[s]) == set(AXES)]
    if not stations:
        raise ConfigError('no <station>.ax, .ay, .az channels (the names sled export writes): give --map MAP.yaml '
                          'to say which channel is which')
    return ImportMap(stations, None, 'the default map (sled export\'s channel names)')

