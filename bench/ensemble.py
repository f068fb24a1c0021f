#!/usr/bin/env python3
"""An ensemble of 100 reference runs on the local pool and on Dask: runs per second, and the
ratio to one run's integration.

    .venv/bin/python bench/ensemble.py [--quick]

As users run it: `sled ensemble --config config/holloman_1961.yaml -n 100` (both models, the
default perturbation), its wall time start to exit (spawning the pool, the summary's
intervals, the CSV), on this machine's pool, then with --scheduler on a Dask cluster of this
machine's cores started beforehand (bench/dask_sweep.py's local_cluster), in turn, three
times each (--quick: once); the median of each. One run's integration: `Simulation.run()` of
the reference configuration in this process, the median of 7. Targets: 100 runs in <= 10 s
on the pool; Dask at >= 0.8 of the pool's runs per second; the same CSV both ways. The
stations' spectra (issue 46): the pool's ensemble with them (the default) against the same
with --no-spectra, in turn: at most 1.5x. No ROS.
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from dask_sweep import local_cluster  # noqa: E402

RUNS = 100


def ensemble(config: Path, out: Path, *extra) -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, '-P', '-m', 'sled_ros.cli', 'ensemble', '--config', str(config), '-n', str(RUNS),
                    '--out', str(out), *extra], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def one_run_s(config: Path) -> float:
    from sled_ros.model.parameter_files import load_config
    from sled_ros.model.simulation import Simulation
    cfg = load_config(config)
    Simulation(cfg).run()  # loads the integrator
    times = []
    for _ in range(7):
        sim = Simulation(cfg)
        start = time.perf_counter()
        sim.run()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='once each instead of three times')
    args = parser.parse_args(argv)
    from sled_ros.bench_lines import print_figures
    from sled_ros.ros_env import config_file
    config = config_file()
    cores = os.cpu_count() or 1
    repeats = 1 if args.quick else 3
    print(f'sled_ros ensemble benchmark: {RUNS} reference runs, {cores} cores, {repeats} times each', flush=True)
    pool, dask, bare = [], [], []
    same = True
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        with local_cluster(tmp, cores) as address:
            for i in range(repeats):
                pool.append(ensemble(config, tmp / f'pool{i}'))
                dask.append(ensemble(config, tmp / f'dask{i}', '--scheduler', address))
                same = same and (tmp / f'pool{i}' / 'runs.csv').read_bytes() == (tmp / f'dask{i}' / 'runs.csv').read_bytes()
                bare.append(ensemble(config, tmp / f'bare{i}', '--no-spectra'))
                print(f'  {i + 1}: pool {pool[-1]:.2f} s, Dask {dask[-1]:.2f} s, pool without spectra {bare[-1]:.2f} s',
                      flush=True)
    single = one_run_s(config)
    pool_s, dask_s = statistics.median(pool), statistics.median(dask)
    rows = [
        (f'sled ensemble -n {RUNS} on the local pool, {cores} processes',
         f'{pool_s:.2f} s: {RUNS / pool_s:.1f} runs/s, {pool_s / (RUNS * single):.2f} x {RUNS} runs\' integration',
         '<= 10 s', pool_s <= 10.0),
        ('one reference run integrated', f'{single * 1e3:.1f} ms', '(info)', None),
        (f'the same --scheduler, a Dask cluster of {cores} workers',
         f'{dask_s:.2f} s: {RUNS / dask_s:.1f} runs/s, {pool_s / dask_s:.2f} of the pool', '>= 0.8 of the pool',
         pool_s / dask_s >= 0.8),
        ('the same CSV both ways', 'yes' if same else 'NO', 'yes', same),
        ('the stations\' spectra: the pool\'s ensemble with them against --no-spectra',
         f'{pool_s / statistics.median(bare):.2f} x ({statistics.median(bare):.2f} s without)', '<= 1.5 x',
         pool_s / statistics.median(bare) <= 1.5),
    ]
    print_figures(rows)
    return 0


if __name__ == '__main__':
    sys.exit(main())
