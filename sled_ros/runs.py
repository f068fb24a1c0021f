"""One run, without DDS: a configuration resolved with the simulator's settings, the run
integrated and written straight into a bag (the room on its disk checked first), or integrated
and summarized as a sweep's or an ensemble's case. No ROS; the worker's memory settings of a
batch of cases live here, with the run.

    result = run_to_bag('config/holloman_1961.yaml', 'bags/ref')       # sled_ros.run
    row = run_case(cfg, {'slipper.play_inner': 1e-3}, 'both', 1000.0)   # a case's summary
"""

from __future__ import annotations

import contextlib
import math
import time
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from .model.channels import DEFAULT_MODEL, DEFAULT_RATE_HZ, MAX_RATE_HZ, MODELS, analysed_for, simulation_channel
from .model.units import ConfigError
from .outputs import check_room

PathLike = str | Path
BLOCK_SAMPLES = 5000  # samples integrated, serialized and written at a time by run_to_bag()
MCAP_RECORD_BYTES = 31  # an mcap message record around its data, and its index entry


def configuration(config: PathLike | Mapping[str, Any], overrides: Mapping[str, Any] | None = None,
                  ) -> dict[str, Any]:
    """The resolved sled configuration of a parameter file (or of a mapping), with overrides."""
    from .model.parameters import resolve
    from .model.parameter_files import load_config
    if isinstance(config, Mapping):
        return resolve({**config, **(overrides or {})})
    cfg = load_config(config)
    return resolve({**cfg, **overrides}, source=f'{config} (--set)') if overrides else cfg


def simulator_settings(config: PathLike | Mapping[str, Any], model: str | None = None,
                       rate_hz: float | None = None) -> tuple[str, float]:
    """(model, rate_hz): as given, else the parameter file's sled_simulator section, else the
    defaults (DEFAULT_MODEL, 1000 Hz). Checked: ConfigError for a model or rate that is not one."""
    from .model.parameter_files import read_parameter_file
    settings: dict[str, Any] = {}
    if not isinstance(config, Mapping):
        try:
            settings = read_parameter_file(config, 'sled_simulator')
        except ConfigError:
            settings = {}  # the file has no sled_simulator section
    model = model or settings.get('model', DEFAULT_MODEL)
    rate_hz = float(rate_hz if rate_hz is not None else settings.get('rate_hz', DEFAULT_RATE_HZ))
    if model not in MODELS:
        raise ConfigError(f'model must be one of {", ".join(MODELS)}, not {model!r}')
    if not (math.isfinite(rate_hz) and 0 < rate_hz <= MAX_RATE_HZ):
        raise ConfigError(f'rate_hz must be in (0, {MAX_RATE_HZ:g}] Hz, not {rate_hz:g}')
    return model, rate_hz


def default_bag_path(stem: str, root: PathLike = 'bags') -> Path:
    """<root>/<stem>_<date-time>, with a counter if that exists already."""
    from .telemetry.topics import timestamp
    base = f'{stem}_{timestamp()}'
    path, i = Path(root) / base, 1
    while path.exists():
        path, i = Path(root) / f'{base}_{i}', i + 1
    return path


def estimated_bytes(stream, compress: bool = False) -> int:
    """What a run's bag will take on disk: every sample's messages with their mcap records
    (uncompressed; zstd takes telemetry to about a quarter, counted as a third to be safe)."""
    per_sample = sum(t.size + MCAP_RECORD_BYTES for t in stream.encoder.templates.values())
    per_sample += sum(imu.template.size + MCAP_RECORD_BYTES for imu in stream.imu)
    total = stream.sim.n_samples * per_sample
    return total // 3 if compress else total


