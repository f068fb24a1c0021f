"""A run as a stream of serialized messages: what the simulator node publishes and what
`sled run` writes to a bag, produced by one piece of code so that both are identical.

Per sample: /sled/odom, /sled/accel, /sled/slippers and /clock, stamped t0 + k / rate_hz, and
/sled/imu/<station> for each of instruments.stations (sled_ros.model.instruments).
Besides: /diagnostics (node health) at the start, at every phase change, when the sled
leaves or re-enters the small-angle regime, once per simulated second, and at the end
(OK when finished, ERROR with the reason when the run diverged). With telemetry faults
(faults.*: sled_ros.telemetry.faults) the stations' outputs and the topics' stamps carry them,
a chunk says which samples are sent (`kept`), and /sled/faults events name each fault.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import cdr, diagnostics as diag, topics
from .faults import Faults, configured, fault_values
from ..model.instruments import GYRO_INDEX, SensorModel, cg_motion, specific_force, station_sensors
from ..model.profile import PHASE_NAMES, STOPPED
from ..model.simulation import Block, Simulation, Status


@dataclass
class Chunk:
    samples: Block
    stamps: np.ndarray  # int64 ns, one per sample
    messages: dict[str, np.ndarray]  # topic -> (samples, size) serialized messages
    events: list[tuple[str, int, bytes]] = field(default_factory=list)  # (topic, stamp, raw)
    kept: dict[str, np.ndarray] = field(default_factory=dict)  # topic -> which samples are sent (faults; else all)

    def sent(self, topic: str) -> tuple[np.ndarray, np.ndarray]:
        """(stamps, messages) of a topic's samples that are sent (a dropout's are not)."""
        keep = self.kept.get(topic)
        rows = self.messages[topic]
        return (self.stamps, rows) if keep is None else (self.stamps[keep], rows[keep])

    def __len__(self):
        return len(self.samples)

    def part(self, start: int, stop: int) -> 'Chunk':
        """Samples start..stop-1 with their messages; the events up to the last of them
        (all remaining events, with the end of the run's, when the part reaches the end)."""
        last = len(self) if stop >= len(self) else stop
        hi = np.inf if last == len(self) else self.stamps[last - 1]
        lo = -np.inf if start == 0 else self.stamps[start - 1]
        return Chunk(Block(self.samples.k0 + start, self.samples.data[start:stop]), self.stamps[start:stop],
                     {topic: rows[start:stop] for topic, rows in self.messages.items()},
                     [e for e in self.events if lo < e[1] <= hi],
                     {topic: keep[start:stop] for topic, keep in self.kept.items()})


class TelemetryStream:
    def __init__(self, sim: Simulation, run_id: str, status_period_s: float = 1.0,
                 extra_values: Callable[[], dict] | None = None, status_name: str = topics.SIMULATOR):
        self.sim = sim
        self.run_id = run_id
        self.extra_values = extra_values  # more values for /diagnostics (the node's own)
        self.status_name = status_name  # topics.status_name of the node in its namespace
        self.encoder = cdr.TelemetryEncoder(sim.model)
        cfg = sim.cfg
        accelerometers = station_sensors(cfg, sim.rate_hz)
        self.stations = [station for station, _ in accelerometers]
        self.sensors = [sensor for _, sensor in accelerometers]
        self.gyros = [SensorModel(sim.rate_hz, cfg['instruments.gyro_noise_density'], 0.0, 0.0, cfg['instruments.seed'],
                                  GYRO_INDEX + index, cfg['instruments.gyro_bias'], cfg['instruments.gyro_bias_walk'])
                      for index in range(len(self.stations))]
        self.imu = [cdr.ImuEncoder(station.name) for station in self.stations]
        self.status_every = max(1, int(round(status_period_s * sim.rate_hz)))
        self._faults: Faults | None = None
        self.fault_key = None  # the faults.* values the faults were planned from (a change: planned anew)
        self._phase = None
        self._small = False
        self._final_sent = False

    def next(self, n: int | None = None) -> Chunk:
        """The next n samples (all that remain if None) and the messages they make."""
        sim = self.sim
        block = sim.advance(n)
        stamps = sim.stamp_ns(np.arange(block.k0, block.k0 + len(block)))
        chunk = Chunk(block, stamps, self.encoder.encode(block.data, stamps) if len(block) else {})
        faults = self.faults()
        if len(block):
            t = stamps / 1e9
            motion = cg_motion(block)  # (its omega: the body rates the gyros read)
            rates = np.column_stack(motion[2])
            outputs = {}
            for station, sensor, gyro, imu in zip(self.stations, self.sensors, self.gyros, self.imu):
                output = sensor(specific_force(block, station, motion))
                if faults is not None:
                    output = outputs[station.name] = faults.sensor(station.name, block.k0, output)
                chunk.messages[imu.topic] = imu.encode(output, gyro(rates), block.data, stamps, sensor.variance(t),
                                                       gyro.variance(t))
            if faults is not None:
                for topic, rows in chunk.messages.items():
                    chunk.messages[topic] = faults.restamp(topic, block.k0, rows, stamps)
                    keep = faults.kept(topic, block.k0, len(block))
                    if keep is not None:
                        chunk.kept[topic] = keep
                chunk.events += faults.events(block.k0, stamps, outputs)
        if len(block):
            phase = block['phase'].astype(int)
            small = block['small_angle'] > 0
            k = np.arange(block.k0, block.k0 + len(block))
            prev_phase = np.concatenate(([-1 if self._phase is None else self._phase], phase[:-1]))
            prev_small = np.concatenate(([self._small], small[:-1]))
            events = (phase != prev_phase) | (small != prev_small) | (k % self.status_every == 0)
            for i in np.nonzero(events)[0]:
                chunk.events.append((topics.DIAGNOSTICS, int(stamps[i]),
                                     self.status(int(stamps[i]), int(k[i]), int(phase[i]), bool(small[i]))))
            self._phase, self._small = int(phase[-1]), bool(small[-1])
        if sim.done and not self._final_sent:
            self._final_sent = True
            stamp = int(sim.stamp_ns(sim.k))
            chunk.events.append((topics.DIAGNOSTICS, stamp, self.status(stamp, sim.k, STOPPED, self._small)))
        return chunk

    def faults(self) -> Faults | None:
        """The run's faults (sled_ros.telemetry.faults), planned again whenever a faults.*
        parameter changes (a live change: the samples already sent keep theirs); None without."""
        values = fault_values(self.sim.cfg)
        if values != self.fault_key:
            state = self._faults.snapshot() if self._faults is not None else None
            self.fault_key = values
            self._faults = (Faults(self.sim.cfg, self.sim.rate_hz, [s.name for s in self.stations], self.sim.n_samples)
                            if configured(self.sim.cfg) else None)
            if self._faults is not None and state is not None:
                self._faults.restore(state)
        return self._faults

    def snapshot(self) -> tuple:
        return (self.sim.snapshot(), (self._phase, self._small, self._final_sent),
                [sensor.snapshot() for sensor in (*self.sensors, *self.gyros)],
                self._faults.snapshot() if self._faults is not None else None)

    def restore(self, snapshot: tuple) -> None:
        sim_state, (self._phase, self._small, self._final_sent), sensors, faults = snapshot
        self.sim.restore(sim_state)
        for sensor, state in zip((*self.sensors, *self.gyros), sensors):
            sensor.restore(state)
        if self._faults is not None and faults is not None:
            self._faults.restore(faults)

    def status(self, stamp: int, sample: int, phase: int, small_angle: bool, state: str | None = None,
               problem: str = '') -> bytes:
        """/diagnostics: one DiagnosticStatus for the simulator. state: running, paused,
        finished, diverged (default: running, or how the run ended once it has); `problem`
        (a stall, say) makes it an ERROR with that text."""
        sim = self.sim
        if state is None:
            state = sim.status if phase == STOPPED else Status.RUNNING
        if problem:
            level, text = diag.ERROR, problem
        elif state == Status.DIVERGED:
            level, text = diag.ERROR, f'run stopped: {sim.reason}'
        elif small_angle:
            level, text = diag.WARN, f'outside the small-angle regime (> {sim.cfg["limits.small_angle"]} rad)'
        elif state == Status.RUNNING:
            level, text = diag.OK, PHASE_NAMES[phase]
        else:
            level, text = diag.OK, f'run {state}'
        values = {'run_id': self.run_id, 'phase': PHASE_NAMES[phase], 't_s': sample / sim.rate_hz,
                  'sample': sample, 'model': sim.model, 'state': state, 'small_angle': small_angle,
                  'reason': sim.reason, 'rate_hz': sim.rate_hz,
                  topics.FRAMES_KEY: topics.FRAMES_BODY, **(self.extra_values() if self.extra_values else {})}
        if state in (Status.FINISHED, Status.DIVERGED, 'reset'):  # the run's last sample: a recorder waits for it
            last = sim.k - 1 if state != 'reset' else sample - 1  # (a reset names the next unpublished one)
            values['last_t_s'] = last / sim.rate_hz
        return diag.diagnostic_array(stamp, [diag.status(self.status_name, level, text, values)])
