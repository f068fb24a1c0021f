"""Telemetry faults: what the published and recorded telemetry suffers and the physics never does
(dropouts, dead and stuck stations, saturation, spikes, noise bursts, stamp jumps), seeded and
reproducible, late delivery (Latency, for the publisher), and their ground truth for
/sled/faults (no rclpy).

The faults of a run are planned from the `faults.*` parameters for the whole run at once, each
from its own seeded draw, so that the same seed gives the same faults bit for bit whatever the
chunks the run is produced in (a paced run's 20 samples, a fast run's 5000, a rollback).
Latency is the publisher's (sled_ros.nodes.simulator, through Latency): a delay of delivery,
not of the data; `sled run`, which writes no wire, has none.

Each fault is a FaultEvent on /sled/faults (std_msgs/String, one JSON object: kind, topic,
start_ns and end_ns, the stamps of its first and last sample, samples, and per kind its size
or offset), published with the sample that ends it.
"""

from __future__ import annotations

import heapq
import json
import zlib
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from ..model.parameters import FAULT_KEYS
from . import topics
from .diagnostics import string_message

KINDS = ('dropout', 'dead', 'stuck', 'saturation', 'spike', 'noise_burst', 'stamp_jump', 'latency')  # FaultEvent.kind


@dataclass(frozen=True)
class FaultEvent:
    kind: str
    topic: str
    start_ns: int
    end_ns: int
    samples: int
    detail: dict = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {'kind': self.kind, 'topic': self.topic, 'start_ns': self.start_ns, 'end_ns': self.end_ns,
                'samples': self.samples, **self.detail}

    def message(self) -> bytes:
        return string_message(json.dumps(self.as_dict()))


def parse_event(text: str) -> FaultEvent:
    """A /sled/faults message's text as a FaultEvent."""
    d = json.loads(text)
    return FaultEvent(d.pop('kind'), d.pop('topic'), int(d.pop('start_ns')), int(d.pop('end_ns')),
                      int(d.pop('samples')), d)


def configured(cfg: Mapping[str, Any]) -> bool:
    """Any fault asked for."""
    return bool(cfg['faults.dropout.rate'] > 0 or cfg['faults.dead.station'] or cfg['faults.stuck.station']
                or (cfg['faults.saturation.station'] and cfg['faults.saturation.level'] > 0)
                or (cfg['faults.spikes.station'] and cfg['faults.spikes.rate'] > 0)
                or (cfg['faults.noise_burst.station'] and cfg['faults.noise_burst.density'] > 0)
                or cfg['faults.stamp_jump.offset_s'] != 0
                or cfg['faults.latency.mean_s'] > 0 or cfg['faults.latency.jitter_s'] > 0)


def fault_values(cfg: Mapping[str, Any]) -> tuple:
    """The faults.* values of a configuration (a change of any replans the faults)."""
    return tuple(tuple(cfg[k]) if isinstance(cfg[k], list) else cfg[k] for k in FAULT_KEYS)


def _stream(seed: int, kind: str, what: str) -> np.random.Generator:
    """The draw of one fault of one topic or station: its own generator of (seed, kind, name)."""
    return np.random.default_rng([seed, zlib.crc32(kind.encode()), zlib.crc32(what.encode())])


def topics_of(patterns: Sequence[str], stations: Sequence[str]) -> list[str]:
    """The run's sample topics a list of faults.*.topics names (/sled/imu/* every station's)."""
    out = []
    for pattern in patterns:
        named = [topics.imu_topic(s) for s in stations] if pattern == topics.IMU_PREFIX + '*' else [pattern]
        out += [t for t in named if t not in out]
    return out