def run_to_bag(config: PathLike | Mapping[str, Any], out: PathLike | None = None, *, model: str | None = None,
               rate_hz: float | None = None, overrides: Mapping[str, Any] | None = None, storage: str = 'mcap',
               compress: bool = False) -> dict[str, Any]:
    """sled_ros.run: its parameters and result (sled_ros.api.run)."""
    from .bag.paths import check_bag_path

    cfg = configuration(config, overrides)  # bad input refused before the rest is even imported
    model, rate_hz = simulator_settings(config, model, rate_hz)
    named = not isinstance(config, Mapping)
    out = Path(out) if out else default_bag_path(Path(config).stem if named else 'run')
    check_bag_path(out, storage)

    import json

    import numpy as np

    from .analysis.summary import summarize, telemetry_from_block
    from .bag import BagWriter
    from .model.parameter_files import to_parameter_yaml
    from .model.predictability import analysed_channels, predictability
    from .model.simulation import Block, Simulation
    from .telemetry import topics
    from .telemetry.diagnostics import string_message
    from .model.urdf import robot_description
    from .interrupt import deferred, signal_name
    from .telemetry.cdr import static_transforms
    from .telemetry.completeness import grid_gaps, interruption
    from .telemetry.stream import TelemetryStream

    try:  # before the bag: a run or a sensor that cannot be leaves none
        sim = Simulation(cfg, model=model, rate_hz=rate_hz)
        stream = TelemetryStream(sim, out.name)
    except ValueError as exc:
        raise ConfigError(f'{config if named else "configuration"}: {exc}') from None
    check_room(out, estimated_bytes(stream, compress))
    start = time.perf_counter()
    blocks, integration, sent = [], 0.0, {}
    last_t_s, writer = None, None
    with contextlib.ExitStack() as bag_open:
        try:
            with deferred():  # a bag made whole and then always closed, or no bag
                writer = bag_open.enter_context(BagWriter(out, storage=storage, compress=compress))
            for topic in topics.SAMPLE_TOPICS:
                writer.add_topic(topic)
            writer.write(topics.CONFIG, 0, string_message(to_parameter_yaml(sim.cfg)))
            writer.write(topics.TF_STATIC, 0, static_transforms(sim.cfg))
            writer.write(topics.ROBOT_DESCRIPTION, 0, string_message(robot_description(sim.cfg)))
            while not sim.done:
                tick = time.perf_counter()
                chunk = stream.next(BLOCK_SAMPLES)
                integration += time.perf_counter() - tick
                for topic in chunk.messages:
                    stamps, rows = chunk.sent(topic)  # (a dropout's samples are not sent)
                    writer.write_many(topic, stamps, rows)
                    sent.setdefault(topic, []).append(stamps)
                for topic, stamp, raw in chunk.events:
                    writer.write(topic, stamp, raw)
                blocks.append(chunk.samples.data)
                last_t_s = chunk.stamps[-1] / 1e9 if len(chunk.stamps) else last_t_s
        except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM: the bag closes with what it has, marked
            if writer is not None:
                writer.set_custom_data(topics.INTERRUPTED_KEY, interruption(f'sled run: {signal_name(exc)}', last_t_s))
            raise
        block = Block(0, np.concatenate(blocks))
        tick = time.perf_counter()
        chaos = predictability(sim.cfg, model, rate_hz, {name: block[name] for name in analysed_channels(model)})
        predictability_s = time.perf_counter() - tick
        writer.set_custom_data(topics.PREDICTABILITY_KEY, json.dumps(chaos.as_dict()))
    wall = time.perf_counter() - start
    channels = summarize(telemetry_from_block(block, model), rate_hz) if len(block) > 3 else {}
    sim_s = len(block) / rate_hz
    return {'bag': str(out), 'storage': storage, 'model': model, 'rate_hz': rate_hz,
            'samples': len(block), 'messages': writer.count, 'sim_s': sim_s, 'wall_s': wall,
            'realtime_factor': sim_s / wall if wall > 0 else float('inf'), 'integration_wall_s': integration,
            'predictability_wall_s': predictability_s, 'status': sim.status, 'reason': sim.reason,
            'channels': channels, 'predictability': chaos.as_dict(),
            'gaps': grid_gaps({topic: np.concatenate(parts) for topic, parts in sent.items()}, rate_hz)}


DOMINANT = ('front_beam', 'rear_beam', 'yaw', 'front_vertical', 'pitch')  # the frequencies a sweep reports


def run_case(base: Mapping[str, Any], overrides: Mapping[str, Any], model: str, rate_hz: float) -> dict[str, Any]:
    """One run, summarized: the overrides, status, per channel the whole-run peak and RMS,
    and the dominant frequency [Hz] of the beams, yaw and pitch in the coast phase (where
    the paper's periodic motion is established; the whole run if it has no 2-s coast)."""
    return simulate_case(base, overrides, model, rate_hz)[0]


