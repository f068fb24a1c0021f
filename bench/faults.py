#!/usr/bin/env python3
"""Telemetry faults' cost: the reference run's stream (what the simulator publishes and `sled run`
writes: integration, sensors, serialization) made with every fault on, against none.

    .venv/bin/python -P bench/faults.py [--runs N]

Each way the reference run at 1 kHz (27 433 samples, two stations), in the simulator's fast
blocks of 5000 samples and its paced chunks of 20, the fastest of N runs (default 5); target:
every fault on at most 20 % slower (issue 35). With faults off nothing of them runs but the
check of the faults.* values a chunk (bench/stream.py: the node's throughput).
"""

import argparse
import time

EVERY_FAULT = {'faults.dropout.rate': 0.05, 'faults.dropout.mean_burst': 4.0,
               'faults.dropout.topics': ['/sled/imu/*', '/sled/odom'], 'faults.dead.station': 'nose',
               'faults.dead.start_s': 10.0, 'faults.dead.end_s': 11.0, 'faults.stuck.station': 'payload',
               'faults.stuck.start_s': 5.0, 'faults.stuck.end_s': 6.0, 'faults.saturation.station': '*',
               'faults.saturation.level': 100.0, 'faults.spikes.station': '*', 'faults.spikes.rate': 5.0,
               'faults.spikes.size': 200.0, 'faults.noise_burst.station': '*', 'faults.noise_burst.density': 0.5,
               'faults.noise_burst.start_s': 12.0, 'faults.noise_burst.end_s': 14.0,
               'faults.stamp_jump.offset_s': 0.1, 'faults.stamp_jump.at_s': 20.0, 'faults.latency.mean_s': 0.002}


def stream_seconds(overrides: dict, chunk: int, runs: int) -> float:
    from sled_ros.model.parameters import resolve
    from sled_ros.model.simulation import Simulation
    from sled_ros.telemetry.stream import TelemetryStream
    best = float('inf')
    for _ in range(runs):
        stream = TelemetryStream(Simulation(resolve(overrides), rate_hz=1000.0), 'bench')
        start = time.perf_counter()
        while not stream.sim.done:
            stream.next(chunk)
        best = min(best, time.perf_counter() - start)
    return best


def main():
    from sled_ros.bench_lines import print_figures
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--runs', type=int, default=5)
    args = parser.parse_args()
    stream_seconds({}, 5000, 1)  # the integrator's first call, not counted
    rows = []
    for chunk, label in ((5000, 'fast blocks of 5000'), (20, 'paced chunks of 20')):
        off = stream_seconds({}, chunk, args.runs)
        on = stream_seconds(EVERY_FAULT, chunk, args.runs)
        rows += [(f'reference run\'s stream, {label}: faults off', f'{off:.3f} s', '(info)', None),
                 ('  every fault on', f'{on:.3f} s: {100 * (on / off - 1):+.1f} %', '<= +20 %', on <= 1.2 * off)]
    print_figures(rows)


if __name__ == '__main__':
    main()
