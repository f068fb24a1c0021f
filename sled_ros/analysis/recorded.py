"""A recorded run as the analysis wants it: the telemetry of a bag, samples aligned by stamp.

Reads bags made by `sled run` or by the recorder (sled_ros.bag), decodes them with the
telemetry codecs, and gives the analysis (`report.py`, `srs.py`) arrays.
"""

from __future__ import annotations

import contextlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..bag import Bag, BagError
from ..model import frames
from ..model.parameters import ConfigError, defaults
from ..model.parameter_files import from_parameter_yaml
from ..telemetry import completeness
from ..telemetry.cdr import TelemetryDecoder, decode_imu, deserialize, header_stamps, recorded_axes
from ..telemetry.topics import (ACCEL, CONFIG, DIAGNOSTICS, FAULTS, FRAMES_BODY, FRAMES_KEY, GAPS_KEY, INTERRUPTED_KEY, ODOM,
                                SIMULATOR, SLIPPERS, imu_topic, is_imu_topic, is_status_of, station_of)
from .summary import sample_rate


@dataclass
class RecordedRun:
    path: Path
    telemetry: dict[str, np.ndarray]  # 't' [s] and the fields of sled_ros.analysis.summary
    configs: list[tuple[int, dict]]  # (log time, configuration) of every /sled/config
    model: str  # lateral, vertical or both, from the recorded joints
    rate_hz: float
    complete: bool  # the bag was closed cleanly and holds what its metadata lists (else: read as far as it goes)
    stations: dict = field(default_factory=dict)  # station -> (t [s], acceleration (n, 3) in body axes)
    custom_data: dict = field(default_factory=dict)  # the bag metadata's (sled_ros.bag.Bag.custom_data)
    # per sample topic, its samples against the run's stamp grid (completeness.TopicGaps.as_dict):
    # the recorder's record if the bag has one, else from the stamps; {} when they are off any grid
    gaps: dict = field(default_factory=dict)
    faults: list = field(default_factory=list)  # the run's injected faults, from /sled/faults (FaultEvent.as_dict)
    cut_short: str | None = None  # where the bag ends before its run did (Bag.cut_short), in one line

    @property
    def missing(self) -> int:
        """Samples missing from the bag, all sample topics together."""
        return sum(entry['missing'] for entry in self.gaps.values())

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
    with decoding(path):
        return _station_series(bag.arrays([topic]).get(topic, ((), []))[1], station)


@contextlib.contextmanager
def decoding(path):
    """A message that does not decode (the bytes of a damaged file without chunk CRCs) as a
    BagError naming the bag, not the codec's own error."""
    try:
        yield
    except (BagError, ConfigError):
        raise
    except Exception as exc:  # noqa: BLE001 - rosbags', struct's and numpy's errors alike
        raise BagError(f'{path}: damaged: a message does not decode ({type(exc).__name__}: {str(exc)[:80]})') from None


def model_of(joints) -> str:
    """The model a run ran, from its /sled/slippers joint names."""
    return ('both' if 'front_vertical' in joints and 'front_beam' in joints else
            'vertical' if 'front_vertical' in joints else 'lateral')


def recorded_model(path: str | Path) -> str | None:
    """The model of a bag's run (from its first /sled/slippers message), None without one."""
    for _, _, raw in Bag(path).messages([SLIPPERS]):
        with decoding(path):
            return model_of(list(deserialize(bytes(raw), SLIPPERS).name))
    return None


def body_frames(statuses) -> bool:
    """Whether a recording's /sled/odom twist and /sled/accel are in body axes (REP-103, today's
    simulator): its simulator statuses (serialized /diagnostics) say so with topics.FRAMES_KEY;
    statuses without it are from before (track axes); none at all: today's."""
    seen = False
    for raw in statuses:
        for status in deserialize(bytes(raw), DIAGNOSTICS).status:
            values = {kv.key: kv.value for kv in status.values}
            if is_status_of(status.name, SIMULATOR) and values.get('run_id'):
                if values.get(FRAMES_KEY) == FRAMES_BODY:
                    return True
                seen = True
    return not seen


def _station_series(raws, station: str) -> tuple[np.ndarray, np.ndarray]:
    """(t [s], acceleration (n, 3)) of a station's messages, in stamp order."""
    f = decode_imu(raws, station)
    order = np.argsort(f['stamp'], kind='stable')
    return f['stamp'][order] / 1e9, np.column_stack([f['ax'], f['ay'], f['az']])[order]


