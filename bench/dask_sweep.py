#!/usr/bin/env python3
"""A sweep on Dask against the local pool: the same 10^4 cases, cases per second.

    .venv/bin/python bench/dask_sweep.py [--cases N]

The grid: play x front stiffness x yaw damping of the reference configuration, lateral model
(the paper's trade study; about 12 ms a case). Once on the local process pool (`sled sweep`
without --scheduler), once on a Dask LocalCluster of this machine's cores (one worker process
of one thread a core, as `dask worker --nworkers N --nthreads 1` makes them), each through
sled_ros.sweep.run_grid as `sled sweep` calls it, in turn for --rounds rounds (the best of
each counts: this shared machine has slow periods). The cluster is started before the clock
starts, as a real one would be running already; its workers load the compiled integrator on
their first batch, inside the first round, as the pool's do in every round. Target: Dask
reaches at least 0.9 of the pool's cases per second. Both give the same rows (checked).
No ROS.
"""

import argparse
import os
import sys
import time

import numpy as np


def grid_cases(n: int):
    """n cases (n // 400 plays x 20 stiffnesses x 20 yaw dampings; 10^4: 25 x 20 x 20)."""
    from sled_ros.sweep import Axis, grid
    axes = [Axis('slipper.play_inner', tuple(np.linspace(1e-4, 1.2e-3, max(1, n // 400))),
                 ('slipper.play_inner', 'slipper.play_outer')),
            Axis('slipper.front.stiffness', tuple(np.geomspace(5e5, 5e6, 20))),
            Axis('aero.c_n_r', tuple(np.linspace(-0.3, 0.0, 20)))]
    return grid(axes)


def timed(cfg, cases, **where):
    from sled_ros.sweep import run_grid
    start = time.perf_counter()
    rows = list(run_grid(cfg, cases, model='lateral', **where))
    return time.perf_counter() - start, rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--cases', type=int, default=10_000)
    parser.add_argument('--rounds', type=int, default=2, help='pool and Dask in turn, this many times each')
    args = parser.parse_args(argv)
    from distributed import LocalCluster

    from sled_ros.figures import print_figures
    from sled_ros.model.parameters import load_config
    from sled_ros.ros_env import config_file
    cfg = load_config(config_file())
    cases = grid_cases(args.cases)
    cores = os.cpu_count() or 1
    print(f'sled_ros Dask sweep benchmark: {len(cases)} cases, lateral model, {cores} cores, {args.rounds} rounds',
          flush=True)
    pool_s, dask_s, same = [], [], True
    with LocalCluster(n_workers=cores, threads_per_worker=1, processes=True, dashboard_address=None,
                      host='127.0.0.1') as cluster:
        for i in range(args.rounds):  # in turn: a slow period of this shared machine weighs on both
            seconds, pool_rows = timed(cfg, cases, workers=cores)
            pool_s.append(seconds)
            seconds, dask_rows = timed(cfg, cases, scheduler=cluster.scheduler_address)
            dask_s.append(seconds)
            same = same and repr(pool_rows) == repr(dask_rows)  # repr: a NaN equals itself
            print(f'  round {i + 1}: pool {len(cases) / pool_s[-1]:.1f}, Dask {len(cases) / dask_s[-1]:.1f} cases/s',
                  flush=True)
    pool_rate, dask_rate = len(cases) / min(pool_s), len(cases) / min(dask_s)
    rows = [
        (f'local pool, {cores} processes (best round)', f'{pool_rate:.1f} cases/s ({min(pool_s):.1f} s)', '(reference)',
         None),
        (f'Dask LocalCluster, {cores} workers (best round)',
         f'{dask_rate:.1f} cases/s ({min(dask_s):.1f} s): {dask_rate / pool_rate:.2f} of the pool',
         '>= 0.9 of the pool', dask_rate >= 0.9 * pool_rate),
        ('the same rows both ways', 'yes' if same else 'NO', 'yes', same),
    ]
    print_figures(rows)
    return 0


if __name__ == '__main__':
    sys.exit(main())
