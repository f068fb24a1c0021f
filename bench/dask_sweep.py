#!/usr/bin/env python3
"""A sweep on Dask against the local pool: the same 10^4 cases, cases per second.

    .venv/bin/python bench/dask_sweep.py [--parts N]

As users run them: `sled sweep` of the reference configuration, lateral model, over play x
front stiffness x yaw damping (25 x 20 x 20 = 10^4 cases, the paper's trade study, about
25 ms a case here), once on the local pool (this machine's cores) and once with --scheduler on a
Dask cluster of this machine's cores, started with `dask scheduler` and `dask worker
--nworkers N --nthreads 1` before the clock starts, as a real one would be running already,
and stopped before the pool runs (idle, it takes ~10 % of a core). The clock is the wall time
of the whole `sled sweep` command, start-up, CSV and plots included, for both. The grid goes in
--parts sweeps of 2000 cases (five plays each), pool and Dask in turn, so that a slow period of
this shared machine (whose speed moves by 20 % from one minute to the next) weighs on both;
the rates are the 10^4 cases over each engine's total time. Target: Dask reaches at least 0.9
of the pool's cases per second. Both CSVs must be the same, byte for byte. No ROS.
"""

import argparse
import contextlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BIN = Path(sys.executable).parent
PLAYS = np.linspace(1e-4, 1.2e-3, 25)  # x 20 stiffnesses x 20 yaw dampings = 10^4 cases
OTHER_AXES = ['--set', 'slipper.front.stiffness=5e5:5e6:20', '--set', 'aero.c_n_r=-0.3:0:20']
CASES = len(PLAYS) * 20 * 20


def sweep(config: Path, out: Path, plays, *extra) -> float:
    """Wall time of one `sled sweep` of these plays [s]."""
    start = time.perf_counter()
    values = ','.join(repr(float(v)) for v in plays)
    subprocess.run([sys.executable, '-P', '-m', 'sled_ros.cli', 'sweep', '--config', str(config), '--model', 'lateral',
                    '--set', f'slipper.play_inner,slipper.play_outer={values}', *OTHER_AXES, '--out', str(out), *extra],
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


@contextlib.contextmanager
def local_cluster(tmp: Path, cores: int, name: str = 'cluster'):
    """A Dask cluster of this machine's cores (`dask scheduler` and `dask worker`, processes of
    one thread each, on 127.0.0.1), ended on exit; yields the scheduler's address."""
    from distributed import Client

    from sled_ros.ros_env import end_processes
    info = tmp / f'{name}_scheduler.json'
    scheduler = subprocess.Popen([BIN / 'dask', 'scheduler', '--host', '127.0.0.1', '--port', '0', '--no-dashboard',
                                  '--scheduler-file', info], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers = None
    try:
        deadline = time.monotonic() + 60
        while not (info.exists() and info.stat().st_size):
            if time.monotonic() > deadline:
                raise RuntimeError('the Dask scheduler did not start')
            time.sleep(0.1)
        address = json.loads(info.read_text())['address']
        workers = subprocess.Popen([BIN / 'dask', 'worker', address, '--nworkers', str(cores), '--nthreads', '1',
                                    '--no-dashboard'], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        with Client(address, timeout='30s', set_as_default=False) as client:
            client.wait_for_workers(cores, timeout=60)
        yield address
    finally:
        end_processes(*[p for p in (workers, scheduler) if p])


def on_cluster(config: Path, out: Path, plays, tmp: Path, cores: int) -> float:
    with local_cluster(tmp, cores, out.stem) as address:
        return sweep(config, out, plays, '--scheduler', address)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--parts', type=int, default=5, help='the grid in this many sweeps, pool and Dask in turn')
    args = parser.parse_args(argv)
    from sled_ros.bench_lines import print_figures
    from sled_ros.ros_env import config_file
    config = config_file()
    cores = os.cpu_count() or 1
    print(f'sled_ros Dask sweep benchmark: {CASES} cases, lateral model, {cores} cores, in {args.parts} parts', flush=True)
    pool_s = dask_s = 0.0
    same = True
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for i, plays in enumerate(np.array_split(PLAYS, args.parts)):
            pool_s += sweep(config, tmp / f'pool{i}.csv', plays)
            dask_s += on_cluster(config, tmp / f'dask{i}.csv', plays, tmp, cores)
            same = same and (tmp / f'pool{i}.csv').read_bytes() == (tmp / f'dask{i}.csv').read_bytes()
            print(f'  part {i + 1}: pool {pool_s:.1f} s, Dask {dask_s:.1f} s so far', flush=True)
    pool_rate, dask_rate = CASES / pool_s, CASES / dask_s
    rows = [
        (f'sled sweep on the local pool, {cores} processes', f'{pool_rate:.1f} cases/s ({pool_s:.1f} s)', '(reference)',
         None),
        (f'sled sweep --scheduler, a Dask cluster of {cores} workers',
         f'{dask_rate:.1f} cases/s ({dask_s:.1f} s): {dask_rate / pool_rate:.2f} of the pool',
         '>= 0.9 of the pool', dask_rate >= 0.9 * pool_rate),
        ('the same CSV both ways', 'yes' if same else 'NO', 'yes', same),
    ]
    print_figures(rows)
    return 0


if __name__ == '__main__':
    sys.exit(main())
