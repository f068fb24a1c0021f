#!/usr/bin/env python3
"""Start order: how long a new process takes to match a subscriber that is already running.

    .venv/bin/python bench/discovery.py [--quick] [--starts N]

A subscriber of /sled/slippers runs in this process (the recorder's QoS); N times a new
process starts, makes the simulator's /sled/slippers publisher and notes when it matches
(`get_subscription_count`, what the simulator waits on), and this process notes when its
subscription matches the new publisher (the reader's side: a sample sent before it has no
reader to take it until the writer's heartbeat repairs it). Times from the publisher's
creation, with the project's Fast DDS profile and with Fast DDS's defaults. Prints the
median, p99 and max of each side (target: p99 <= 0.5 s with the project's profile).
Then what each start order costs (docs/nodes.md, "Start order"): from the simulator's
process start to its first sample (the log's line), median and max over 5 starts each, for
a recorder already running, for the simulator first with min_subscribers (from the
recorder's start), and for both started together. DDS stays on loopback, on a leased domain.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

MATCH_TIMEOUT_S = 10.0
ORDERS = ('recorder first', 'simulator first, min_subscribers 1', 'together')


def publisher() -> None:
    """The new process: the simulator's publisher; prints (creation, match) wall times [ns]."""
    from sled_ros import ros_env
    ros_env.use_project_dds_profile()
    import rclpy
    from sled_ros.nodes import wiring
    from sled_ros.telemetry import topics
    rclpy.init()
    node = rclpy.create_node('bench_new_process')
    made = time.time_ns()
    pub = node.create_publisher(wiring.message_type(topics.SLIPPERS), topics.SLIPPERS,
                                wiring.publisher_qos(topics.SLIPPERS))
    deadline = time.monotonic() + MATCH_TIMEOUT_S
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.001)
    matched = time.time_ns() if pub.get_subscription_count() else None
    print(json.dumps({'made': made, 'matched': matched}), flush=True)
    time.sleep(0.3)  # stay while the subscriber's side matches too
    node.destroy_node()
    rclpy.shutdown()


def starts(n: int, env: dict) -> tuple[list[float], list[float], int]:
    """n new processes against a subscriber here: (writer-side match times [s], reader-side
    match times [s], starts with no match within MATCH_TIMEOUT_S)."""
    import rclpy
    from rclpy.context import Context
    from sled_ros.nodes import wiring
    from sled_ros.telemetry import topics
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('bench_subscriber', context=context)
    sub = node.create_subscription(wiring.message_type(topics.SLIPPERS), topics.SLIPPERS, lambda raw: None,
                                   wiring.subscriber_qos(topics.SLIPPERS), raw=True)
    writer, reader, missed = [], [], 0
    try:
        time.sleep(1.0)
        for i in range(n):
            proc = subprocess.Popen([sys.executable, '-P', __file__, '--publisher'], env=env, stdout=subprocess.PIPE,
                                    text=True)
            seen = None
            try:
                deadline = time.monotonic() + MATCH_TIMEOUT_S + 15
                while seen is None and time.monotonic() < deadline and proc.poll() is None:
                    if sub.get_publisher_count() >= 1:
                        seen = time.time_ns()
                    time.sleep(0.001)
                out, _ = proc.communicate(timeout=30)
            finally:
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
            times = json.loads(out.strip().splitlines()[-1])
            if times['matched'] is None:
                missed += 1
            else:
                writer.append((times['matched'] - times['made']) / 1e9)
            if seen is not None:
                reader.append((seen - times['made']) / 1e9)
            while sub.get_publisher_count():  # the last one gone before the next start
                time.sleep(0.01)
            print(f'  start {i + 1}/{n}', end='\r', file=sys.stderr, flush=True)
    finally:
        node.destroy_node()
        context.try_shutdown()
    return writer, reader, missed


