#!/usr/bin/env python3
"""What the accelerometer stations cost: a run with and without them.

    .venv/bin/python bench/instruments.py

A run is `sled run` of the reference configuration (27 433 samples, both models: integration,
every message serialized and written to an mcap bag), with instruments.stations [] and with
the reference's two stations, their sensor model all on (noise, 4-pole anti-alias filter,
clipping); wall_s as the command reports it (about 0.2 s of it loading the compiled
integrator and making the rails, as every run does), the minimum of 5 of each, interleaved.
Target: two stations cost at most 25 % more wall time than none. For information, the same
without the bag: the run streamed through TelemetryStream (minimum of 7). No ROS.
"""

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SENSORS = ['--set', 'instruments.noise_density=0.01', '--set', 'instruments.bandwidth_hz=200',
           '--set', 'instruments.range=500']


def stream_time(cfg, repeats=7):
    from sled_ros.model import Simulation
    from sled_ros.telemetry.stream import TelemetryStream
    best = float('inf')
    for _ in range(repeats):
        start = time.perf_counter()
        stream = TelemetryStream(Simulation(cfg, model='both'), 'bench')
        while not stream.sim.done:
            stream.next(2048)  # in blocks, as sled run streams a run into its bag
        best = min(best, time.perf_counter() - start)
    return best


def run_times(settings_a, settings_b, repeats=5):
    """The least wall_s of `sled run` of the reference configuration with each of two --set
    lists, the runs interleaved, so that a slow period of the machine weighs on both."""
    from sled_ros.ros_env import config_file
    best = [float('inf'), float('inf')]
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeats):
            for k, settings in enumerate((settings_a, settings_b)):
                done = subprocess.run([sys.executable, '-P', '-m', 'sled_ros.cli', 'run', '--config', str(config_file()),
                                       '--json', '--out', str(Path(tmp) / f'bag{k}_{i}'), *settings],
                                      capture_output=True, text=True, check=True)
                best[k] = min(best[k], json.loads(done.stdout)['wall_s'])
    return best


def main():
    from sled_ros.bench_lines import print_figures
    from sled_ros.model.parameters import defaults
    none, two = run_times(['--set', 'instruments.stations=[]'], SENSORS)
    stream_time(defaults(), repeats=1)  # warm: the compiled kernel loaded, the rails generated
    stream_none = stream_time(dict(defaults(), **{'instruments.stations': []}))
    stream_two = stream_time(dict(defaults(), **{'instruments.noise_density': 0.01, 'instruments.bandwidth_hz': 200.0,
                                                 'instruments.range': 500.0}))
    extra, stream_extra = two / none - 1, stream_two / stream_none - 1
    print('sled_ros instruments benchmark: the reference run, 27 433 samples')
    rows = [('sled run, no station', f'{none:.2f} s', '(info)', None),
            ('sled run, two stations (noise, filter, clipping)', f'{two:.2f} s: {100 * extra:+.0f} %', '<= +25 %',
             extra <= 0.25),
            ('the run streamed without a bag, no station / two', f'{stream_none * 1e3:.0f} ms / {stream_two * 1e3:.0f} ms: '
             f'{100 * stream_extra:+.0f} %', '(info)', None)]
    print_figures(rows)


if __name__ == '__main__':
    main()
