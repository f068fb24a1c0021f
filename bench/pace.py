#!/usr/bin/env python3
"""A paced run's pace from its first sample: the simulator at time_scale 1 in one process, a
subscriber already running in another (this one).

    .venv/bin/python bench/pace.py [--quick] [--seconds S]

For a 1-kHz run of S seconds (default 6; 3 with --quick) to a reliable /sled/slippers
subscriber started before the simulator, quiet and then beside one busy loop per core:
each sample's arrival minus its stamp, less the smallest (its median, p99 and max: target p99
within 1 ms of the median, quiet), the largest burst (the most samples that arrived within
one sample period), the first second's p99 beside the rest's, and how much less the arrivals
span than the stamps (target: within 0.05 s). DDS stays on loopback, on a leased domain.
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def run(seconds: float, env: dict, config: Path) -> tuple[np.ndarray, np.ndarray]:
    """(stamps [ns], arrivals [ns]) of /sled/slippers for one paced run."""
    import rclpy
    from rclpy.context import Context

    from sled_ros.nodes import wiring
    from sled_ros.nodes.spinner import Spinner
    from sled_ros.telemetry import cdr, topics
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('bench_pace', context=context)
    arrivals, raws = [], []

    def take(raw):
        arrivals.append(time.time_ns())
        raws.append(raw)
    node.create_subscription(wiring.message_type(topics.SLIPPERS), topics.SLIPPERS, take,
                             wiring.subscriber_qos(topics.SLIPPERS), raw=True)
    spinner = Spinner(context, [node]).start()
    n = round(seconds * 1000) + 1
    params = subprocess.Popen([sys.executable, '-P', '-m', 'sled_ros.nodes.params', '--ros-args', '-p',
                               f'config_file:={config}'], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    while not node.count_publishers(topics.CONFIG) and params.poll() is None:
        time.sleep(0.01)
    sim = subprocess.Popen([sys.executable, '-P', '-m', 'sled_ros.nodes.simulator', '--ros-args', '-p', 'time_scale:=1.0',
                            '-p', 'config_wait_s:=10.0'], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + seconds + 60
        while len(arrivals) < n and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        from sled_ros import ros_env
        ros_env.end_processes(sim, params)
        spinner.shutdown()
        node.destroy_node()
        context.try_shutdown()
    stamps = cdr.TelemetryDecoder().decode(topics.SLIPPERS, raws)['stamp'] if raws else np.zeros(0, np.int64)
    return np.asarray(stamps, np.int64), np.asarray(arrivals, np.int64)


def figures(label: str, stamps: np.ndarray, arrivals: np.ndarray, n: int, target: bool) -> list[tuple]:
    late_ms = (arrivals - stamps) / 1e6
    late_ms -= late_ms.min()
    p50, p99 = np.percentile(late_ms, [50, 99])
    first = stamps < stamps[0] + 1_000_000_000
    p99_first = np.percentile(late_ms[first], 99) - p50
    p99_rest = np.percentile(late_ms[~first], 99) - p50 if (~first).any() else float('nan')
    period = 1_000_000  # ns
    burst = int(np.max(np.searchsorted(arrivals, arrivals + period, side='left') - np.arange(len(arrivals))))
    short_s = ((stamps[-1] - stamps[0]) - (arrivals[-1] - arrivals[0])) / 1e9
    return [
        (f'{label}: samples received', f'{len(stamps)} of {n}', 'all', len(stamps) == n if target else None),
        ('  arrival minus stamp', f'median {p50:.3f} ms, p99 {p99:.3f} ms, max {late_ms.max():.2f} ms',
         'p99 within 1 ms of the median' if target else '(info)', (p99 - p50 <= 1.0) if target else None),
        ('  first second against the rest', f'p99 {p99_first:.3f} ms and {p99_rest:.3f} ms over the median', '(info)',
         None),
        ('  largest burst', f'{burst} samples within one 1-ms period', '(info)', None),
        ('  arrivals span less than the stamps by', f'{short_s * 1e3:.1f} ms',
         '<= 50 ms' if target else '(info)', abs(short_s) <= 0.05 if target else None),
    ]


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--quick', action='store_true', help='a 3-s run')
    parser.add_argument('--seconds', type=float, help='the run\'s length [s] (default 6)')
    args = parser.parse_args()
    seconds = args.seconds or (3.0 if args.quick else 6.0)
    from sled_ros import ros_env
    from sled_ros.model.parameters import resolve
    from sled_ros.model.parameter_files import to_parameter_yaml
    ros_env.keep_dds_local()
    ros_env.use_project_dds_profile()
    rows = []
    with ros_env.DomainLease() as domain, tempfile.TemporaryDirectory() as tmp:
        print(f'sled_ros pace benchmark (bench/pace.py), domain {domain}, loopback only, a {seconds:g}-s run at 1 kHz')
        os.environ['ROS_DOMAIN_ID'] = str(domain)
        config = Path(tmp) / 'run.yaml'
        yaml = to_parameter_yaml(resolve({'profile.u0': 300.0, 'profile.u_max': 300.0, 'profile.hold_s': seconds}))
        config.write_text(yaml)
        env = dict(os.environ)
        n = round(seconds * 1000) + 1
        rows += figures('quiet', *run(seconds, env, config), n, True)
        busy = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(os.cpu_count() or 1)]
        try:
            rows += figures(f'beside {len(busy)} busy loops', *run(seconds, env, config), n, False)
        finally:
            for proc in busy:
                proc.kill()
                proc.wait()
    from sled_ros.bench_lines import print_figures
    print_figures(rows)


if __name__ == '__main__':
    main()