def loss_plan(rng: np.random.Generator, n: int, rate: float, mean_burst: float) -> np.ndarray:
    """Which of n samples are lost: independently with probability `rate` (mean_burst 1), else
    through a Gilbert-Elliott channel whose bad state loses every sample, of mean sojourn
    `mean_burst` samples and stationary probability `rate`."""
    if rate <= 0 or n == 0:
        return np.zeros(n, dtype=bool)
    if mean_burst <= 1:
        return rng.random(n) < rate
    leave_bad = 1.0 / mean_burst
    enter_bad = rate * leave_bad / (1.0 - rate)
    lost = np.zeros(n, dtype=bool)
    k, bad = 0, bool(rng.random() < rate)
    while k < n:  # alternate sojourns: geometric lengths (a few thousand draws a run)
        length = int(rng.geometric(leave_bad if bad else enter_bad))
        if bad:
            lost[k:k + length] = True
        k += length
        bad = not bad
    return lost


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index of each run of True."""
    if not mask.any():
        return []
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return list(zip(np.nonzero(edges == 1)[0].tolist(), (np.nonzero(edges == -1)[0] - 1).tolist()))


class Faults:
    """The faults of one run: `rate_hz`, its stations (names, in order), `n_samples`."""

    def __init__(self, cfg: Mapping[str, Any], rate_hz: float, stations: Sequence[str], n_samples: int):
        self.rate_hz, self.stations, self.n = rate_hz, list(stations), n_samples
        seed = cfg['faults.seed']
        k_of = lambda s: min(n_samples, max(0, int(round(s * rate_hz))))  # noqa: E731
        self.lost: dict[str, np.ndarray] = {}  # topic -> which samples it loses (dropouts and a dead station)
        planned: list[tuple[int, int, str, str, dict]] = []  # (first, last, kind, topic, detail)
        for topic in topics_of(cfg['faults.dropout.topics'], self.stations):
            lost = loss_plan(_stream(seed, 'dropout', topic), n_samples, cfg['faults.dropout.rate'],
                             cfg['faults.dropout.mean_burst'])
            self.lost[topic] = lost
            planned += [(a, b, 'dropout', topic, {}) for a, b in runs(lost)]
        self.dead = self._interval(cfg, 'dead', k_of)
        for name, (a, b) in self.dead.items():
            topic = topics.imu_topic(name)
            mask = self.lost.setdefault(topic, np.zeros(n_samples, dtype=bool))
            mask[a:b] = True
            planned.append((a, b - 1, 'dead', topic, {}))
        self.stuck = self._interval(cfg, 'stuck', k_of)
        planned += [(a, b - 1, 'stuck', topics.imu_topic(name), {}) for name, (a, b) in self.stuck.items()]
        self.level = cfg['faults.saturation.level'] if cfg['faults.saturation.level'] > 0 else 0.0
        self.saturating = self._named(cfg['faults.saturation.station']) if self.level else []
        self.spikes: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # station -> (samples, (n, 3) added)
        if cfg['faults.spikes.rate'] > 0 and cfg['faults.spikes.size'] > 0:
            for name in self._named(cfg['faults.spikes.station']):
                rng = _stream(seed, 'spike', name)
                count = int(rng.poisson(cfg['faults.spikes.rate'] * n_samples / rate_hz))
                at = np.unique(rng.integers(0, n_samples, count))
                signs = np.where(rng.random((len(at), 3)) < 0.5, -1.0, 1.0)
                self.spikes[name] = (at, signs * cfg['faults.spikes.size'])
                planned += [(int(k), int(k), 'spike', topics.imu_topic(name), {'size': cfg['faults.spikes.size']})
                            for k in at]
        self.noise: dict[str, tuple[int, np.ndarray]] = {}  # station -> (first sample, (n, 3) noise)
        density = cfg['faults.noise_burst.density']
        if density > 0:
            for name, (a, b) in self._interval(cfg, 'noise_burst', k_of).items():
                sigma = density * np.sqrt(rate_hz / 2.0)  # one-sided density over the band to Nyquist
                self.noise[name] = (a, sigma * _stream(seed, 'noise_burst', name).standard_normal((b - a, 3)))
                planned.append((a, b - 1, 'noise_burst', topics.imu_topic(name), {'density': density}))
        self.jump_ns = int(round(cfg['faults.stamp_jump.offset_s'] * 1e9))
        self.jump_k = k_of(cfg['faults.stamp_jump.at_s'])
        self.jumped = topics_of(cfg['faults.stamp_jump.topics'], self.stations) if self.jump_ns else []
        if cfg['faults.latency.mean_s'] > 0 or cfg['faults.latency.jitter_s'] > 0:
            planned += [(0, n_samples - 1, 'latency', t, {'mean_s': cfg['faults.latency.mean_s'],
                                                         'jitter_s': cfg['faults.latency.jitter_s']})
                        for t in topics_of(cfg['faults.latency.topics'], self.stations)]
        if self.jump_ns and self.jump_k < n_samples:
            planned += [(self.jump_k, self.jump_k, 'stamp_jump', t, {'offset_ns': self.jump_ns}) for t in self.jumped]
        self.planned = sorted(planned, key=lambda e: (e[1], e[0]))
        self._ends = np.array([e[1] for e in self.planned], dtype=np.int64)
        self._stuck_value: dict[str, np.ndarray] = {}
        self._open: dict[str, int] = {}  # station -> the first sample of a saturation still going on

    def _named(self, value: str) -> list[str]:
        return list(self.stations) if value == '*' else [value] if value in self.stations else []

    def _interval(self, cfg, kind: str, k_of) -> dict[str, tuple[int, int]]:
        """station -> [first, end) samples of a fault with a start and an end (0: the run's end)."""
        start, end = cfg[f'faults.{kind}.start_s'], cfg[f'faults.{kind}.end_s']
        a, b = k_of(start), (k_of(end) if end else self.n)
        return {name: (a, b) for name in self._named(cfg[f'faults.{kind}.station'])} if b > a else {}

    # ---- applied to a chunk: samples k0 .. k0 + n - 1 ------------------------------------
    def sensor(self, name: str, k0: int, f: np.ndarray) -> np.ndarray:
        """A station's output (n, 3) [m/s^2] with its faults: a noise burst, spikes, saturation,
        then sticking (a stuck sensor repeats what it read, faults and all)."""
        n = len(f)
        if name in self.noise:
            a, noise = self.noise[name]
            lo, hi = max(a, k0), min(a + len(noise), k0 + n)
            if hi > lo:
                f = f.copy()
                f[lo - k0:hi - k0] += noise[lo - a:hi - a]
        if name in self.spikes:
            at, added = self.spikes[name]
            inside = (at >= k0) & (at < k0 + n)
            if inside.any():
                f = f.copy()
                f[at[inside] - k0] += added[inside]
        if name in self.saturating:
            f = np.clip(f, -self.level, self.level)
        if name in self.stuck:
            a, b = self.stuck[name]
            if k0 <= a < k0 + n:
                self._stuck_value[name] = f[a - k0].copy()
            lo, hi = max(a, k0), min(b, k0 + n)
            if hi > lo and name in self._stuck_value:
                f = f.copy()
                f[lo - k0:hi - k0] = self._stuck_value[name]
        return f

    def kept(self, topic: str, k0: int, n: int) -> np.ndarray | None:
        """Which of the chunk's samples of `topic` are published (None: all)."""
        lost = self.lost.get(topic)
        return None if lost is None else ~lost[k0:k0 + n]

    def restamp(self, topic: str, k0: int, rows: np.ndarray, stamps: np.ndarray) -> np.ndarray:
        """Serialized messages of `topic` with their header stamps jumped from jump_k on (the
        stamp is the first field of each sample topic's message: bytes 4 to 12)."""
        if topic not in self.jumped or k0 + len(rows) <= self.jump_k:
            return rows
        rows = rows.copy()
        start = max(0, self.jump_k - k0)
        jumped = stamps[start:] + self.jump_ns
        rows[start:, 4:8] = (jumped // 1_000_000_000).astype('<i4').view(np.uint8).reshape(-1, 4)
        rows[start:, 8:12] = (jumped % 1_000_000_000).astype('<u4').view(np.uint8).reshape(-1, 4)
        return rows

    def events(self, k0: int, stamps: np.ndarray, outputs: Mapping[str, np.ndarray]) -> list[tuple[str, int, bytes]]:
        """(FAULTS, stamp, message) of each fault that ends in the chunk: the planned ones, and
        the saturations the chunk's `outputs` ({station: (n, 3) faulted output}) show."""
        found = self._planned(k0, len(stamps)) + self._saturations(k0, len(stamps), outputs)
        found.sort(key=lambda e: e[0])
        stamp = self._stamp_of(k0, stamps)
        return [(topics.FAULTS, stamp(k), event(stamp).message()) for k, event in found]

    def station_events(self, k: int, stamp0: int, outputs: Mapping[str, np.ndarray]) -> list[tuple[str, int, bytes]]:
        """The saturation events that one sample `k` (stamped `stamp0`) of some stations ends."""
        stamp = self._stamp_of(k, np.array([stamp0]))
        return [(topics.FAULTS, stamp(j), event(stamp).message()) for j, event in self._saturations(k, 1, outputs)]

    def _stamp_of(self, k0: int, stamps: np.ndarray):
        n = len(stamps)
        return lambda k: int(stamps[k - k0]) if k0 <= k < k0 + n else int(stamps[0] + round((k - k0) * 1e9 / self.rate_hz))

    def _planned(self, k0: int, n: int) -> list:
        lo, hi = np.searchsorted(self._ends, k0), np.searchsorted(self._ends, k0 + n)
        return [(b, lambda stamp, a=a, b=b, kind=kind, topic=topic, detail=detail:
                 FaultEvent(kind, topic, stamp(a), stamp(b), b - a + 1, detail))
                for a, b, kind, topic, detail in self.planned[lo:hi]]

    def _saturations(self, k0: int, n: int, outputs: Mapping[str, np.ndarray]) -> list:
        found = []
        for name in self.saturating:
            if name not in outputs:
                continue
            at = np.any(np.abs(outputs[name]) >= self.level, axis=1)
            if name in self._open and n and not at[0]:  # the span going on ended before the chunk
                found.append(self._saturation(name, self._open.pop(name), k0 - 1))
            for a, b in runs(at):
                first = self._open.pop(name, k0 + a) if a == 0 else k0 + a
                if b == n - 1 and k0 + n < self.n:
                    self._open[name] = first  # goes on into the next chunk
                else:
                    found.append(self._saturation(name, first, k0 + b))
        return found

    def _saturation(self, name, first, last):
        return last, lambda stamp: FaultEvent('saturation', topics.imu_topic(name), stamp(first), stamp(last),
                                              last - first + 1, {'level': self.level})

    def snapshot(self) -> tuple:
        return dict(self._stuck_value), dict(self._open)

    def restore(self, state: tuple) -> None:
        self._stuck_value, self._open = dict(state[0]), dict(state[1])


class Latency:
    """Late delivery (faults.latency.*): each message of the latency topics is held its delay,
    faults.latency.mean_s plus a uniform 0 to jitter_s drawn per message (seeded), its stamp
    true; with jitter the messages come out of order. The publisher hands each message to
    `hold` and publishes what `due` gives back."""

    def __init__(self, cfg: Mapping[str, Any], stations: Sequence[str]):
        self.mean, self.jitter = cfg['faults.latency.mean_s'], cfg['faults.latency.jitter_s']
        late = self.mean > 0 or self.jitter > 0
        self.topics = set(topics_of(cfg['faults.latency.topics'], stations)) if late else set()
        self._draws = {t: _stream(cfg['faults.seed'], 'latency', t) for t in self.topics}
        self._held: list = []
        self._seq = 0

    def hold(self, topic: str, item: Any, now: float) -> bool:
        """Keep `item` until its delivery time if `topic` is delivered late (True), else False."""
        if topic not in self.topics:
            return False
        delay = self.mean + self.jitter * float(self._draws[topic].random())
        heapq.heappush(self._held, (now + delay, self._seq, item))
        self._seq += 1
        return True

    def due(self, now: float) -> list:
        """The items whose delivery time has come, in delivery order."""
        out = []
        while self._held and self._held[0][0] <= now:
            out.append(heapq.heappop(self._held)[2])
        return out

    @property
    def next_due(self) -> float | None:
        return self._held[0][0] if self._held else None


class Replay:
    """The faults of a plan applied to a recorded run as it plays (`sled play --faults`): each
    sample message placed on the run's grid by its header stamp (sample k at t0_ns + k / rate),
    dropped, changed (a station's reading: stuck, saturated, spiked, noisy) or restamped as
    the simulator would; with each the /sled/faults events of the samples passed."""

    def __init__(self, faults: Faults, t0_ns: int):
        """One playback (a seek or a loop: a new one, `again()`)."""
        self.faults, self.t0_ns = faults, t0_ns
        self._passed: int | None = None  # the last sample whose planned events are out (from where it starts)
        self._value_faults = set(faults.noise) | set(faults.spikes) | set(faults.saturating) | set(faults.stuck)

    def again(self) -> 'Replay':
        """The same faults for a new playback (after a seek, or looping)."""
        self.faults.restore(({}, {}))
        return Replay(self.faults, self.t0_ns)

    def apply(self, topic: str, t: int, raw: bytes) -> list[tuple[str, int, bytes]]:
        """(topic, log time, message) to publish for a recorded one: none (dropped), it (faulted),
        and before it the /sled/faults events due."""
        from .cdr import deserialize, header_stamp
        from .typestore import TYPESTORE
        if not topics.is_sample_topic(topic) or topic == topics.CLOCK:
            return [(topic, t, raw)]
        stamp = header_stamp(raw)
        k = int(round((stamp - self.t0_ns) * self.faults.rate_hz / 1e9))
        if not 0 <= k < self.faults.n:
            return [(topic, t, raw)]
        out = []
        if self._passed is None:
            self._passed = k - 1  # (a start or a seek: the faults before it are not this playback's)
        if k > self._passed:  # the planned faults that end by this sample
            grid = self.t0_ns + np.rint(np.arange(self._passed + 1, k + 1) * 1e9 / self.faults.rate_hz).astype(np.int64)
            out += [(topics.FAULTS, t, m) for _, _, m in self.faults.events(self._passed + 1, grid, {})]
            self._passed = k
        keep = self.faults.kept(topic, k, 1)
        if keep is not None and not keep[0]:
            return out
        station = topics.station_of(topic) if topics.is_imu_topic(topic) else None
        if station in self._value_faults:
            msg = deserialize(bytes(raw), topics.IMU_TYPE)
            a = msg.linear_acceleration
            f = self.faults.sensor(station, k, np.array([[a.x, a.y, a.z]]))
            a.x, a.y, a.z = (float(v) for v in f[0])
            out += [(topics.FAULTS, t, m) for _, _, m in self.faults.station_events(k, stamp, {station: f})]
            raw = bytes(TYPESTORE.serialize_cdr(msg, topics.IMU_TYPE))
        rows = self.faults.restamp(topic, k, np.frombuffer(raw, dtype=np.uint8)[None, :], np.array([stamp]))
        return out + [(topic, t, rows[0].tobytes())]


def read_faults(path) -> dict[str, Any]:
    """A faults file (YAML: `dropout.rate: 0.05`, or with the `faults.` prefix) as faults.*
    parameters; ConfigError naming what is wrong (the values are checked with the run's)."""
    from ..model.parameter_files import load_yaml, read_text
    from ..model.units import ConfigError
    data = load_yaml(read_text(path))
    if not isinstance(data, Mapping):
        raise ConfigError(f'{path}: expected faults by name (dropout.rate: 0.05, ...)')
    out = {}
    for name, value in data.items():
        key = name if str(name).startswith('faults.') else f'faults.{name}'
        if key not in FAULT_KEYS:
            raise ConfigError(f'{path}: {name!r} is not a fault parameter (docs/interface.md, /sled/faults)')
        out[key] = value
    return out


def replay_of(bag, faults: Mapping[str, Any]) -> Replay:
    """The Replay of `faults` (faults.* parameters) for a bag: its run's grid from its stations'
    (else its slippers') header stamps, its configuration from its /sled/config (else the
    reference), its stations from its topics; ConfigError for faults the run cannot have."""
    from ..model.parameters import resolve
    from ..model.parameter_files import from_parameter_yaml
    from .cdr import deserialize, header_stamps
    stations = sorted(topics.station_of(t) for t in bag.topics if topics.is_imu_topic(t))
    timed = [topics.imu_topic(s) for s in stations] or [t for t in (topics.SLIPPERS, topics.ODOM) if t in bag.topics]
    found = bag.arrays(timed[:1] + ([topics.CONFIG] if topics.CONFIG in bag.topics else []))
    cfg = {}
    for raw in found.get(topics.CONFIG, ([], []))[1][:1]:
        cfg = from_parameter_yaml(deserialize(bytes(raw), topics.CONFIG).data, topics.CONFIG)
    stamps = np.sort(header_stamps(found[timed[0]][1])) if timed and timed[0] in found else np.zeros(0, np.int64)
    if len(stamps) < 2:
        from ..model.units import ConfigError
        raise ConfigError(f'{bag.path}: no sample topic to place faults on (/sled/imu/<station>, /sled/slippers)')
    rate = float(round(1e9 / np.median(np.diff(stamps)), 6))
    n = int(round((stamps[-1] - stamps[0]) * rate / 1e9)) + 1
    cfg = resolve({**cfg, 'instruments.stations': stations or ['nose'], 'profile.file': '', 'rail.file': '',
                   'profile.u0': 100.0,
                   'profile.u_max': 100.0, 'profile.hold_s': n / rate, **faults})
    return Replay(Faults(cfg, rate, stations, n), int(stamps[0]))
