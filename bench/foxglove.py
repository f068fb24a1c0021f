#!/usr/bin/env python3
"""The foxglove node at 1 kHz: does a Foxglove client get every sample, at what CPU cost?

    .venv/bin/python bench/foxglove.py

Three processes, as a user runs them: the simulator (the reference run, 27 433 samples, in
real time: 1 kHz on each of the four sample topics), the foxglove node, and here a client of
the Foxglove WebSocket protocol (test/foxglove_client.py) subscribed to the four sample
topics. Prints what the client received of each (target: all of the three reliable topics;
/clock is best effort) and the foxglove node's CPU time over the run's wall time (target: at
most 30 % of one core). DDS stays on loopback, on a domain id leased for the run.
"""

import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))  # the protocol client
sys.path.insert(0, str(Path(__file__).resolve().parent))  # (-P leaves bench/ off the path)

from stream import cpu_seconds  # noqa: E402 - bench/stream.py

SAMPLES = 27433
TOPICS = ['/sled/odom', '/sled/accel', '/sled/slippers', '/clock']


def server_port(proc, timeout_s: float = 30.0) -> int:
    """The port the foxglove node says it serves on (it was started with port 0)."""
    found, lines = [], []

    def read():
        for line in proc.stderr:
            lines.append(line)
            match = re.search(r'ws://127\.0\.0\.1:(\d+)', line)
            if match and not found:
                found.append(int(match.group(1)))
    threading.Thread(target=read, daemon=True).start()
    deadline = time.monotonic() + timeout_s
    while not found:
        if time.monotonic() > deadline or proc.poll() is not None:
            raise RuntimeError('the foxglove node did not start: ' + ''.join(lines[-5:]))
        time.sleep(0.05)
    return found[0]


def main() -> int:
    from foxglove_client import FoxgloveClient

    from sled_ros import ros_env
    from sled_ros.bench_lines import print_figures
    ros_env.keep_dds_local()
    with ros_env.DomainLease() as domain:
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
        print(f'sled_ros Foxglove benchmark (bench/foxglove.py), domain {domain}, loopback only', flush=True)
        fox = subprocess.Popen([sys.executable, '-P', '-m', 'sled_ros.nodes.foxglove', '--ros-args', '-p', 'port:=0'],
                               env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        sim = client = None
        try:
            client = FoxgloveClient(f'ws://127.0.0.1:{server_port(fox)}')
            client.wait_for_channels(TOPICS)
            client.subscribe(TOPICS)
            sim = subprocess.Popen([sys.executable, '-P', '-m', 'sled_ros.nodes.simulator', '--ros-args',
                                    '-p', 'time_scale:=1.0', '-p', 'min_subscribers:=1', '-p', 'config_wait_s:=0.0'],
                                   env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            slippers = client.received['/sled/slippers']
            deadline = time.monotonic() + 120
            while not slippers and time.monotonic() < deadline:
                time.sleep(0.001)
            cpu0, wall0 = cpu_seconds(fox.pid), time.monotonic()
            last, quiet_since = -1, time.monotonic()
            while time.monotonic() < deadline:  # until the stream has been quiet for 2 s
                if len(slippers) != last:
                    last, quiet_since = len(slippers), time.monotonic()
                elif time.monotonic() - quiet_since > 2.0:
                    break
                time.sleep(0.05)
            cpu, wall = cpu_seconds(fox.pid) - cpu0, quiet_since - wall0
        finally:
            if client:
                client.close()
            ros_env.end_processes(*[p for p in (sim, fox) if p])
    counts = {topic: len(client.received[topic]) for topic in TOPICS}
    reliable_all = all(counts[t] == SAMPLES for t in TOPICS[:3])
    share = cpu / wall
    rows = [
        ('client received, odom / accel / slippers', ' / '.join(f'{counts[t]}' for t in TOPICS[:3]) + f' of {SAMPLES}',
         'all', reliable_all),
        ('client received, /clock (best effort)', f'{counts["/clock"]} of {SAMPLES}', '(info)', None),
        ('foxglove node CPU while streaming 4 x 1 kHz', f'{100 * share:.1f} % of one core ({cpu:.2f} s in {wall:.1f} s)',
         '<= 30 %', share <= 0.30),
    ]
    print_figures(rows)
    return 0


if __name__ == '__main__':
    sys.exit(main())
