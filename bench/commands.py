#!/usr/bin/env python3
"""Whole commands as a user times them: each `sled` command from process start to exit, and
the simulator's time to its first sample.

    .venv/bin/python -P bench/commands.py [--runs N] [--quick]

Each command runs N times (default 7; --quick 3) as a process of its own, after one run
that is not counted (the page cache, numba's cache); prints the median and the spread
(fastest to slowest) beside the target of issue 21. The light commands (issue 45) are timed
paired: each run of the command follows one of `python -c "import numpy"`, in turn, and the
figure is the median of the ratios of each pair, so that the machine's drift cancels. The floors say what bounds a command:
Python with numpy; the first call of the integrator in a fresh process (its ahead-of-time
build, and for comparison numba's import and the loading of its cached kernel, as a process
without the build gets it); numpy with the project's type store, under `sled analyze`;
matplotlib's pyplot, under `--plot`. Time to first
sample: `ros2 run sled_ros simulator` (its executable, as ros2 run starts it) with
sled_params up, from the process's start to the first /sled/odom message at a subscriber
in this process. `sled demo` is timed by bench/soak.py. `sled export` of the reference bag to
each format, and `sled import` of a logger's 27-s, 2-station, 10-kHz recording as each
format's own library writes it (issue 34's targets: 1 s and 2 s). DDS on loopback, a leased
domain.
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
CONFIG = str(REPO / 'config' / 'holloman_1961.yaml')
KERNEL = ('from sled_ros.model.simulation import Simulation; from sled_ros.model.parameter_files import load_config; '
          f'Simulation(load_config({CONFIG!r})).advance(1)')
TYPESTORE = 'import numpy; import sled_ros.telemetry.typestore'
PYPLOT = "import matplotlib; matplotlib.use('Agg'); import matplotlib.pyplot"
FIRST_SAMPLE_TARGET_S = 1.5  # set after measuring (docs/performance.md)


def timed(argv, env, runs: int, before=None, count_first: bool = False) -> list[float]:
    """Wall times [s] of `runs` runs of argv (one more first, not counted unless `count_first`)."""
    times = []
    for i in range(runs + 1):
        if before:
            before()
        start = time.monotonic()
        done = subprocess.run(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        elapsed = time.monotonic() - start
        if done.returncode != 0:
            raise SystemExit(f'{" ".join(argv)}: exit {done.returncode}: {done.stderr.strip()[-300:]}')
        if i or count_first:
            times.append(elapsed)
    return times


def paired(argv, env, runs: int, before=None) -> tuple[list[float], list[float]]:
    """(ratios, times [s]) of `runs` runs of argv, each timed right after a run of Python with
    numpy (NUMPY): the ratio of each pair (one pair more first, not counted)."""
    ratios, times = [], []
    for i in range(runs + 1):
        floor, = timed([sys.executable, '-c', 'import numpy'], env, 0, count_first=True)
        command, = timed(argv, env, 0, before=before, count_first=True)
        if i:
            ratios.append(command / floor)
            times.append(command)
    return ratios, times


def import_times(argv, env) -> tuple[float, list[tuple[str, float]]]:
    """`python -X importtime` of a sled command: its imports' total [s], and what each
    top-level package's modules took of it [s] (their own time), the costliest first."""
    done = subprocess.run([sys.executable, '-X', 'importtime', '-P', '-m', 'sled_ros.cli', *argv[1:]], env=env,
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    packages: dict[str, float] = {}
    for line in done.stderr.splitlines():
        if line.startswith('import time:') and 'self [us]' not in line:
            self_us, _, name = line[len('import time:'):].split('|')
            package = name.strip().split('.')[0]
            packages[package] = packages.get(package, 0.0) + int(self_us) / 1e6
    return sum(packages.values()), sorted(packages.items(), key=lambda item: -item[1])


def ratio_row(name: str, ratios: list[float], times: list[float], target: float):
    median = statistics.median(ratios)
    figure = (f'median {median:.2f}x Python with numpy ({min(ratios):.2f} to {max(ratios):.2f}x, {len(ratios)} '
              f'pairs; {statistics.median(times):.2f} s)')
    return (name, figure, f'<= {target:g}x', median <= target)


def row(name: str, times: list[float], target: float | None):
    median = statistics.median(times)
    figure = f'median {median:.2f} s ({min(times):.2f} to {max(times):.2f} s, {len(times)} runs)'
    return (name, figure, f'<= {target:g} s' if target else '(info)', median <= target if target else None)


def first_sample(env, runs: int) -> list[float]:
    """Seconds from starting the simulator's executable to the first /sled/odom at a subscriber."""
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from sled_ros.nodes.params import ParamsNode
    from sled_ros.nodes.wiring import subscriber_qos
    from sled_ros.telemetry import topics
    simulator = Path(sys.prefix) / 'lib' / 'sled_ros' / 'simulator'
    context = Context()
    rclpy.init(context=context, domain_id=int(env['ROS_DOMAIN_ID']))
    params = ParamsNode(context=context)
    probe = rclpy.create_node('first_sample_probe', context=context)
    got = []
    probe.create_subscription(Odometry, topics.ODOM, lambda msg: got.append(time.monotonic()),
                              subscriber_qos(topics.ODOM))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(params)
    executor.add_node(probe)
    times = []
    try:
        for _ in range(runs + 1):
            got.clear()
            start = time.monotonic()
            proc = subprocess.Popen([str(simulator), '--ros-args', '-p', 'time_scale:=1.0'], env=env,
                                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            try:
                while not got and time.monotonic() - start < 30:
                    executor.spin_once(timeout_sec=0.01)
            finally:
                proc.terminate()  # our own process, by its handle
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
            if not got:
                raise SystemExit('the simulator sent no /sled/odom within 30 s')
            times.append(got[0] - start)
            for _ in range(50):  # let the old simulator's endpoints go before the next one
                executor.spin_once(timeout_sec=0.01)
    finally:
        executor.shutdown()
        probe.destroy_node()
        params.destroy_node()
        context.try_shutdown()
    return times[1:]


def measured_recordings(folder: Path) -> dict:
    """A logger's 27.43 s of two stations' three axes at 10 kHz, in g, as each format's own
    library writes it (with its map beside it): {suffix: path}."""
    import csv

    import h5py
    import numpy as np
    import yaml
    from nptdms import ChannelObject, TdmsWriter
    rng = np.random.default_rng(1)
    t = np.arange(274_300) / 10_000.0
    channels = {f'{s}_{a}': rng.normal(0.0, 2.0, len(t)) for s in ('nose', 'payload') for a in 'xyz'}
    out = {}
    for suffix, prefix in (('csv', ''), ('h5', 'acq/'), ('tdms', 'acq/')):
        path = folder / f'logger_{suffix}.{suffix}'  # (its map: logger_{suffix}.yaml)
        if suffix == 'csv':
            with path.open('w', newline='') as handle:
                writer = csv.writer(handle)
                writer.writerow(['time', *channels])
                writer.writerows(zip(t.tolist(), *(v.tolist() for v in channels.values())))
        elif suffix == 'h5':
            with h5py.File(path, 'w') as f:
                f.create_dataset('acq/t', data=t)
                for name, values in channels.items():
                    f.create_dataset(f'acq/{name}', data=values).attrs['unit'] = 'g'
        else:
            with TdmsWriter(path) as writer:
                writer.write_segment([ChannelObject('acq', name, values, properties={
                    'unit_string': 'g', 'wf_increment': 1e-4, 'wf_start_offset': 0.0}) for name, values in channels.items()])
        stations = {s: {a: {'channel': f'{prefix}{s}_{a}', 'unit': 'g'} for a in 'xyz'} for s in ('nose', 'payload')}
        path.with_suffix('.yaml').write_text(yaml.safe_dump({'stations': stations}))
        out[suffix] = path
    return out


def _remove_bag(path: Path) -> None:
    if path.exists():
        for part in path.iterdir():
            part.unlink()
        path.rmdir()


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--runs', type=int, default=7)
    parser.add_argument('--quick', action='store_true', help='3 runs each')
    args = parser.parse_args()
    runs = 3 if args.quick else args.runs
    from sled_ros import ros_env
    from sled_ros.bench_lines import print_figures
    from sled_ros.model.ahead_of_time import JIT_ONLY
    ros_env.keep_dds_local()
    ros_env.use_project_dds_profile()
    sled = str(Path(sys.executable).with_name('sled'))
    rows = []
    print(f'sled_ros whole commands (bench/commands.py): {runs} runs each, on {os.cpu_count()} cores')
    with ros_env.DomainLease() as domain, tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
        out = Path(tmp) / 'run'

        def fresh_out():
            if out.exists():
                for path in out.iterdir():
                    path.unlink()
                out.rmdir()

        png = Path(tmp) / 'run.png'
        fresh_out()
        timed([sled, 'run', '--config', CONFIG, '--out', str(out)], env, 0, count_first=True)  # the bag read below
        light = (('sled run of the reference configuration (bag and report)', [sled, 'run', '--config', CONFIG, '--out',
                  str(out) + '_again'], lambda: _remove_bag(Path(str(out) + '_again')), 2.0),
                 ('sled analyze of that bag', [sled, 'analyze', str(out)], None, 1.8),
                 ('sled srs (one station, one axis)', [sled, 'srs', str(out), '--station', 'payload'], None, 1.4),
                 ('sled modes', [sled, 'modes', '--config', CONFIG], None, 1.1),
                 ('sled analyze --plot', [sled, 'analyze', str(out), '--plot', str(png)], None, 4.0))
        for name, argv, before, target in light:  # issue 45's targets
            rows.append(ratio_row(name, *paired(argv, env, runs, before), target))
            if before:
                before()
            total, top = import_times(argv, env)
            rows.append(('  its imports (python -X importtime)', f'{total:.2f} s: ' + ', '.join(
                f'{package} {seconds * 1e3:.0f} ms' for package, seconds in top[:6]), '(info)', None))
        rows.append(row('  floor: the integrator\'s first call in a fresh process',
                        timed([sys.executable, '-P', '-c', KERNEL], env, runs), None))
        rows.append(row('  the same with numba\'s compiler (no ahead-of-time build)',
                        timed([sys.executable, '-P', '-c', KERNEL], dict(env, **{JIT_ONLY: '1'}), runs), None))
        rows.append(row('  floor: numpy and the project\'s type store (the codecs\' layouts)',
                        timed([sys.executable, '-P', '-c', TYPESTORE], env, runs), None))
        rows.append(row('  floor: matplotlib\'s pyplot imported', timed([sys.executable, '-c', PYPLOT], env, runs), None))
        rows.append(row('sled --help', timed([sled, '--help'], env, runs), None))
        rows.append(row('  floor: python with numpy', timed([sys.executable, '-c', 'import numpy'], env, runs), None))
        for suffix in ('csv', 'h5', 'tdms', 'ch10'):
            exported = Path(tmp) / f'reference.{suffix}'
            rows.append(row(f'sled export of the reference bag (.{suffix})',
                            timed([sled, 'export', str(REPO / 'bags' / 'reference'), '--to', str(exported)], env, runs,
                                  before=lambda path=exported: path.unlink(missing_ok=True)), 1.0))
        for suffix, source in measured_recordings(Path(tmp)).items():
            imported = Path(tmp) / f'imported_{suffix}'
            rows.append(row(f'sled import of a 27-s, 2-station, 10-kHz recording (.{suffix})',
                            timed([sled, 'import', str(source), '--out', str(imported), '--map',
                                   str(source.with_suffix('.yaml'))], env, runs,
                                  before=lambda path=imported: _remove_bag(path)), 2.0))
        ttfs = first_sample(env, runs)
        rows.append(row('simulator executable: start to the first /sled/odom at a subscriber', ttfs,
                        FIRST_SAMPLE_TARGET_S))
    print_figures(rows)


if __name__ == '__main__':
    sys.exit(main())
