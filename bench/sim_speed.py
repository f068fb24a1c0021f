#!/usr/bin/env python3
"""Integrator speed: the reference run, first-call warm-up, and a 1000-case design grid.

    .venv/bin/python bench/sim_speed.py [--quick]

Prints its figures against the targets of issue 2:
  reference 27.43-s run  >= 1000 x real time (<= 27 ms once warm)
  first-call warm-up     <= 3 s
  1000-case grid         <= 30 s on all cores (play x beam stiffness x yaw damping)
and, side by side in the same process, a straightforward scipy.integrate.solve_ivp (RK45,
rtol 1e-8) integration of the same lateral equations. Wall-clock figures on a shared machine
vary from run to run: the minimum and the median of repeated runs are both shown.
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
REFERENCE = REPO / 'config' / 'holloman_1961.yaml'


def fresh_process_first_call(cache_dir: str | None) -> tuple[float, float]:
    """(import s, first call s) in a new interpreter; cache_dir: an empty numba cache (cold)."""
    code = ('import time; t0 = time.perf_counter(); from sled_ros.model import Simulation, load_config; '
            f't1 = time.perf_counter(); Simulation(load_config({str(REFERENCE)!r})).advance(10); '
            't2 = time.perf_counter(); print(t1 - t0, t2 - t1)')
    env = dict(os.environ)
    if cache_dir:
        env['NUMBA_CACHE_DIR'] = cache_dir
    out = subprocess.run([sys.executable, '-P', '-c', code], capture_output=True, text=True, env=env, check=True)
    imp, first = (float(v) for v in out.stdout.split())
    return imp, first


def timed_runs(cfg, model, repeats):
    from sled_ros.model import Simulation
    times = []
    for _ in range(repeats):
        sim = Simulation(cfg, model=model)
        start = time.perf_counter()
        block = sim.run()
        times.append(time.perf_counter() - start)
    return np.array(times), sim, block


def solve_ivp_run(cfg):
    from scipy.integrate import solve_ivp

    from sled_ros.model import Simulation
    from sled_ros.model.dynamics import reference_lateral_rhs
    sim = Simulation(cfg, model='lateral')
    t_eval = np.arange(sim.n_samples) / sim.rate_hz
    start = time.perf_counter()
    # max_step: the output interval. Without it RK45 strides over the rail's first contacts
    # (the state is still exactly zero there, so its error estimate sees nothing).
    sol = solve_ivp(reference_lateral_rhs(sim), (0.0, t_eval[-1]), sim.lateral_state.copy(), method='RK45',
                    rtol=1e-8, atol=1e-12, t_eval=t_eval, max_step=1.0 / sim.rate_hz)
    return time.perf_counter() - start, sol


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--quick', action='store_true', help='a 100-case grid and no solve_ivp run')
    args = parser.parse_args()

    from sled_ros.model import load_config
    from sled_ros.model.units import LB_PER_FT
    from sled_ros.grids import Axis, grid, run_grid
    cfg = load_config(REFERENCE)
    duration = 27.43

    print('sled_ros integrator benchmark (bench/sim_speed.py)')
    print(f'machine: {os.cpu_count()} cores, Python {sys.version.split()[0]}')
    rows = []

    imp, first = fresh_process_first_call(None)
    rows.append(('first call, on-disk cache (as installed)', f'{first:.2f} s', '<= 3 s', first <= 3))
    with tempfile.TemporaryDirectory() as cold:
        _, first_cold = fresh_process_first_call(cold)
    rows.append(('first call, cold compile (empty cache)', f'{first_cold:.2f} s', '(info)', None))
    rows.append(('import sled_ros.model', f'{imp:.2f} s', '(info)', None))

    for model in ('both', 'lateral'):
        times, sim, _ = timed_runs(cfg, model, 15)
        label = f'reference run, model {model} ({sim.n_samples} samples)'
        best, median = times.min(), np.median(times)
        rows.append((label, f'{best * 1e3:.1f} ms min, {median * 1e3:.1f} ms median: '
                     f'{duration / best:.0f} x / {duration / median:.0f} x real time',
                     '<= 27 ms' if model == 'both' else '(info)', best <= 0.027 if model == 'both' else None))

    if not args.quick:
        wall, sol = solve_ivp_run(cfg)
        rows.append(('solve_ivp RK45 rtol 1e-8, same lateral equations',
                     f'{wall:.1f} s: {duration / wall:.2f} x real time ({sol.nfev} evaluations)', '(comparison)', None))
        _, _, ours = timed_runs(cfg, 'lateral', 1)
        first = np.argmax(np.abs(ours['y']) > 0)  # where the rails first push the sled
        window = slice(first, first + 300)
        agree = np.abs(ours['y'][window] - sol.y[0][window]).max() / np.abs(sol.y[0][window]).max()
        rows.append(('  agreement over 0.3 s after the first contact', f'{agree:.1e} of peak |y| '
                     '(later the rough-rail motion is chaotic: docs/model.md)', '(info)', None))

    n_axis = 5 if args.quick else 10
    axes = [Axis('slipper.play_inner', tuple(np.linspace(0.0, 1.2e-3, n_axis))),
            Axis('slipper.front.stiffness', tuple(np.geomspace(1e4, 1e6, n_axis) * LB_PER_FT / 2)),
            Axis('aero.c_n_r', tuple(np.linspace(-0.3, 0.0, n_axis)))]
    cases = grid(axes)
    for case in cases:  # symmetric play, rear beams twice as stiff as the front (the paper's sleds)
        case['slipper.play_outer'] = case['slipper.play_inner']
        case['slipper.rear.stiffness'] = 2 * case['slipper.front.stiffness']
    start = time.perf_counter()
    results = list(run_grid(cfg, cases, model='lateral'))
    wall = time.perf_counter() - start
    diverged = sum(r['status'] == 'diverged' for r in results)
    target = 30.0 * len(cases) / 1000
    rows.append((f'{len(cases)}-case grid (play x stiffness x c_n_r), {os.cpu_count()} processes',
                 f'{wall:.1f} s ({wall / len(cases) * 1e3:.1f} ms a case; {diverged} diverged)',
                 f'<= {target:.0f} s', wall <= target))

    from sled_ros.bench_lines import print_figures
    print_figures(rows)


if __name__ == '__main__':
    main()