def simulate_case(base: Mapping[str, Any], overrides: Mapping[str, Any], model: str, rate_hz: float,
                  stations: bool = False) -> tuple[dict[str, Any], dict[str, Any]]:
    """run_case's row, and the run's analysed channels ({channel: samples}; empty for an
    invalid case); with `stations`, also each station's accelerometer output under
    ``_stations``: (stamps [ns], {station: (n, 3) [m/s^2]}), as its /sled/imu messages carry them."""
    from .model.simulation import Simulation

    row: dict[str, Any] = dict(overrides)
    try:
        sim = Simulation({**base, **overrides}, model=model, rate_hz=rate_hz)
    except (ConfigError, ValueError) as exc:
        return {**row, 'status': 'invalid', 'reason': str(exc)}, {}
    wanted = {channel: simulation_channel(key) for channel, key in analysed_for(model).items()}
    names = ('phase', *wanted.values())
    data, outputs = run_with_stations(sim, names) if stations else (sim.run_channels(names), None)
    row.update(status=sim.status, reason=sim.reason, samples=len(data['phase']), contact_changes=sim.contact_changes)
    analysed = {channel: data[source] for channel, source in wanted.items()}
    for channel, values in case_quantities(analysed, data['phase'], rate_hz).items():
        row.update({f'{channel}.{q}': value for q, value in values.items()})
    return row, analysed if outputs is None else {**analysed, '_stations': outputs}


def case_quantities(channels: Mapping[str, Any], phase, rate_hz: float) -> dict[str, dict[str, float]]:
    """{channel: {peak, rms, and for the DOMINANT channels dominant_hz}} of a run's analysed
    channels: the whole run's peak and RMS, the dominant frequency [Hz] in the coast phase
    (`phase`, a sample's phase code), or the whole run if it has no 2-s coast."""
    from .analysis.spectrum import dominant_frequency, peak, rms
    from .model.profile import COAST
    coast = phase == COAST
    window = coast if coast.sum() >= 2 * rate_hz else slice(None)
    out = {}
    for channel, signal in channels.items():
        out[channel] = {'peak': peak(signal), 'rms': rms(signal)}
        if channel in DOMINANT:
            out[channel]['dominant_hz'] = dominant_frequency(signal[window], rate_hz)
    return out


def run_with_stations(sim, names: tuple[str, ...]) -> tuple[dict[str, Any], tuple[Any, dict[str, Any]]]:
    """sim.run_channels(names), and each station's accelerometer output ((n, 3) [m/s^2]) as
    run_to_bag writes it: the same sensors fed in the same blocks (a bias walk sums by blocks)."""
    import numpy as np

    from .model.instruments import cg_motion, specific_force, station_sensors
    sensors = station_sensors(sim.cfg, sim.rate_hz)
    outputs = {station.name: [] for station, _ in sensors}

    def measure(block) -> None:
        motion = cg_motion(block)
        for station, sensor in sensors:
            outputs[station.name].append(sensor(specific_force(block, station, motion)))
    data = sim.run_channels(names, BLOCK_SAMPLES, measure)
    return data, (sim.stamp_ns(np.arange(len(data['phase']))),
                  {name: np.concatenate(out) if out else np.zeros((0, 3)) for name, out in outputs.items()})


def run_batch(base: Mapping[str, Any], cases: Sequence[Mapping[str, Any]], model: str,
              rate_hz: float, task: Callable = run_case) -> list[dict[str, Any]]:
    """task (run_case) for each of a batch of cases: one task of a pool or of a Dask cluster."""
    _keep_freed_memory()
    return [task(base, case, model, rate_hz) for case in cases]


_allocator_tuned = False


def _keep_freed_memory() -> None:
    """In a worker process: let glibc keep freed memory for the next case. A case allocates
    and frees arrays of a few hundred kB thousands of times; above the mmap threshold each goes
    back to the kernel and is faulted in again (Dask's workers' MALLOC_TRIM_THRESHOLD_=65536
    also freezes that threshold at 128 kB). Measured: a 100-case batch in 2.2 to 2.5 s instead
    of 2.7 to 2.9 s. The worker keeps at most ~128 MB."""
    global _allocator_tuned
    if _allocator_tuned:
        return
    _allocator_tuned = True
    try:
        import ctypes
        libc = ctypes.CDLL('libc.so.6')
    except OSError:  # not glibc: nothing to tune
        return
    m_trim_threshold, m_mmap_threshold = -1, -3  # malloc.h
    libc.mallopt(m_mmap_threshold, 64 << 20)
    libc.mallopt(m_trim_threshold, 128 << 20)


