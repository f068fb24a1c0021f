#!/usr/bin/env python3
"""How promptly things stop and start again: a signalled command, and a player's seek.

    .venv/bin/python bench/interrupt.py [--quick]

Prints:
  SIGTERM to `sled sweep` (300 cases, two workers) and Ctrl-C to `sled identify`'s process
    group (the reference bag, two workers), each mid-work: the time from the signal until the
    command and every process of its session have ended (target <= 2 s: docs/interface.md);
  a seek in the 1-kHz reference run of `sled run` (60 MB) and in a 5-kHz one (300 MB, not with
    --quick): the time from asking for a message at an offset until it comes out of the
    player's read-ahead, worst of offsets 0, 13.7 and 26 s (target <= 0.25 s: /clock does not
    stand still after a seek).
DDS stays on loopback, on a domain id of this run's own.
"""

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
CONFIG = REPO / 'config' / 'holloman_1961.yaml'


def session_alive(sid: int) -> bool:
    """A process of session `sid` is still running (zombies are not)."""
    for pid in filter(str.isdigit, os.listdir('/proc')):
        try:
            with open(f'/proc/{pid}/stat') as handle:
                fields = handle.read().rsplit(')', 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == sid and fields[0] != 'Z':
            return True
    return False


def signalled(args: list, signum: int, group: bool, after_s: float) -> float:
    """Seconds from the signal, `after_s` into `sled ARGS`, until its whole session has ended."""
    proc = subprocess.Popen([sys.executable, '-P', '-m', 'sled_ros.cli', *map(str, args)], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(after_s)
        assert proc.poll() is None, 'it was over before the signal'
        began = time.monotonic()
        (os.killpg if group else os.kill)(proc.pid, signum)
        proc.wait(timeout=60)
        while session_alive(proc.pid):
            time.sleep(0.002)
        return time.monotonic() - began
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def worst_seek(bag: Path) -> float:
    from sled_ros.bag.playback import ALL, Playback, ReadAhead
    playback = Playback(bag, list(ALL), 0.0)
    worst = 0.0
    for offset in (0.0, 13.7, 26.0):
        began = time.perf_counter()
        with ReadAhead(playback.messages(offset)) as messages:
            next(iter(messages))
            worst = max(worst, time.perf_counter() - began)
    return worst


def main():
    from sled_ros import api, ros_env
    from sled_ros.bench_lines import print_figures
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--quick', action='store_true', help='the 1-kHz seek only')
    args = parser.parse_args()
    ros_env.keep_dds_local()
    rows = []
    with tempfile.TemporaryDirectory() as tmp, ros_env.DomainLease() as domain:
        os.environ['ROS_DOMAIN_ID'] = str(domain)
        tmp = Path(tmp)
        sweep = ['sweep', '--config', CONFIG, '--model', 'lateral', '--set', 'slipper.play_inner=1e-4:1.2e-3:300',
                 '--workers', '2', '--out', tmp / 's.csv']
        took = signalled(sweep, signal.SIGTERM, False, 4.0)
        rows.append(('SIGTERM to a sweep: ended with its pool', f'{took:.3f} s', '<= 2 s', took <= 2.0))
        identify = ['identify', REPO / 'bags' / 'reference', '--config', CONFIG, '--workers', '2']
        took = signalled(identify, signal.SIGINT, True, 5.0)
        rows.append(('Ctrl-C to an identification: ended with its pool', f'{took:.3f} s', '<= 2 s', took <= 2.0))
        for rate in (1000.0,) if args.quick else (1000.0, 5000.0):
            bag = tmp / f'run_{rate:.0f}'
            api.run(CONFIG, bag, rate_hz=rate)
            seek = worst_seek(bag)
            rows.append((f'a seek, {rate:g}-Hz reference run: its first message', f'{seek:.3f} s', '<= 0.25 s',
                         seek <= 0.25))
    print_figures(rows)


if __name__ == '__main__':
    main()
