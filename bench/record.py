#!/usr/bin/env python3
"""Recording throughput: the recorder taking the simulator's stream at time_scale 0.

    .venv/bin/python bench/record.py

The simulator publishes the reference run (27 433 samples, six messages each: odom, accel,
slippers, /clock and two stations; plus /diagnostics) as fast as the recorder takes it (the simulator waits for every
acknowledgement, so what is measured is the recorder); the recorder is in the same process,
then in another one. Prints messages/s and MB/s recorded, and checks that nothing was lost:
every sample of every reliable topic in the bag (each station's too), in order. Target: >= 30 000 messages/s,
ten times the 1 kHz telemetry rate. (For reference, `ros2 bag record` is reported to top
out around 110 to 120 MB/s on a fast desktop; our messages are small, so messages/s is what
binds.) DDS stays on loopback, on a leased domain id.
"""

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


SAMPLES = 27433
STATIONS = ('nose', 'payload')  # the reference configuration's


def check_bag(path: Path) -> dict:
    """Counts and stamps of every topic written once a sample: each reliable one (every
    station's too) must hold every sample, in order; /clock is best effort (not counted)."""
    from sled_ros.bag import Bag
    from sled_ros.telemetry import cdr, topics
    bag = Bag(path)
    reliable = [topics.ODOM, topics.ACCEL, topics.SLIPPERS, *map(topics.imu_topic, STATIONS)]
    times, sizes, raws = [], 0, {t: [] for t in reliable}
    for topic, log_time, raw in bag.messages():
        if topics.is_sample_topic(topic):
            times.append(log_time)
            sizes += len(raw)
        if topic in raws:
            raws[topic].append(raw)
    decoder = cdr.TelemetryDecoder()
    counts = {t: len(r) for t, r in raws.items()}
    expected = [k * 1_000_000 for k in range(SAMPLES)]
    complete = all(list(decoder.decode(t, raws[t])['stamp'] if not topics.is_imu_topic(t)
                        else cdr.decode_imu(raws[t], topics.station_of(t))['stamp']) == expected for t in reliable)
    span = (max(times) - min(times)) / 1e9
    return {'messages': len(times), 'bytes': sizes, 'span_s': span, 'complete': complete, 'counts': counts,
            'bag_complete': bag.complete}


def same_process(root: Path) -> dict:
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from sled_ros import ros_env
    from sled_ros.nodes.spinner import Spinner
    from sled_ros.nodes.recorder import RecorderNode
    from sled_ros.nodes.simulator import SimulatorNode
    with ros_env.DomainLease() as domain:
        context = Context()
        rclpy.init(context=context, domain_id=domain)
        recorder = RecorderNode(context=context, parameter_overrides=[Parameter('root', value=str(root))])
        sim = SimulatorNode(context=context, parameter_overrides=[
            Parameter('time_scale', value=0.0), Parameter('min_subscribers', value=1), Parameter('config_wait_s', value=0.0)])
        spinner = Spinner(context, [recorder, sim]).start()
        try:
            while not (sim.finished and recorder.closed):
                time.sleep(0.05)
        finally:
            sim.close()
            recorder.close()
            spinner.shutdown()
            sim.destroy_node()
            recorder.destroy_node()
            context.try_shutdown()
    return check_bag(recorder.closed[-1])


def other_process(root: Path) -> dict:
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from sled_ros import ros_env
    from sled_ros.nodes.spinner import Spinner
    from sled_ros.nodes.recorder import RecorderNode
    with ros_env.DomainLease() as domain:
        context = Context()
        rclpy.init(context=context, domain_id=domain)
        recorder = RecorderNode(context=context, parameter_overrides=[Parameter('root', value=str(root))])
        spinner = Spinner(context, [recorder]).start()
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
        sim = subprocess.Popen([sys.executable, '-P', '-m', 'sled_ros.nodes.simulator', '--ros-args', '-p', 'time_scale:=0.0',
                                '-p', 'min_subscribers:=1', '-p', 'config_wait_s:=0.0'], env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            deadline = time.monotonic() + 120
            while not recorder.closed and time.monotonic() < deadline:
                time.sleep(0.05)
        finally:
            ros_env.end_processes(sim)
            recorder.close()
            spinner.shutdown()
            recorder.destroy_node()
            context.try_shutdown()
    return check_bag(recorder.closed[-1])


def main():
    from sled_ros import ros_env
    ros_env.keep_dds_local()
    ros_env.use_project_dds_profile()
    print('sled_ros recording benchmark (bench/record.py), loopback only')
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, how in (('recorder in the simulator\'s process', same_process),
                           ('recorder in another process', other_process)):
            result = how(Path(tmp) / label.split()[-2])
            rate = result['messages'] / result['span_s']
            rows.append((label, f'{rate:,.0f} messages/s, {result["bytes"] / result["span_s"] / 1e6:.1f} MB/s '
                         f'({result["messages"]} messages in {result["span_s"]:.2f} s); '
                         + ('nothing lost on ' + ', '.join(result['counts']) if result['complete'] else
                            'SAMPLES LOST: ' + ', '.join(f'{t} {n} of {SAMPLES}' for t, n in result['counts'].items())),
                         '>= 30 000 /s, no loss', rate >= 30000 and result['complete'] and result['bag_complete']))
    from sled_ros.bench_lines import print_figures
    print_figures(rows)


if __name__ == '__main__':
    main()