def read_gaps(bag: Bag, stamps: dict[str, np.ndarray] | None = None) -> tuple[dict, str]:
    """(completeness.Completeness.as_dict(), where it comes from) of a bag: the recorder's record
    (it knows where the run ended), else the stamps of the bag's sample topics (read here unless
    given, {topic: stamps [ns]}) against their grid ({} when they are off any grid)."""
    if GAPS_KEY in bag.custom_data:
        return json.loads(bag.custom_data[GAPS_KEY]), 'recorded by the recorder'
    if stamps is None:
        found = bag.arrays([topic for topic in bag.topics if completeness.checked(topic)])
        stamps = {topic: header_stamps(raws) for topic, (_, raws) in found.items()}
    if not stamps:
        return {}, 'no sample topics'
    densest = max(stamps.values(), key=len)
    return completeness.grid_gaps(stamps, sample_rate(np.sort(densest) / 1e9)), 'from the stamps'


def read_run(path: str | Path) -> RecordedRun:
    """The telemetry of a bag made by `sled run` or by the recorder, samples aligned by stamp."""
    with decoding(path):
        return _read_run(path)


def _read_run(path: str | Path) -> RecordedRun:
    bag = Bag(path)
    imu = [t for t in bag.topics if is_imu_topic(t)]
    found = bag.arrays([SLIPPERS, ODOM, ACCEL, CONFIG, DIAGNOSTICS, FAULTS, *imu])
    raws = {topic: found[topic][1] if topic in found else [] for topic in (SLIPPERS, ODOM, ACCEL, *imu)}
    configs = []
    for stamp, raw in zip(*found.get(CONFIG, ([], []))):
        try:
            configs.append((int(stamp), from_parameter_yaml(deserialize(bytes(raw), CONFIG).data, CONFIG)))
        except ConfigError:
            pass
    if not len(raws[SLIPPERS]):
        if INTERRUPTED_KEY in bag.custom_data:
            raise BagError(f'{bag.path}: no /sled/slippers messages: '
                           f'{completeness.describe_interruption(json.loads(bag.custom_data[INTERRUPTED_KEY]))}')
        raise BagError(f'{bag.path}: no /sled/slippers messages: not a sled_ros run')
    decoder = TelemetryDecoder()
    decoded = {topic: decoder.decode(topic, raws[topic]) for topic in (SLIPPERS, ODOM, ACCEL) if len(raws[topic])}
    rate = sample_rate(np.sort(decoded[SLIPPERS]['stamp']) / 1e9)
    stations = {station_of(topic): _station_series(raws[topic], station_of(topic)) for topic in imu}
    stamps = {topic: fields['stamp'] for topic, fields in decoded.items()}
    stamps.update({imu_topic(name): np.rint(t * 1e9).astype(np.int64) for name, (t, _) in stations.items()})
    span = completeness.grid(stamps, rate)
    tel = {}
    if span is None:  # stamps off any grid (not the simulator's): the slippers' stamps are the time base
        t_ns = np.sort(decoded[SLIPPERS]['stamp'])
        for fields in decoded.values():
            order = np.argsort(fields['stamp'], kind='stable')
            index = np.clip(np.searchsorted(fields['stamp'][order], t_ns), 0, len(order) - 1)
            matched = fields['stamp'][order][index] == t_ns
            tel.update({key: np.where(matched, value[order][index], np.nan) for key, value in fields.items()
                        if key != 'stamp'})
        tel['t'] = t_ns / 1e9
    else:  # every sample at its place on the run's grid, NaN where a topic's sample is missing
        k0, n = span[0], span[1] - span[0] + 1
        for fields in decoded.values():
            at = np.rint(fields['stamp'] * (rate / 1e9)).astype(np.int64) - k0
            for key, value in fields.items():
                if key != 'stamp':
                    column = np.full(n, np.nan)
                    column[at] = value
                    tel[key] = column
        tel['t'] = np.rint((k0 + np.arange(n)) * (1e9 / rate)) / 1e9  # the stamps the simulator gives them
    body = body_frames(found.get(DIAGNOSTICS, ([], []))[1])
    tel.update(recorded_axes(tel, body))
    if not body and all(key in tel for key in (*frames.TRACK_RATES, *frames.TRACK_ACCELS, 'psi', 'theta')):
        tel.update(frames.body_motion(tel))  # an old recording: the body-axis motion as today's messages carry it
    model = model_of(decoder.joints or [])
    for key in ('y', 'y_rate', 'psi', 'psi_rate', 'y_accel', 'psi_accel') if model == 'vertical' else ():
        tel.pop(key, None)
    for key in ('z', 'z_rate', 'theta', 'theta_rate', 'z_accel', 'theta_accel') if model == 'lateral' else ():
        tel.pop(key, None)
    faults = [json.loads(deserialize(bytes(raw), FAULTS).data) for raw in found.get(FAULTS, ([], []))[1]]
    cut = bag.cut_short()
    return RecordedRun(bag.path, tel, configs, model, rate, bag.complete and cut is None, stations, bag.custom_data,
                       read_gaps(bag, stamps)[0], faults, cut)
