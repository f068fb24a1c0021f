#!/usr/bin/env python3
"""Every benchmark of bench/, one table of its figures against their targets.

    .venv/bin/python bench/run_all.py [--markdown] [--quick]

Runs each bench/*.py (but this one) in a process of its own, with DDS on loopback, and
gathers the figure lines each prints (the format of sled_ros.bench_lines).
"""

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main():
    from sled_ros.bench_lines import markdown, parse_figures
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--markdown', action='store_true', help='print the table as markdown (for docs/performance.md)')
    parser.add_argument('--quick', action='store_true', help='pass --quick to the benchmarks that have it')
    args = parser.parse_args()
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    rows, failed = [], []
    for bench in sorted(p for p in HERE.glob('*.py') if p.name != Path(__file__).name):
        start = time.monotonic()
        extra = ['--quick'] if args.quick and '--quick' in bench.read_text() else []
        print(f'running {bench.name} ...', file=sys.stderr, flush=True)
        done = subprocess.run([sys.executable, '-P', str(bench), *extra], capture_output=True, text=True, env=env)
        if done.returncode != 0:
            failed.append((bench.name, done.stderr.strip().splitlines()[-1:] or ['(no output)']))
            continue
        rows += [(bench.stem, *figure) for figure in parse_figures(done.stdout)]
        print(f'  {bench.name}: {time.monotonic() - start:.0f} s', file=sys.stderr)
    if args.markdown:
        print(markdown(rows))
    else:
        widths = [max(len(r[i]) for r in rows) for i in range(2)] if rows else [0, 0]
        for bench, name, figure, target, verdict in rows:
            print(f'{bench:<{widths[0]}}  {name:<{widths[1]}}  {figure}  [target {target}]  {verdict}')
    for name, tail in failed:
        print(f'{name}: FAILED: {tail[0]}')
    missed = sum(r[4] == 'MISSED' for r in rows)
    print(f'\n{len(rows)} figures, {sum(r[4] == "met" for r in rows)} targets met, {missed} missed'
          + (f', {len(failed)} benchmarks failed' if failed else ''), file=sys.stderr)
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
