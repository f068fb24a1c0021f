#!/usr/bin/env python3
"""Shock response spectrum speed: the SRS of a whole reference run's acceleration.

    .venv/bin/python bench/srs.py

The c.g. lateral acceleration of the 27.43-s reference run at 1 kHz (27 433 samples), at
1/12 octave from 5 Hz to 450 Hz (78 oscillators), Q 10. Prints the minimum and median of 7
repeats. Target: at most 0.5 s. No ROS.
"""

import statistics
import time


def main():
    from sled_ros.analysis.srs import octave_frequencies, shock_response_spectrum
    from sled_ros.bench_lines import print_figures
    from sled_ros.model import Simulation
    from sled_ros.model.parameters import defaults
    sim = Simulation(defaults(), model='lateral', rate_hz=1000.0)
    accel = sim.run()['y_accel']
    frequencies = octave_frequencies(5.0, 450.0, 12)
    times = []
    for _ in range(7):
        start = time.perf_counter()
        shock_response_spectrum(accel, 1000.0, frequencies, q=10.0)
        times.append(time.perf_counter() - start)
    best, median = min(times), statistics.median(times)
    print(f'sled_ros SRS benchmark: {len(accel)} samples, {len(frequencies)} oscillators')
    rows = [(f'SRS of {len(accel)} samples, {len(frequencies)} frequencies (1/12 octave)',
             f'{best * 1e3:.1f} ms min, {median * 1e3:.1f} ms median', '<= 0.5 s', median <= 0.5)]
    print_figures(rows)


if __name__ == '__main__':
    main()
