#!/usr/bin/env python3
"""Soak: the main job, `sled demo`, run again and again, alone and beside a busy loop on
every core.

    .venv/bin/python bench/soak.py [--runs N] [--quick]

Each run is `sled demo --json` in a process of its own with a deadline (--timeout, 60 s);
it completes when it exits 0 within the deadline with a complete bag of every sample of the
reference run (27 433). Prints, for each condition, completed/N, the median and the worst
wall time. Targets: every run completes, both ways (issue 9: 50 of 50), and a median of 7 s
alone and 12 s beside the loops (issue 21). DDS stays on loopback; each demo leases
a domain id of its own.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SAMPLES = 27433
MEDIAN_TARGET_S = {'alone': 7.0, 'busy': 12.0}  # issue 21: the demo's median, alone and beside the loops


def busy_loops(count: int) -> list[subprocess.Popen]:
    """One process spinning a core each (ended by the caller, by PID)."""
    return [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(count)]


def one_run(sled: str, out_dir: Path, timeout_s: float, env: dict) -> tuple[bool, float, str]:
    """(completed, wall time [s], why not)."""
    start = time.monotonic()
    proc = subprocess.Popen([sled, 'demo', '--json', '--out-dir', str(out_dir)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        from sled_ros.ros_env import end_processes
        end_processes(proc)
        return False, time.monotonic() - start, f'no end within {timeout_s:g} s'
    wall = time.monotonic() - start
    if proc.returncode != 0:
        return False, wall, f'exit {proc.returncode}: {(err.strip().splitlines() or ["(nothing)"])[-1]}'
    report = json.loads(out)
    if not report['complete'] or report['samples'] != SAMPLES:
        return False, wall, f'bag with {report["samples"]} samples, complete: {report["complete"]}'
    return True, wall, ''


def soak(label: str, runs: int, sled: str, root: Path, timeout_s: float, env: dict) -> list[tuple]:
    walls, failures = [], []
    for i in range(runs):
        ok, wall, why = one_run(sled, root / f'{label}_{i}', timeout_s, env)
        walls.append(wall)
        if not ok:
            failures.append(why)
            print(f'  {label} run {i + 1}: FAILED after {wall:.1f} s: {why}', file=sys.stderr, flush=True)
        elif (i + 1) % 10 == 0 or i + 1 == runs:
            print(f'  {label}: {i + 1} of {runs} runs, {len(failures)} failed', file=sys.stderr, flush=True)
    done = runs - len(failures)
    target = MEDIAN_TARGET_S['alone' if label == 'alone' else 'busy']
    median, worst = statistics.median(walls), max(walls)
    rows = [(f'{label}: demo runs completed', f'{done} of {runs}', f'{runs} of {runs}', done == runs),
            (f'{label}: wall time a run', f'median {median:.1f} s, worst {worst:.1f} s',
             f'median <= {target:g} s', median <= target)]
    return rows


def main():
    from sled_ros import ros_env
    from sled_ros.bench_lines import print_figures
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--runs', type=int, default=50, help='runs per condition (default 50)')
    parser.add_argument('--quick', action='store_true', help='5 runs per condition')
    parser.add_argument('--timeout', type=float, default=60.0, help='deadline of one run [s] (default 60)')
    args = parser.parse_args()
    runs = 5 if args.quick else args.runs
    if runs < 1:
        parser.error('--runs must be at least 1')
    sled = str(Path(sys.executable).with_name('sled'))
    env = dict(os.environ)
    ros_env.keep_dds_local(env)
    cores = os.cpu_count() or 1
    rows = []
    with tempfile.TemporaryDirectory(prefix='sled_soak_') as tmp, ros_env.DomainLease() as domain:
        env.setdefault('ROS_DOMAIN_ID', str(domain))  # each demo leases its own besides
        print(f'sled_ros soak: {runs} runs alone, {runs} beside {cores} busy loops; DDS on loopback', flush=True)
        rows += soak('alone', runs, sled, Path(tmp), args.timeout, env)
        loops = busy_loops(cores)
        try:
            rows += soak(f'beside {cores} busy loops', runs, sled, Path(tmp), args.timeout, env)
        finally:
            for loop in loops:  # nothing to close cleanly: SIGKILL
                loop.kill()
                loop.wait()
    print_figures(rows)


if __name__ == '__main__':
    main()
