#!/usr/bin/env python3
"""Real time on a busy machine: the simulator at time_scale 1 with the recorder and the analyzer
in processes of their own, beside 0, 1 and 2 busy loops per core.

    .venv/bin/python bench/realtime.py [--quick]

Prints, per load: the samples in the recorder's bag over the samples published, on every
sample topic (read back with the `mcap` package, not the project's reader; target 1.0 with up
to one busy loop per core, /clock excepted: best effort by design), the gaps the recorder
reported in the bag, and the largest publication lateness the simulator saw. Then the time from
starting the simulator's executable to its first sample (target <= 1.5 s with the
ahead-of-time integrator built). --quick: the quiet case alone. The reference run (27.43 s)
each time; DDS stays on loopback, on a leased domain id.
"""

import argparse
import json
import os
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BUSY = 'import signal\nsignal.signal(signal.SIGINT, signal.SIG_DFL)\nwhile True: pass'  # ends quietly


def read_bag(path: Path) -> tuple[dict[str, list[int]], dict]:
    """Every sample topic's stamps and the bag's custom data, with the mcap package alone."""
    import yaml
    from mcap.reader import make_reader
    stamps: dict[str, list[int]] = {}
    for file in sorted(path.glob('*.mcap')):
        with open(file, 'rb') as handle:
            for _, channel, message in make_reader(handle).iter_messages():
                if channel.topic.startswith('/sled/imu/') or channel.topic in ('/sled/odom', '/sled/accel',
                                                                                '/sled/slippers', '/clock'):
                    sec, nanosec = struct.unpack_from('<iI', message.data, 4)
                    stamps.setdefault(channel.topic, []).append(sec * 1_000_000_000 + nanosec)
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return stamps, info.get('custom_data') or {}


def run_case(busy_per_core: int, domain: int, root: Path) -> dict:
    from sled_ros import ros_env
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    bag = root / f'busy{busy_per_core}'
    node = [sys.executable, '-P', '-m']
    busy = [subprocess.Popen([sys.executable, '-c', BUSY]) for _ in range(busy_per_core * os.cpu_count())]
    status = root / f'status{busy_per_core}.json'
    recorder = subprocess.Popen(node + ['sled_ros.nodes.recorder', '--ros-args', '-p', f'output:={bag}'], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    analyzer = subprocess.Popen(node + ['sled_ros.nodes.analyzer'], env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
    watcher = subprocess.Popen([sys.executable, '-P', __file__, '--watch', str(status)], env=env)
    procs = [recorder, analyzer, watcher]
    try:
        time.sleep(3.0)  # the recorder and the analyzer subscribed: the simulator waits for two
        started = time.time_ns()
        sim = subprocess.Popen(node + ['sled_ros.nodes.simulator', '--ros-args', '-p', 'min_subscribers:=2',
                                       '-p', 'config_wait_s:=0.0'], env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        procs.append(sim)
        watcher.wait(timeout=120)
        deadline = time.monotonic() + 60
        while not (bag / 'metadata.yaml').exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        time.sleep(0.5)
    finally:
        ros_env.end_processes(*reversed(procs), *busy)
    result = json.loads(status.read_text())
    stamps, custom = read_bag(bag)
    first_ms = (int(result['wall_start_ns']) - started) / 1e6 if result.get('wall_start_ns') else float('nan')
    return {'stamps': stamps, 'custom': custom, 'status': result, 'first_ms': first_ms}


def watch(out: str) -> None:
    """The watcher process: the simulator's statuses until its run ends (its last values kept)."""
    import rclpy

    from sled_ros import ros_env
    from sled_ros.nodes import wiring
    from sled_ros.nodes.spinner import Spinner
    from sled_ros.telemetry import topics
    ros_env.use_project_dds_profile()
    rclpy.init()
    node = rclpy.create_node('bench_realtime_watcher')
    seen: dict = {}

    def on_status(msg):
        for status in msg.status:
            if status.name == topics.SIMULATOR:
                values = {kv.key: kv.value for kv in status.values}
                if values.get('run_id'):
                    seen.update(values)

    node.create_subscription(wiring.message_type(topics.DIAGNOSTICS), topics.DIAGNOSTICS, on_status,
                             wiring.subscriber_qos(topics.DIAGNOSTICS))
    spinner = Spinner(rclpy.get_default_context(), [node]).start()
    deadline = time.monotonic() + 110
    while seen.get('state') not in ('finished', 'diverged') and time.monotonic() < deadline:
        time.sleep(0.05)
    spinner.shutdown()
    Path(out).write_text(json.dumps(seen))
    node.destroy_node()
    rclpy.shutdown()


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--quick', action='store_true', help='the quiet machine only')
    parser.add_argument('--watch', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.watch:
        return watch(args.watch)
    from sled_ros import ros_env
    from sled_ros.bench_lines import print_figures
    from sled_ros.telemetry import topics
    ros_env.keep_dds_local()
    ros_env.use_project_dds_profile()
    rows = []
    with ros_env.DomainLease() as domain, tempfile.TemporaryDirectory() as tmp:
        print(f'sled_ros real-time benchmark (bench/realtime.py), domain {domain}, loopback only')
        for busy in (0,) if args.quick else (0, 1, 2):
            case = run_case(busy, domain, Path(tmp))
            published = round(float(case['status']['last_t_s']) * 1000) + 1  # the reference run: 1 kHz
            recorded = {t: len(s) for t, s in case['stamps'].items() if t != topics.CLOCK}
            worst = min(recorded, key=recorded.get)
            share = recorded[worst] / published
            gaps = json.loads(case['custom'].get(topics.GAPS_KEY, '{}'))
            missing = sum(g['missing'] for g in gaps.values())
            label = f'{busy} busy loop{"s" if busy != 1 else ""} per core'
            rows += [(f'{label}: recorded / published', f'{share:.4f} (fewest: {worst}, {recorded[worst]} of '
                      f'{published}; /clock {len(case["stamps"].get(topics.CLOCK, []))})',
                      '1.0' if busy <= 1 else '(info)', share == 1.0 if busy <= 1 else None),
                     ('  gaps the bag reports', f'{missing} samples missing ({len(gaps)} topics checked)',
                      'equal to what is missing', missing == sum(published - n for n in recorded.values())),
                     ('  largest publication lateness', f'{float(case["status"].get("late_max_ms", "nan")):.1f} ms',
                      '(info)', None)]
            if busy == 0:
                first = case['first_ms']
                rows.append(('start to first sample (quiet)', f'{first / 1e3:.2f} s', '<= 1.5 s', first <= 1500))
    print_figures(rows)


if __name__ == '__main__':
    main()
