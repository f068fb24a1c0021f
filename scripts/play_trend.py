#!/usr/bin/env python3
"""Which excitation reproduces the 1961 paper's trend with slipper play (its Figs. 15, 16)?

    .venv/bin/python scripts/play_trend.py [--seeds N] [--out PNG]

The reference sled (the configuration of the paper's Fig. 11), equal inner and outer play
from 0.2 to 1.6 mm, under two excitations: rough rails (Holloman's tolerances, N rails:
rail.seed and the next N - 1; default 16), and straight rails with a steady 1500-N side wind
(the paper's own reading of its analog computer's drift). Prints, per play, the peak beam
forces and the coast-phase dominant frequency of the front beam (mean and range over the
rails), and plots them beside the paper's trend: with growing play the front-beam force falls
and the rear-beam force rises (for the smaller plays, Fig. 15), and the dominant frequency
falls from the 15.9 cps of a sled without play (Fig. 16). No ROS: the runs are `sled sweep`'s.
"""

import argparse
import math
import sys

import numpy as np

PLAYS = np.linspace(0.2e-3, 1.6e-3, 8)  # m, equal inner and outer
PAPER_PLAYS = (0.0013 * 0.3048, 0.0026 * 0.3048, 0.0039 * 0.3048)  # the plays of its Fig. 11
WIND_N = 1500.0
RIGID_BODY_HZ = 15.9  # the paper's extrapolation of Fig. 16 to zero play


def sweep(config, seeds, **fixed):
    """{play: [(front peak, rear peak, front dominant Hz), ...] over the rails}."""
    from sled_ros.model import load_config
    from sled_ros.grids import run_grid
    base = {**load_config(config), **fixed}
    cases = [{'slipper.play_inner': p, 'slipper.play_outer': p, 'rail.seed': base['rail.seed'] + s}
             for p in PLAYS for s in range(seeds)]
    out = {}
    for case, row in zip(cases, run_grid(base, cases, model='lateral')):
        out.setdefault(case['slipper.play_inner'], []).append(
            (row['front_beam.peak'], row['rear_beam.peak'], row['front_beam.dominant_hz']))
    return out


def summary(values):
    """(mean, min, max) of the finite values, NaN if none (a sled that never touches)."""
    finite = [v for v in values if math.isfinite(v)]
    return (float(np.mean(finite)), min(finite), max(finite)) if finite else (math.nan,) * 3


def main():
    from sled_ros.ros_env import config_file
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seeds', type=int, default=16, help='rough rails per play (default 16)')
    parser.add_argument('--out', default='play_trend.png', help='the plot (default play_trend.png)')
    args = parser.parse_args()
    config = config_file()
    runs = {'rough rails': sweep(config, args.seeds),
            f'straight rails, {WIND_N:g}-N wind': sweep(config, 1, **{'rail.amplitude': 0.0, 'wind.force': WIND_N})}
    table = {}
    for label, result in runs.items():
        print(f'{label} ({len(next(iter(result.values())))} per play)')
        print('  play [mm]   front beam peak [kN]     rear beam peak [kN]      front beam dominant [Hz]')
        for play, rows in result.items():
            front, rear, hz = (summary([r[i] for r in rows]) for i in range(3))
            touched = sum(r[0] > 0 or r[1] > 0 for r in rows)
            table.setdefault(label, []).append((play, front, rear, hz))
            print(f'  {play * 1e3:8.2f}   {front[0] / 1e3:6.2f} [{front[1] / 1e3:5.2f}, {front[2] / 1e3:5.2f}]'
                  f'   {rear[0] / 1e3:6.2f} [{rear[1] / 1e3:5.2f}, {rear[2] / 1e3:5.2f}]'
                  f'   {hz[0]:6.2f} [{hz[1]:5.2f}, {hz[2]:5.2f}]   touching on {touched} of {len(rows)}')
    plot(table, args.out)
    print(f'plot: {args.out}')


def plot(table, path):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, (forces, freq) = plt.subplots(1, 2, figsize=(12, 4.5))
    styles = {'rough rails': '-', next(k for k in table if k != 'rough rails'): '--'}
    for label, rows in table.items():
        play = np.array([r[0] for r in rows]) * 1e3
        for k, (name, color) in enumerate((('front beam', 'C0'), ('rear beam', 'C3')), 1):
            mean, lo, hi = (np.array([r[k][j] for r in rows]) / 1e3 for j in range(3))
            forces.plot(play, mean, styles[label], color=color, marker='o', label=f'{name}, {label}')
            if label == 'rough rails':
                forces.fill_between(play, lo, hi, color=color, alpha=0.15)
        mean, lo, hi = (np.array([r[3][j] for r in rows]) for j in range(3))
        freq.plot(play, mean, styles[label], color='C2', marker='o', label=label)
        if label == 'rough rails':
            freq.fill_between(play, lo, hi, color='C2', alpha=0.15)
    freq.plot([0.0], [RIGID_BODY_HZ], 'k*', markersize=12, label='paper: 15.9 cps at zero play')
    for ax in (forces, freq):
        for p in PAPER_PLAYS:
            ax.axvline(p * 1e3, color='0.7', lw=0.8, zorder=0)
        ax.set_xlabel('slipper play, inner = outer [mm] (grey: the plays of the paper\'s Fig. 11)')
        ax.grid(alpha=0.3)
    forces.set_ylabel('peak beam force [kN]')
    forces.set_title("Fig. 15's trend (paper): front falls, rear rises with play", fontsize=10)
    freq.set_ylabel('front beam dominant frequency, coast [Hz]')
    freq.set_title("Fig. 16's trend (paper): falls with play from 15.9 cps", fontsize=10)
    forces.legend(fontsize=7)
    freq.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == '__main__':
    sys.exit(main())
