"""A recorded run as the analysis wants it: the telemetry of a bag, samples aligned by stamp.

Reads bags made by `sled run` or by the recorder (sled_ros.bag), decodes them with the
telemetry codecs, and gives the analysis (`report.py`, `srs.py`) arrays.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..bag import Bag, BagError
from ..model.parameters import ConfigError, defaults, parse_parameters, resolve
from ..telemetry.cdr import TelemetryDecoder, decode_imu, deserialize
from ..telemetry.topics import ACCEL, CONFIG, ODOM, SLIPPERS, imu_topic, is_imu_topic, station_of
from .summary import sample_rate


@dataclass
class RecordedRun:
    path: Path
    telemetry: dict[str, np.ndarray]  # 't' [s] and the fields of sled_ros.analysis.summary
    configs: list[tuple[int, dict]]  # (log time, configuration) of every /sled/config
    model: str  # lateral, vertical or both, from the recorded joints
    rate_hz: float
    complete: bool  # the bag was closed cleanly (else: cut short, read as far as it goes)
    stations: dict = field(default_factory=dict)  # station -> (t [s], acceleration (n, 3) in body axes)
    custom_data: dict = field(default_factory=dict)  # the bag metadata's (sled_ros.bag.Bag.custom_data)

    @property
    def config(self) -> dict:
        """The configuration the run started with (the reference one if none was recorded)."""
        return self.configs[0][1] if self.configs else defaults()


def read_station(path: str | Path, station: str) -> tuple[np.ndarray, np.ndarray]:
    """(t [s], acceleration (n, 3) [m/s^2] in body axes: along, lateral, vertical) of a
    station's /sled/imu/<station> in a bag; BagError naming the stations it has if not there."""
    bag = Bag(path)
    topic = imu_topic(station)
    if topic not in bag.topics:
        have = sorted(station_of(t) for t in bag.topics if is_imu_topic(t))
        raise BagError(f'{path}: no station {station!r} (/sled/imu/{station}); it has '
                       f'{", ".join(have) if have else "no stations"}')
    return _station_series(bag.arrays([topic]).get(topic, ((), []))[1], station)


def _station_series(raws, station: str) -> tuple[np.ndarray, np.ndarray]:
    """(t [s], acceleration (n, 3)) of a station's messages, in stamp order."""
    f = decode_imu(raws, station)
    order = np.argsort(f['stamp'], kind='stable')
    return f['stamp'][order] / 1e9, np.column_stack([f['ax'], f['ay'], f['az']])[order]


def read_run(path: str | Path) -> RecordedRun:
    """The telemetry of a bag made by `sled run` or by the recorder, samples aligned by stamp."""

    bag = Bag(path)
    imu = [t for t in bag.topics if is_imu_topic(t)]
    found = bag.arrays([SLIPPERS, ODOM, ACCEL, CONFIG, *imu])
    raws = {topic: found[topic][1] if topic in found else [] for topic in (SLIPPERS, ODOM, ACCEL, *imu)}
    configs = []
    for stamp, raw in zip(*found.get(CONFIG, ([], []))):
        try:
            configs.append((int(stamp), resolve(parse_parameters(deserialize(bytes(raw), CONFIG).data, 'sled_params'))))
        except ConfigError:
            pass
    if not len(raws[SLIPPERS]):
        raise BagError(f'{bag.path}: no /sled/slippers messages: not a sled_ros run')
    decoder = TelemetryDecoder()
    slippers = decoder.decode(SLIPPERS, raws[SLIPPERS])
    order = np.argsort(slippers['stamp'], kind='stable')
    stamps = slippers['stamp'][order]
    tel = {key: value[order] for key, value in slippers.items() if key != 'stamp'}
    for topic in (ODOM, ACCEL):
        if len(raws[topic]):
            fields = decoder.decode(topic, raws[topic])
            index = np.searchsorted(fields['stamp'], stamps)
            index = np.clip(index, 0, len(fields['stamp']) - 1)
            matched = fields['stamp'][index] == stamps
            for key, value in fields.items():
                if key != 'stamp':
                    tel[key] = np.where(matched, value[index], np.nan)
    tel['t'] = stamps / 1e9
    joints = decoder.joints or []
    model = 'both' if 'front_vertical' in joints and 'front_beam' in joints else \
        'vertical' if 'front_vertical' in joints else 'lateral'
    for key in ('y', 'y_rate', 'psi', 'psi_rate', 'y_accel', 'psi_accel') if model == 'vertical' else ():
        tel.pop(key, None)
    for key in ('z', 'z_rate', 'theta', 'theta_rate', 'z_accel', 'theta_accel') if model == 'lateral' else ():
        tel.pop(key, None)
    stations = {station_of(topic): _station_series(raws[topic], station_of(topic)) for topic in imu}
    return RecordedRun(bag.path, tel, configs, model, sample_rate(tel['t']), bag.complete, stations, bag.custom_data)
