#!/usr/bin/env python3
"""Streaming: the simulator node in one process, a subscriber in another.

    .venv/bin/python bench/stream.py [--quick]

Prints, for the reference run (27.43 s, 27 433 samples):
  time_scale 1, 1 kHz: share of samples received (target: all), stamp-to-receipt latency p50
    and p99 (target p99 <= 2 ms), how late the last sample came (target <= 1 ms of drift),
    the simulator's CPU use (target <= 30 % of one core);
  time_scale 0: samples per second with zero loss (target >= 20 000), the subscriber taking
    /sled/slippers, and again taking all four sample topics.
DDS stays on loopback, on a domain id leased for the run.
"""

import argparse
import gc
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TOPICS_MAIN = ['/sled/slippers']
TOPICS_ALL = ['/sled/slippers', '/sled/odom', '/sled/accel', '/clock']


def subscriber(out: str, wanted: list[str], timeout: float) -> None:
    """The other process: take the topics, note when each message came, stop at the run's end."""
    import rclpy

    from sled_ros.telemetry import cdr, topics
    from sled_ros import ros_env
    from sled_ros.nodes import wiring
    from sled_ros.nodes.spinner import Spinner
    ros_env.use_project_dds_profile()
    rclpy.init()
    node = rclpy.create_node('bench_subscriber')
    received = {topic: ([], []) for topic in wanted}  # (receipt times, messages)
    done = {'state': None, 'wall_start_ns': None}

    def keep(topic):
        times, raws = received[topic]
        clock = time.time_ns

        def take(raw):
            times.append(clock())
            raws.append(raw)
        return take

    def on_diagnostics(msg):
        values = {kv.key: kv.value for kv in msg.status[0].values}
        if 'wall_start_ns' in values:
            done['wall_start_ns'] = int(values['wall_start_ns'])
        if values.get('state') in ('finished', 'diverged'):
            done['state'] = values['state']
            done['late_ms'] = float(values.get('late_ms', 'nan'))

    for topic in wanted:
        node.create_subscription(wiring.message_type(topic), topic, keep(topic), wiring.subscriber_qos(topic), raw=True)
    node.create_subscription(wiring.message_type(topics.DIAGNOSTICS), topics.DIAGNOSTICS, on_diagnostics,
                             wiring.subscriber_qos(topics.DIAGNOSTICS))
    gc.freeze()  # what was built so far is never collected: gen-2 passes over it would stall the callbacks
    spinner = Spinner(rclpy.get_default_context(), [node]).start()
    deadline = time.monotonic() + timeout
    while done['state'] is None and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)  # the last messages
    spinner.shutdown()
    decoder = cdr.TelemetryDecoder()
    result = {'state': done['state'], 'wall_start_ns': done['wall_start_ns'], 'late_ms': done.get('late_ms'),
              'topics': {}}
    for topic, (times, raws) in received.items():
        stamps = decoder.decode(topic, raws)['stamp'] if raws else np.zeros(0, np.int64)
        result['topics'][topic] = {'stamps': stamps.tolist(), 'receipt_ns': times}
    Path(out).write_text(json.dumps(result))
    node.destroy_node()
    rclpy.shutdown()


def cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def run_case(time_scale: float, topics: list[str], domain: int, config: str | None, timeout: float):
    from sled_ros import ros_env
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, 'result.json')
        sub = subprocess.Popen([sys.executable, '-P', __file__, '--subscriber', out, '--topics', ','.join(topics),
                                '--timeout', str(timeout)], env=env)
        args = [sys.executable, '-P', '-m', 'sled_ros.nodes.simulator', '--ros-args', '-p', f'time_scale:={time_scale}',
                '-p', 'min_subscribers:=1', '-p', 'config_wait_s:=0.0']
        sim = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            time.sleep(1.0)  # the simulator's start-up is not the streaming being measured
            cpu0, wall0 = cpu_seconds(sim.pid), time.monotonic()
            sub.wait(timeout=timeout + 30)
            cpu, wall = cpu_seconds(sim.pid) - cpu0, time.monotonic() - wall0
        finally:
            ros_env.end_processes(sim, sub)
        result = json.loads(Path(out).read_text())
    return result, cpu, wall


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--quick', action='store_true', help='skip the real-time run')
    parser.add_argument('--subscriber', help=argparse.SUPPRESS)
    parser.add_argument('--topics', help=argparse.SUPPRESS)
    parser.add_argument('--timeout', type=float, default=120.0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.subscriber:
        return subscriber(args.subscriber, args.topics.split(','), args.timeout)

    from sled_ros import ros_env
    ros_env.keep_dds_local()
    ros_env.use_project_dds_profile()
    expected = 27433
    rows = []
    with ros_env.DomainLease() as domain:
        print(f'sled_ros streaming benchmark (bench/stream.py), domain {domain}, loopback only')
        if not args.quick:
            result, cpu, wall = run_case(1.0, TOPICS_MAIN, domain, None, 60)
            topic = result['topics']['/sled/slippers']
            stamps, receipt = np.array(topic['stamps']), np.array(topic['receipt_ns'])
            start = result['wall_start_ns']
            latency_ms = (receipt - (start + stamps)) / 1e6
            p50, p99 = np.percentile(latency_ms, [50, 99])
            rows += [('time_scale 1, 1 kHz: samples received', f'{len(stamps)} of {expected} '
                      f'({100 * len(stamps) / expected:.2f} %)', 'all', len(stamps) == expected),
                     ('  stamp-to-receipt latency', f'p50 {p50:.3f} ms, p99 {p99:.3f} ms, max {latency_ms.max():.2f} ms',
                      'p99 <= 2 ms', p99 <= 2.0),
                     ('  pacing after 27.43 s', f'last sample published {result["late_ms"]:.3f} ms after it was due '
                      f'(received {latency_ms[-1]:.3f} ms after)', '<= 1 ms behind', result['late_ms'] <= 1.0),
                     ('  simulator CPU', f'{100 * cpu / wall:.1f} % of one core', '<= 30 %', cpu / wall <= 0.30)]
        for label, topics in (('/sled/slippers', TOPICS_MAIN), ('all four sample topics', TOPICS_ALL)):
            result, cpu, _ = run_case(0.0, topics, domain, None, 120)
            main_topic = result['topics']['/sled/slippers']
            stamps, receipt = np.array(main_topic['stamps']), np.array(main_topic['receipt_ns'])
            complete = list(stamps) == [k * 1_000_000 for k in range(expected)]
            span = (receipt[-1] - receipt[0]) / 1e9 if len(receipt) > 1 else float('nan')
            rate = len(stamps) / span
            others = ', '.join(f'{t.split("/")[-1]} {len(result["topics"][t]["stamps"])}' for t in topics[1:])
            rows.append((f'time_scale 0, subscriber takes {label}',
                         f'{rate:,.0f} samples/s, {len(stamps)} of {expected} in {span:.2f} s'
                         + (f' ({others}; /clock is best effort)' if others else ''),
                         '>= 20 000 /s, no loss' if label == '/sled/slippers' else '(info)',
                         complete and rate >= 20000 if label == '/sled/slippers' else None))
    from sled_ros.bench_lines import print_figures
    print_figures(rows)


if __name__ == '__main__':
    main()