def first_sample_after(order: str, env: dict, tmp: Path) -> float:
    """Seconds from the start of the simulator's process (of the recorder's, the simulator
    first) to the simulator's first sample, from its log's time stamps."""
    import re
    node = [sys.executable, '-P', '-m']
    log = tmp / 'simulator.log'
    recorder = [*node, 'sled_ros.nodes.recorder', '--ros-args', '-p', f'root:={tmp}']
    simulator = [*node, 'sled_ros.nodes.simulator', '--ros-args', '-p', 'time_scale:=0.0', '-p', 'config_wait_s:=0.0',
                 '-p', 'rate_hz:=100.0', *(['-p', 'min_subscribers:=1'] if order.startswith('simulator') else [])]
    procs = []
    quiet = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        with open(log, 'w') as out:
            if order == 'recorder first':
                procs.append(subprocess.Popen(recorder, env=env, **quiet))
                time.sleep(3.0)  # long up: its subscriptions are there before the simulator starts
            began = time.time()
            procs.append(subprocess.Popen(simulator, env=env, stdout=out, stderr=subprocess.STDOUT))
            if order != 'recorder first':
                if order.startswith('simulator'):
                    time.sleep(3.0)  # the simulator waits for it
                    began = time.time()
                procs.append(subprocess.Popen(recorder, env=env, **quiet))
            deadline = time.monotonic() + 60
            while 'first sample' not in log.read_text() and time.monotonic() < deadline:
                time.sleep(0.01)
    finally:
        from sled_ros import ros_env
        ros_env.end_processes(*procs)
    line = next(line for line in log.read_text().splitlines() if 'first sample' in line)
    return float(re.search(r'\[(\d+\.\d+)\]', line).group(1)) - began


def figures(name: str, values: list[float], missed: int, target: bool) -> tuple:
    p50, p99 = np.percentile(values, [50, 99])
    text = (f'median {1e3 * p50:.0f} ms, p99 {1e3 * p99:.0f} ms, max {1e3 * max(values):.0f} ms over {len(values)}'
            + (f'; {missed} never matched' if missed else ''))
    return (name, text, 'p99 <= 500 ms' if target else '(info)', (p99 <= 0.5 and not missed) if target else None)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--quick', action='store_true', help='20 starts a profile instead of 100')
    parser.add_argument('--starts', type=int, help='starts a profile')
    parser.add_argument('--publisher', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--measure', type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.publisher:
        return publisher()
    if args.measure:  # the subscriber's process (Fast DDS reads its profile once a process)
        from sled_ros import ros_env
        ros_env.use_project_dds_profile()
        return print(json.dumps(starts(args.measure, dict(os.environ))))
    n = args.starts or (20 if args.quick else 100)
    from sled_ros import ros_env
    ros_env.keep_dds_local()
    rows = []
    with ros_env.DomainLease() as domain, tempfile.TemporaryDirectory() as tmp:
        print(f'sled_ros discovery benchmark (bench/discovery.py), domain {domain}, loopback only, {n} starts a profile')
        empty = Path(tmp) / 'default.xml'  # Fast DDS's defaults: a profiles file that sets nothing
        empty.write_text('<?xml version="1.0" encoding="UTF-8" ?><dds xmlns="http://www.eprosima.com"/>')
        for label, profile in (('the project\'s profile', None), ('Fast DDS defaults', str(empty))):
            env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
            env.pop('FASTDDS_DEFAULT_PROFILES_FILE', None)
            if profile:  # (else each process takes the project's, as the nodes do)
                env['FASTDDS_DEFAULT_PROFILES_FILE'] = profile
            done = subprocess.run([sys.executable, '-P', __file__, '--measure', str(n)], env=env, check=True,
                                  stdout=subprocess.PIPE, text=True)
            writer, reader, missed = json.loads(done.stdout.strip().splitlines()[-1])
            own = profile is None
            rows.append(figures(f'{label}: the new publisher matches', writer, missed, own))
            rows.append(figures(f'  the running subscriber matches it', reader, 0, False))
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
        env.pop('FASTDDS_DEFAULT_PROFILES_FILE', None)
        for order in ORDERS:
            times = [first_sample_after(order, env, Path(tmp)) for _ in range(5)]
            rows.append((f'start order, {order}: to the first sample', f'median {np.median(times):.2f} s, max '
                         f'{max(times):.2f} s over {len(times)}', '(info)', None))
    from sled_ros.bench_lines import print_figures
    print_figures(rows)


if __name__ == '__main__':
    main()
