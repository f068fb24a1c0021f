#!/usr/bin/env python3
"""Playing a run back: the player node in one process, the recorder or a subscriber in another.

    .venv/bin/python bench/play.py [--quick]

Prints, for the reference run at 1 kHz (27.43 s, 27 433 samples on six sample topics, made
by `sled run`):
  rate 0 into the recorder: messages per second with nothing lost on the reliable topics,
    beside the simulator's figure at time_scale 0 into the same recorder, whose take rate
    bounds both (target: 90 % of the simulator's or more: a replay is not slower than a run);
  rate 0 to no subscriber: the player's own ceiling (information);
  rate 1 (not with --quick), every topic played: each /sled/slippers message's receipt
    against its recorded time after the first, p50 and p99 (target p99 <= 2 ms, as the live stream's latency),
    and how far the last one drifted (target <= 1 ms).
DDS stays on loopback, on a domain id leased for the run.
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

SAMPLE_TOPICS = ('/sled/odom', '/sled/accel', '/sled/slippers', '/sled/imu/nose', '/sled/imu/payload')  # reliable


def subscriber(out: str, count: int, timeout: float) -> None:
    """The other process: take /sled/slippers, note when each message came, stop after `count`."""
    import rclpy

    from sled_ros import ros_env
    from sled_ros.nodes import wiring
    from sled_ros.nodes.spinner import Spinner
    from sled_ros.telemetry import cdr, topics
    ros_env.use_project_dds_profile()
    rclpy.init()
    node = rclpy.create_node('bench_subscriber')
    times, raws = [], []

    def take(raw):
        times.append(time.time_ns())
        raws.append(raw)
    node.create_subscription(wiring.message_type(topics.SLIPPERS), topics.SLIPPERS, take,
                             wiring.subscriber_qos(topics.SLIPPERS), raw=True)
    spinner = Spinner(rclpy.get_default_context(), [node]).start()
    deadline = time.monotonic() + timeout
    while len(times) < count and time.monotonic() < deadline:
        time.sleep(0.05)
    spinner.shutdown()
    stamps = cdr.TelemetryDecoder().decode(topics.SLIPPERS, raws)['stamp'].tolist() if raws else []
    Path(out).write_text(json.dumps({'stamps': stamps, 'receipt_ns': times}))
    node.destroy_node()
    rclpy.shutdown()


def into_recorder(source: list[str], env: dict, root: Path, timeout: float) -> tuple[int, float, bool]:
    """Start the recorder, then `source` (a node at full speed); when the bag is closed:
    (messages of the reliable sample topics, the span of their arrival [s], none lost)."""
    from sled_ros import ros_env
    from sled_ros.bag import Bag
    recorder = subprocess.Popen([sys.executable, '-P', '-m', 'sled_ros.nodes.recorder', '--ros-args', '-p',
                                 f'root:={root}'], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.0)  # the recorder's start-up is not what is measured
    node = subprocess.Popen(source, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + timeout
        while not list(root.glob('*/metadata.yaml')) and time.monotonic() < deadline:
            time.sleep(0.1)
    finally:
        ros_env.end_processes(node, recorder)
    (bag,) = [p.parent for p in root.glob('*/metadata.yaml')]
    times = [t for _, t, _ in Bag(bag).messages(SAMPLE_TOPICS)]
    counts = {name: t.count for name, t in Bag(bag).topics.items()}
    whole = all(counts.get(topic) == 27433 for topic in SAMPLE_TOPICS)
    return len(times), (max(times) - min(times)) / 1e9, whole


def alone(bag: Path, env: dict) -> float:
    """Messages per second of the player node playing `bag` at rate 0 to nobody (in a process
    of its own, from the first message to the end)."""
    code = ('import time, rclpy; from sled_ros import ros_env; from sled_ros.nodes.player import PlayerNode; '
            'from rclpy.parameter import Parameter; ros_env.use_project_dds_profile(); rclpy.init(); '
            f'node = PlayerNode(parameter_overrides=[Parameter("bag", value="{bag}"), Parameter("rate", value=0.0)]); '
            'node.finished.wait(120); p = node.progress; node.close(); '
            'print(p.messages / node.play_seconds)')
    done = subprocess.run([sys.executable, '-P', '-c', code], env=env, capture_output=True, text=True, timeout=180)
    return float(done.stdout.strip().splitlines()[-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--quick', action='store_true', help='skip the rate-1 playback')
    parser.add_argument('--subscriber', help=argparse.SUPPRESS)
    parser.add_argument('--count', type=int, help=argparse.SUPPRESS)
    parser.add_argument('--timeout', type=float, default=120.0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.subscriber:
        return subscriber(args.subscriber, args.count, args.timeout)

    from sled_ros import api, ros_env
    ros_env.keep_dds_local()
    ros_env.use_project_dds_profile()
    reference = Path(__file__).resolve().parents[1] / 'config' / 'holloman_1961.yaml'
    rows = []
    with ros_env.DomainLease() as domain, tempfile.TemporaryDirectory() as tmp:
        print(f'sled_ros playback benchmark (bench/play.py), domain {domain}, loopback only')
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
        bag = Path(tmp) / 'run'
        api.run(reference, bag)
        player = [sys.executable, '-P', '-m', 'sled_ros.nodes.player', '--ros-args', '-p', f'bag:={bag}',
                  '-p', 'rate:=0.0', '-p', 'min_subscribers:=1']
        simulator = [sys.executable, '-P', '-m', 'sled_ros.nodes.simulator', '--ros-args', '-p', 'time_scale:=0.0',
                     '-p', 'min_subscribers:=1', '-p', 'min_station_subscribers:=1', '-p', 'config_wait_s:=0.0']
        played, played_s, played_whole = into_recorder(player, env, Path(tmp) / 'played', 120)
        simulated, simulated_s, simulated_whole = into_recorder(simulator, env, Path(tmp) / 'simulated', 120)
        sim_rate = simulated / simulated_s
        rows.append(('rate 0 into the recorder', f'{played / played_s:,.0f} messages/s of the reliable sample topics, '
                     f'{played} in {played_s:.2f} s' + ('' if played_whole else ', SOME LOST'),
                     f'>= 90 % of the simulator\'s ({0.9 * sim_rate:,.0f} /s), no loss',
                     played_whole and played / played_s >= 0.9 * sim_rate))
        rows.append(('  the simulator at time_scale 0, the same recorder', f'{sim_rate:,.0f} messages/s, {simulated} '
                     f'in {simulated_s:.2f} s' + ('' if simulated_whole else ', SOME LOST'), '(info)', None))
        rows.append(('rate 0 to no subscriber', f'{alone(bag, env):,.0f} messages/s (all 164 630 of the run, '
                     '/clock and /diagnostics too)', '(info)', None))
        if not args.quick:
            out = Path(tmp) / 'paced.json'
            sub = subprocess.Popen([sys.executable, '-P', __file__, '--subscriber', str(out), '--count', '27433',
                                    '--timeout', '90'], env=env)
            node = subprocess.Popen([*player[:-4], '-p', 'rate:=1.0', '-p', 'min_subscribers:=1'], env=env,
                                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # every topic, as live
            try:
                sub.wait(timeout=120)
            finally:
                ros_env.end_processes(node, sub)
            result = json.loads(out.read_text())
            stamps, receipt = np.array(result['stamps']), np.array(result['receipt_ns'])
            # against the recorded pace, anchored at the earliest receipt relative to its stamp
            behind_ms = ((receipt - receipt[0]) - (stamps - stamps[0])) / 1e6
            behind_ms -= min(behind_ms.min(), 0.0)
            p50, p99 = np.percentile(behind_ms, [50, 99])
            rows += [('rate 1: /sled/slippers received', f'{len(stamps)} of 27433', 'all', len(stamps) == 27433),
                     ('  receipt after its recorded time', f'p50 {p50:.3f} ms, p99 {p99:.3f} ms, max '
                      f'{behind_ms.max():.2f} ms', 'p99 <= 2 ms', p99 <= 2.0),
                     ('  drift after 27.43 s', f'{behind_ms[-1]:.3f} ms', '<= 1 ms', behind_ms[-1] <= 1.0)]
    from sled_ros.bench_lines import print_figures
    print_figures(rows)


if __name__ == '__main__':
    main()
