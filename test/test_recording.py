"""Runs kept as bags: the recorder, crash safety, other readers, analysis, sweeps, the demo."""

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from helpers import REFERENCE_BAG, REPO, SHORT, STORAGE_NAMES, config_file, sled, write_params
from sled_ros.telemetry import cdr, diagnostics as diag, topics
from sled_ros.analysis.recorded import read_run, read_station
from sled_ros.bag import Bag, BagError, BagWriter
from sled_ros.model import resolve
from sled_ros.nodes.params import ParamsNode
from sled_ros.nodes.recorder import RecorderNode
from sled_ros.nodes.recorder_bags import bag_path, safe_name
from sled_ros.nodes.simulator import SimulatorNode
from std_srvs.srv import Trigger

REFERENCE_COMMAND = ['run', '--config', str(REPO / 'config/holloman_1961.yaml'), '--model', 'lateral',
                     '--rate-hz', '200', '--compress']


def record_live(ros, tmp_path, overrides=SHORT, time_scale=0.0, **recorder):
    config = config_file(tmp_path, overrides)
    ros.start(ParamsNode, config_file=str(config))
    rec = ros.start(RecorderNode, root=str(tmp_path / 'bags'), **recorder)
    sim = ros.start(SimulatorNode, time_scale=time_scale, min_subscribers=1, min_station_subscribers=1)
    ros.wait_for(lambda: sim.finished, 60, 'the run')
    ros.wait_for(lambda: rec.closed, 20, 'the bag to close')
    return config, rec, sim


def test_live_recording_equals_the_offline_run(ros, tmp_path):
    config, rec, sim = record_live(ros, tmp_path)
    live = read_run(rec.bags[0])
    assert live.complete
    assert rec.bags[0].parent == tmp_path / 'bags'
    assert rec.bags[0].name == sim.run_id
    result = sled('run', '--config', config, '--out', tmp_path / 'offline', '--json')
    assert result.returncode == 0, result.stderr
    offline = read_run(tmp_path / 'offline')
    assert set(live.telemetry) == set(offline.telemetry)
    for key, value in offline.telemetry.items():  # the same samples, bit for bit
        assert np.array_equal(live.telemetry[key], value, equal_nan=True), key
    for station in ('nose', 'payload'):  # and every accelerometer sample, from the first
        (t_live, a_live), (t_off, a_off) = read_station(rec.bags[0], station), read_station(tmp_path / 'offline', station)
        assert len(t_live) == len(live.telemetry['t'])
        assert np.array_equal(t_live, t_off)
        assert np.array_equal(a_live, a_off)
        assert np.abs(a_live[:, 1]).max() > 1.0
    from sled_ros.analysis.report import analyze
    printed = json.loads(result.stdout)['channels']
    for ours, theirs in ((analyze(live)['channels'], analyze(offline)['channels']), (analyze(live)['channels'], printed)):
        assert set(ours) == set(theirs)
        for channel in ours:  # the same frequencies (to the FFT's rounding)
            assert ours[channel] == pytest.approx(theirs[channel], rel=1e-12), channel
    # the bag says which configuration produced the samples
    assert live.configs
    assert live.config == resolve(SHORT)
    # and how far they can be trusted: the simulator's twin pair, as sled run's
    from sled_ros.bag import Bag
    assert json.loads(Bag(rec.bags[0]).custom_data['sled_ros.predictability']) == json.loads(result.stdout)['predictability']


def test_bag_metadata_has_types_and_offered_qos_and_an_independent_reader_agrees(ros, tmp_path):
    _, rec, sim = record_live(ros, tmp_path)
    n = sim.progress.n_samples
    with AnyReader([rec.bags[0]]) as reader:
        connections = {c.topic: c for c in reader.connections}
        assert connections['/sled/slippers'].msgtype == 'sensor_msgs/msg/JointState'
        assert connections['/sled/slippers'].msgcount == n
        slippers_qos = connections['/sled/slippers'].ext.offered_qos_profiles[0]
        assert slippers_qos.reliability.name == 'RELIABLE'
        assert slippers_qos.depth == 40000  # 2 s at 20 kHz (docs/interface.md)
        assert connections['/clock'].ext.offered_qos_profiles[0].reliability.name == 'BEST_EFFORT'
        assert connections['/sled/config'].ext.offered_qos_profiles[0].durability.name == 'TRANSIENT_LOCAL'
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    (mcap_file,) = rec.bags[0].glob('*.mcap')
    counts, names = {}, None
    with mcap_file.open('rb') as f:
        for schema, channel, _, decoded in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            counts[(channel.topic, schema.name)] = counts.get((channel.topic, schema.name), 0) + 1
            if channel.topic == '/sled/slippers':
                names = list(decoded.name)
    assert counts[('/sled/slippers', 'sensor_msgs/msg/JointState')] == n
    assert counts[('/sled/odom', 'nav_msgs/msg/Odometry')] == n
    assert counts[('/sled/accel', 'geometry_msgs/msg/AccelStamped')] == n
    assert counts[('/sled/config', 'std_msgs/msg/String')] >= 1
    assert names[:6] == ['front_left', 'front_right', 'rear_left', 'rear_right', 'front_beam', 'rear_beam']


def test_live_parameter_changes_are_recorded(ros, tmp_path):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    config = config_file(tmp_path, dict(SHORT, **{'profile.hold_s': 3.0}))
    ros.start(ParamsNode, config_file=str(config))
    rec = ros.start(RecorderNode, root=str(tmp_path / 'bags'))
    sim = ros.start(SimulatorNode, time_scale=1.0, min_subscribers=1)
    ros.wait_for(lambda: sim.position_s > 1.0, 10, 'a second')
    request = SetParameters.Request(parameters=[Parameter('slipper.play_inner', value=1.2e-3).to_parameter_msg()])
    assert ros.call('/sled_params/set_parameters', SetParameters, request).results[0].successful
    ros.wait_for(lambda: sim.finished and rec.closed, 20, 'the bag')
    run = read_run(rec.bags[0])
    assert [cfg['slipper.play_inner'] for _, cfg in run.configs] == [resolve(SHORT)['slipper.play_inner'], 1.2e-3]
    events = Bag(rec.bags[0]).deserialized('/parameter_events')
    changed = [p.name for _, e in events if e.node == '/sled_params' for p in e.changed_parameters]
    assert 'slipper.play_inner' in changed


def _kill_recorder_mid_run(ros, tmp_path, storage):
    """The recorder in a process of its own, SIGKILLed at 3 s of a 5-s real-time run."""
    ros.start(ParamsNode, config_file=str(config_file(tmp_path, dict(SHORT, **{'profile.hold_s': 5.0}))))
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros.domain_id))
    root = tmp_path / 'bags'
    proc = subprocess.Popen([sys.executable, '-P', '-m', 'sled_ros.nodes.recorder', '--ros-args', '-p', f'root:={root}',
                             '-p', f'storage:={storage}'], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        sim = ros.start(SimulatorNode, time_scale=1.0, min_subscribers=1)
        ros.wait_for(lambda: sim.position_s > 3.0, 30, 'three seconds of the run')
        proc.send_signal(signal.SIGKILL)
        killed_at = sim.position_s
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    (path,) = [p for p in root.iterdir() if p.is_dir()]
    return path, killed_at


def test_a_run_is_one_bag_even_when_the_simulator_is_slow_to_start_and_its_status_comes_late(ros, tmp_path):
    """What a loaded machine does: the simulator speaks (idle statuses) for longer than
    run_wait_s before its run, and the run's first samples reach the recorder before the
    status that names the run. Fed straight into the recorder's inbox, in that order."""
    import time
    from sled_ros.model.simulation import Simulation
    from sled_ros.telemetry.stream import TelemetryStream
    recorder = ros.start(RecorderNode, root=str(tmp_path / 'bags'), run_wait_s=0.3)
    idle = diag.diagnostic_array(0, [diag.status('sled_simulator', diag.OK, 'idle: no run', {'run_id': '', 'state': 'idle'})])
    for _ in range(6):  # 1.2 s of a simulator that is not running yet
        recorder.inject(topics.DIAGNOSTICS, time.time_ns(), idle)
        time.sleep(0.2)
    assert recorder.bags == []  # no bag for statuses alone
    chunk = TelemetryStream(Simulation(resolve(SHORT), model='lateral'), 'run_late').next()
    for i in range(len(chunk)):
        for topic, rows in chunk.messages.items():
            recorder.inject(topic, time.time_ns(), rows[i].tobytes())
    for topic, _, raw in chunk.events:  # 'running' (and the end) only after every sample
        recorder.inject(topic, time.time_ns(), raw)
    ros.wait_for(lambda: recorder.closed, 10, 'the bag')
    assert [p.name for p in recorder.bags] == ['run_late']
    stamps = cdr.TelemetryDecoder().decode(topics.SLIPPERS, [r for _, _, r in Bag(recorder.closed[0]).messages([topics.SLIPPERS])])['stamp']
    assert list(stamps) == [k * 1_000_000 for k in range(len(chunk))]


def test_the_bag_of_a_run_configured_by_sled_params_waits_for_its_late_configuration(ros, tmp_path):
    """A recorder on another host may hear sled_params only after a short run is over (the
    across-hosts test met it). The run's status says sled_params configured it, so its bag
    waits for /sled/config, beyond the second it gives late samples, and takes it, logged no
    later than the run's end. Fed straight into the recorder's inbox."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String
    from sled_ros.model.simulation import Simulation
    from sled_ros.nodes.recorder_bags import END_GRACE_S
    from sled_ros.telemetry.stream import TelemetryStream
    recorder = ros.start(RecorderNode, root=str(tmp_path / 'bags'))
    stream = TelemetryStream(Simulation(resolve(SHORT), model='lateral'), 'run_remote',
                             extra_values=lambda: {'config_source': topics.PARAMS})
    chunk = stream.next()
    for i in range(len(chunk)):
        for topic, rows in chunk.messages.items():
            recorder.inject(topic, time.time_ns(), rows[i].tobytes())
    for topic, _, raw in chunk.events:
        recorder.inject(topic, time.time_ns(), raw)
    ended = time.time_ns()
    time.sleep(END_GRACE_S + 1.0)
    assert recorder.closed == []  # still waiting for the configuration
    recorder.inject(topics.CONFIG, time.time_ns(), serialize_message(String(data='{}')))
    ros.wait_for(lambda: recorder.closed, 10, 'the bag')
    (logged,) = [t for _, t, _ in Bag(recorder.closed[0]).messages([topics.CONFIG])]
    assert logged <= ended


@pytest.mark.parametrize('storage', STORAGE_NAMES)
def test_sigkill_of_the_recorder_loses_at_most_a_second_and_repair_completes_the_bag(ros, tmp_path, storage):
    path, killed_at = _kill_recorder_mid_run(ros, tmp_path, storage)
    bag = Bag(path)
    assert not bag.complete  # no metadata.yaml: the kill gave no chance to write it
    stamps = cdr.TelemetryDecoder().decode(topics.SLIPPERS, [raw for _, _, raw in bag.messages([topics.SLIPPERS])])['stamp']
    assert list(stamps) == [k * 1_000_000 for k in range(len(stamps))]  # in order, no gap
    # the promise itself (at most the last flush interval lost) is test_bag_storage's, on a clock of
    # its own; here the recorder is another process, its backlog the machine's: most of the run is there
    assert stamps[-1] / 1e9 >= killed_at / 2
    counts = {name: topic.count for name, topic in bag.topics.items()}
    result = sled('bag', 'repair', path)
    assert result.returncode == 0, result.stderr
    with AnyReader([path]) as reader:  # rosbags opens the repaired bag
        assert {c.topic: c.msgcount for c in reader.connections if c.msgcount} == {k: v for k, v in counts.items() if v}
    assert (path.parent / f'{path.name}.orig').is_dir()  # the original is kept
    assert 'complete already' in sled('bag', 'repair', path).stdout


def test_splitting_by_size_gives_one_bag_of_several_files(ros, tmp_path):
    _, rec, sim = record_live(ros, tmp_path, split_size_mb=0.5)
    files = sorted(rec.bags[0].glob('*.mcap'))
    assert len(files) >= 4
    with AnyReader([rec.bags[0]]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts['/sled/slippers'] == sim.progress.n_samples
    assert read_run(rec.bags[0]).telemetry['t'][-1] == pytest.approx(2.0)


def test_splitting_by_duration_of_the_recording(tmp_path):
    raw = diag.string_message('x' * 100)
    with BagWriter(tmp_path / 'b', split_duration_s=1.0) as bag:
        for i in range(50):
            bag.write(topics.CONFIG, i * 100_000_000, raw)  # 5 s of log time
    assert len(list((tmp_path / 'b').glob('*.mcap'))) == 5
    with AnyReader([tmp_path / 'b']) as reader:
        assert [c.msgcount for c in reader.connections] == [50]
        assert len(list(reader.messages())) == 50


def test_sqlite3_storage(ros, tmp_path):
    _, rec, sim = record_live(ros, tmp_path, storage='sqlite3')
    assert list(rec.bags[0].glob('*.db3'))
    with AnyReader([rec.bags[0]]) as reader:
        assert {c.topic: c.msgcount for c in reader.connections}['/sled/odom'] == sim.progress.n_samples


def test_writer_refuses_an_existing_bag(tmp_path):
    BagWriter(tmp_path / 'b').close()
    with pytest.raises(BagError, match='never overwritten'):
        BagWriter(tmp_path / 'b')


def test_recorder_paths_stay_inside_bags(tmp_path):
    root = tmp_path / 'bags'
    assert '/' not in safe_name('../../etc/passwd')
    assert not safe_name('../../etc/passwd').startswith('.')
    assert bag_path(root, '', '../../escape').parent == root
    assert bag_path(root, 'sub/run', 'x') == root / 'sub' / 'run'
    with pytest.raises(BagError, match='inside'):
        bag_path(root, '../outside', 'x')
    assert bag_path(root, str(tmp_path / 'elsewhere'), 'x') == tmp_path / 'elsewhere'  # absolute: on purpose
    (root / 'run').mkdir(parents=True)
    assert bag_path(root, '', 'run') == root / 'run_1'  # never overwritten


def test_reference_bag_is_small_and_what_its_command_makes(tmp_path):
    size = sum(f.stat().st_size for f in REFERENCE_BAG.iterdir())
    assert size <= 2_500_000
    result = sled(*REFERENCE_COMMAND, '--out', tmp_path / 'again')
    assert result.returncode == 0, result.stderr
    ours, again = read_run(REFERENCE_BAG), read_run(tmp_path / 'again')
    # it was recorded with the twist in track axes (before REP-103 frames): the motion, converted
    # one way when it was written and back when read, agrees to rounding; the rest bit for bit
    converted = {'vx', 'vy', 'vz', 'wx', 'wy', 'wz', 'ax', 'ay', 'az', 'alpha_x', 'alpha_y', 'alpha_z',
                 'u', 'y_rate', 'z_rate', 'theta_rate', 'psi_rate', 'accel', 'y_accel', 'z_accel', 'theta_accel',
                 'psi_accel'}
    for key, value in ours.telemetry.items():
        if key in converted:
            assert np.abs(value - again.telemetry[key]).max() <= 1e-12 * max(np.abs(value).max(), 1e-9), key
        else:
            assert np.array_equal(value, again.telemetry[key], equal_nan=True), f'{key}: regenerate bags/reference (docs/interface.md)'
    assert sorted(ours.stations) == ['nose', 'payload']
    for station, (t, accel) in ours.stations.items():
        assert np.array_equal(accel, again.stations[station][1]), f'{station}: regenerate bags/reference'


def test_analyze_reports_phases_predictions_and_plots(tmp_path):
    plot = tmp_path / 'run.png'
    result = sled('analyze', REFERENCE_BAG, '--json', '--plot', plot)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report['samples'] == 5487
    assert report['model'] == 'lateral'
    assert report['complete']
    assert set(report['phases']) == {'accelerate', 'coast', 'brake'}
    assert {'front_beam', 'rear_beam', 'yaw'} <= set(report['phases']['coast'])
    coast = report['predicted']['coast']
    assert coast['speed'] == pytest.approx(548.64)
    assert coast['stable']
    assert len(coast['modes']) == 2
    assert plot.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert plot.stat().st_size > 50_000
    text = sled('analyze', REFERENCE_BAG)
    assert text.returncode == 0
    assert 'linear prediction, coast' in text.stdout


def test_analyze_plots_a_vertical_run(tmp_path):
    out = tmp_path / 'vertical'
    assert sled('run', '--config', REPO / 'config/monorail_damper.yaml', '--set', 'profile.hold_s=2', '--out', out).returncode == 0
    result = sled('analyze', out, '--plot', tmp_path / 'v.png')
    assert result.returncode == 0, result.stderr
    assert 'front_vertical' in result.stdout
    assert (tmp_path / 'v.png').exists()


@pytest.mark.parametrize('args, fragment', [
    (lambda d: ['analyze', d / 'missing'], 'no such bag'),
    (lambda d: ['analyze', d], 'not a bag'),
    (lambda d: ['bag', 'repair', d / 'missing'], 'no such bag'),
    (lambda d: ['sweep', '--config', REPO / 'config/holloman_1961.yaml', '--set', 'slipper.play=0:1:3'], 'unknown parameter'),
    (lambda d: ['sweep', '--config', REPO / 'config/holloman_1961.yaml', '--set', 'slipper.play_inner=0:0.001:0'], 'empty grid'),
    (lambda d: ['sweep', '--config', REPO / 'config/holloman_1961.yaml', '--set', 'slipper.play_inner'], 'expected NAME='),
    (lambda d: ['sweep', '--config', REPO / 'config/holloman_1961.yaml', '--set', 'slipper.play_inner=-1:1:3'], 'out of range'),
    (lambda d: ['sweep', '--config', REPO / 'config/holloman_1961.yaml', '--set', 'slipper.play_inner=0:1e-3:2',
                '--seeds', '0'], 'at least 1'),
    (lambda d: ['sweep', '--config', REPO / 'config/holloman_1961.yaml', '--set', 'rail.seed=1:3:3',
                '--seeds', '2'], 'give one of them'),
])
def test_bad_input_to_analyze_sweep_and_bag_gives_one_line_and_status_2(tmp_path, args, fragment):
    result = sled(*args(tmp_path))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert fragment in lines[0], result.stderr
    assert 'Traceback' not in result.stderr


def test_sweep_writes_a_csv_and_plots(tmp_path):
    config = write_params(tmp_path / 'short.yaml', '    profile:\n      u0: 300.0\n      u_max: 300.0\n      hold_s: 2.0\n'
                          '    rail:\n      amplitude: 0.0\n    wind:\n      force: 1500.0\n')
    out = tmp_path / 'grid.csv'
    result = sled('sweep', '--config', config, '--model', 'lateral', '--set', 'slipper.play_inner,slipper.play_outer=2e-4:1e-3:3',
                  '--set', 'slipper.front.stiffness=1e6,2e6', '--out', out, '--workers', '2')
    assert result.returncode == 0, result.stderr
    import csv
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 6
    assert all(r['status'] == 'finished' for r in rows)
    assert [r['slipper.play_inner'] for r in rows] == [r['slipper.play_outer'] for r in rows]
    assert float(rows[0]['front_beam.peak']) > 0
    assert float(rows[0]['front_beam.dominant_hz']) > 0
    for name in ('slipper.play_inner', 'slipper.front.stiffness'):
        assert (tmp_path / f'grid_{name}.png').exists()
    assert '6/6 runs' in result.stderr  # the progress bar
    assert sled('sweep', '--config', config, '--set', 'slipper.play_inner=1e-4:2e-4:2', '--out', out).returncode == 2


def test_sweep_over_rail_seeds_repeats_every_case_on_other_rails(tmp_path):
    config = write_params(tmp_path / 'rough.yaml', '    profile:\n      u0: 300.0\n      u_max: 300.0\n      hold_s: 3.0\n')
    out = tmp_path / 'seeds.csv'
    result = sled('sweep', '--config', config, '--set', 'slipper.play_inner,slipper.play_outer=2e-4,6e-4',
                  '--seeds', '3', '--out', out, '--workers', '2')
    assert result.returncode == 0, result.stderr
    import csv
    rows = list(csv.DictReader(out.open()))
    assert [int(r['rail.seed']) for r in rows] == [1961, 1962, 1963] * 2
    peaks = [float(r['front_beam.peak']) for r in rows[:3]]
    assert len(set(peaks)) == 3  # other rails, other runs: the spread the plot shows
    assert (tmp_path / 'seeds_slipper.play_inner.png').exists()
    assert not (tmp_path / 'seeds_rail.seed.png').exists()  # the seeds are repetitions, not a design axis


def test_sweep_plot_points_are_the_mean_over_the_hidden_axes_and_the_band_their_range():
    from sled_ros.analysis.plot import _over_rest
    rows = [{'play': p, 'seed': s, 'peak': 10 * p + s, 'hz': math.nan if s == 2 else 12.0}
            for p in (2, 1) for s in (0, 1, 2)]
    x, mean, low, high = _over_rest(rows, 'play')
    assert list(x) == [1.0, 2.0]
    assert list(mean['peak']) == [11.0, 21.0]
    assert list(low['peak']) == [10.0, 20.0]
    assert list(high['peak']) == [12.0, 22.0]
    assert list(mean['hz']) == [12.0, 12.0]  # a run without a frequency does not count


def test_demo_records_analyses_and_plots(tmp_path):
    env = dict(os.environ)
    env.pop('ROS_DOMAIN_ID', None)  # the demo leases a domain of its own
    result = subprocess.run([sys.executable, '-P', '-m', 'sled_ros.cli', 'demo', '--out-dir', str(tmp_path / 'bags'),
                             '--config', str(config_file(tmp_path, dict(SHORT, **{'profile.hold_s': 3.0})))],
                            capture_output=True, text=True, timeout=300, env=env)
    assert result.returncode == 0, result.stdout + result.stderr
    bag = Path(next(line.split(maxsplit=1)[1] for line in result.stdout.splitlines() if line.startswith('bag:')))
    plot = Path(next(line.split(maxsplit=1)[1] for line in result.stdout.splitlines() if line.startswith('plot:')))
    assert bag.parent == tmp_path / 'bags'
    assert Bag(bag).complete
    assert plot.exists()
    assert read_run(bag).telemetry['t'][-1] == pytest.approx(3.0)
    assert 'DDS on loopback' in result.stdout


def test_demo_in_real_time_takes_the_run_s_length_and_records_it_whole(tmp_path):
    """--real-time: the 2-s run is paced by the wall clock (so the demo cannot take less), and
    every sample is in the bag."""
    env = dict(os.environ)
    env.pop('ROS_DOMAIN_ID', None)
    start = time.monotonic()
    result = sled('demo', '--real-time', '--out-dir', tmp_path / 'bags', '--config', config_file(tmp_path), env=env)
    elapsed = time.monotonic() - start
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'real time' in result.stdout
    assert elapsed >= 2.0
    bag = Path(next(line.split(maxsplit=1)[1] for line in result.stdout.splitlines() if line.startswith('bag:')))
    assert list(read_run(bag).telemetry['t']) == pytest.approx([k / 1000 for k in range(2001)])


def metadata(bag_dir: Path) -> dict:
    import yaml
    return yaml.safe_load((bag_dir / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


def test_a_bag_starts_when_its_run_does_and_says_kilted(ros, tmp_path):
    """rosbag2's tools take a bag's start and length from metadata.yaml: the latched
    /sled/config that reached a separately started recorder long before the run is logged
    when the run begins, so the bag has no silent lead-in."""
    ros.start(ParamsNode, config_file=str(config_file(tmp_path)))
    rec = ros.start(RecorderNode, root=str(tmp_path / 'bags'))
    ros.wait_for(lambda: rec.has_config, 10, 'the latched configuration')
    before_run = time.time_ns()  # the configuration came before this: the lead-in to avoid
    sim = ros.start(SimulatorNode, time_scale=0.0, min_subscribers=1)
    ros.wait_for(lambda: sim.finished and rec.closed, 60, 'the run and its bag')
    info = metadata(rec.closed[0])
    assert info['ros_distro'] == 'kilted'
    logged = [(topic, t) for topic, t, _ in Bag(rec.closed[0]).messages()]
    first_sample = min(t for topic, t in logged if topic == topics.SLIPPERS)
    start = info['starting_time']['nanoseconds_since_epoch']
    assert start == min(t for _, t in logged)
    assert start >= before_run  # nothing logged before the run existed
    assert start <= first_sample
    assert info['duration']['nanoseconds'] == max(t for _, t in logged) - start
    assert topics.CONFIG in {topic for topic, _ in logged}


def test_reset_with_autostart_begins_a_new_run_and_the_old_bag_closes_at_once(ros, tmp_path):
    ros.start(ParamsNode, config_file=str(config_file(tmp_path, dict(SHORT, **{'profile.hold_s': 30.0}))))
    rec = ros.start(RecorderNode, root=str(tmp_path / 'bags'))
    sim = ros.start(SimulatorNode, time_scale=1.0, min_subscribers=1)
    ros.wait_for(lambda: sim.position_s > 0.5, 10, 'the first run')
    first = sim.progress.run_id
    answer = ros.call('/sled_simulator/reset', Trigger)
    second = sim.progress.run_id
    assert answer.success
    assert f'{second} started at t = 0.000 s' in answer.message
    assert second != first
    assert sim.position_s < 0.5
    assert re.fullmatch(r'run_\d{8}-\d{6}_[0-9a-f]{12}', second)  # random: unique across processes and hosts
    ros.wait_for(lambda: len(rec.closed) == 1, 30, 'the old bag to close')
    assert not sim.finished  # at once: long before the end of the next, 30-s run
    assert rec.closed[0].name == first
    ros.wait_for(lambda: rec.recording_run == second, 5, "the new run's bag")
    stamps = cdr.TelemetryDecoder().decode(topics.SLIPPERS, [r for _, _, r in Bag(rec.closed[0]).messages(
        [topics.SLIPPERS])])['stamp']
    assert len(stamps) > 400
    assert list(stamps) == [k * 1_000_000 for k in range(len(stamps))]  # the old run alone
    counts = {name: topic.count for name, topic in Bag(rec.closed[0]).topics.items() if topics.is_sample_topic(name)}
    for topic in (topics.ODOM, topics.ACCEL, topics.imu_topic('nose'), topics.imu_topic('payload')):
        assert counts[topic] == len(stamps), topic  # every sample whole, the last one too


def test_a_run_s_bag_ends_with_the_run(ros, tmp_path):
    """The simulator repeats its last status after the run (at least once a wall second): the
    bag ends with the status that ended the run and its last samples, nothing after."""
    ros.start(ParamsNode, config_file=str(config_file(tmp_path)))
    rec = ros.start(RecorderNode, root=str(tmp_path / 'bags'))
    sim = ros.start(SimulatorNode, time_scale=0.0, min_subscribers=1)
    ros.wait_for(lambda: sim.finished and rec.closed, 60, 'the run and its bag')
    logged = list(Bag(rec.closed[0]).messages())
    ends = [i for i, (topic, _, raw) in enumerate(logged) if topic == topics.DIAGNOSTICS and any(
        s.name == 'sled_simulator' and {kv.key: kv.value for kv in s.values}.get('state') == 'finished'
        for s in cdr.deserialize(raw, topics.DIAGNOSTICS).status)]
    assert len(ends) == 1  # the status that ended it, not its repeats
    assert all(topics.is_sample_topic(topic) for topic, _, _ in logged[ends[0] + 1:])  # then only its last samples


def test_sled_srs_of_a_recorded_station(tmp_path):
    config = config_file(tmp_path)
    assert sled('run', '--config', config, '--out', tmp_path / 'run').returncode == 0
    result = sled('srs', tmp_path / 'run', '--station', 'nose', '--axis', 'lateral', '--json', '--plot', tmp_path / 's.png')
    assert result.returncode == 0, result.stderr
    srs = json.loads(result.stdout)
    assert {'station', 'axis', 'q', 'frequencies_hz', 'maximax', 'positive', 'negative'} <= set(srs)
    assert srs['frequencies_hz'][0] == 5.0
    assert srs['frequencies_hz'][-1] <= 200.0  # 5 Hz to fs / 5
    assert np.allclose(srs['maximax'], np.maximum(srs['positive'], srs['negative']))
    assert max(srs['maximax']) > 10.0
    assert (tmp_path / 's.png').stat().st_size > 10_000
    analysis = sled('analyze', tmp_path / 'run', '--json')
    assert analysis.returncode == 0, analysis.stderr
    stations = json.loads(analysis.stdout)['stations']
    assert set(stations) == {'nose', 'payload'}
    assert stations['nose']['lateral']['maximax'] == pytest.approx(srs['maximax'])  # the same spectrum
    missing = sled('srs', tmp_path / 'run', '--station', 'tail')
    assert missing.returncode == 2
    assert 'nose, payload' in missing.stderr
    assert 'Traceback' not in missing.stderr
    bad = sled('srs', tmp_path / 'run', '--station', 'nose', '--fmax', '900')
    assert bad.returncode == 2
    assert 'half the sample rate' in bad.stderr


def test_a_recorder_started_with_the_simulator_records_every_station_sample(ros, tmp_path):
    """No sled_params: the simulator runs the reference configuration at once (its two
    stations), and the recorder, started with it, has every sample of every station."""
    rec = ros.start(RecorderNode, root=str(tmp_path / 'bags'))
    sim = ros.start(SimulatorNode, time_scale=0.0, min_subscribers=1, config_wait_s=0.0)
    ros.wait_for(lambda: rec.closed, 60, 'the bag')
    bag = Bag(rec.closed[0])
    n = sim.progress.n_samples
    for station in ('nose', 'payload'):
        stamps = cdr.decode_imu([raw for _, _, raw in bag.messages([topics.imu_topic(station)])], station)['stamp']
        assert list(stamps) == [k * 1_000_000 for k in range(n)], station


class StalledRecorder(RecorderNode):
    """A recorder whose executor thread stops once, for STALL_S, at the run's first odometry
    message (as on a loaded machine): none of its subscriptions is served meanwhile."""
    STALL_S = 2.0

    def create_subscription(self, msg_type, topic, callback, qos_profile, **kwargs):
        if topic == topics.ODOM:
            stalled = []

            def callback(raw, take=callback):
                if not stalled:
                    stalled.append(True)
                    time.sleep(self.STALL_S)
                take(raw)
        return super().create_subscription(msg_type, topic, callback, qos_profile, **kwargs)


def test_a_recorder_stalled_for_2_s_in_a_paced_run_records_every_sample(ros, tmp_path):
    """8 kHz at half speed: the stall leaves 8000 samples of each topic untaken, more than the
    6000 the subscription's and the publisher's histories held before the telemetry's depth was
    sized for it (now 45 000: the whole run fits, so the result does not depend on speed)."""
    config = config_file(tmp_path, {**SHORT, 'profile.hold_s': 1.0})
    ros.start(ParamsNode, config_file=str(config))
    rec = ros.start(StalledRecorder, root=str(tmp_path / 'bags'))
    sim = ros.start(SimulatorNode, time_scale=0.5, rate_hz=8000.0, min_subscribers=1, min_station_subscribers=1)
    ros.wait_for(lambda: sim.finished, 60, 'the run')
    ros.wait_for(lambda: rec.closed, 30, 'the bag to close')
    n = sim.progress.n_samples
    with AnyReader([rec.closed[0]]) as reader:  # an independent reader
        for connection in reader.connections:
            if topics.is_sample_topic(connection.topic) and connection.topic != topics.CLOCK:
                stamps = [cdr.header_stamp(raw) for _, _, raw in reader.messages([connection])]
                assert stamps == [round(k * 1e9 / 8000) for k in range(n)], connection.topic
    assert json.loads(Bag(rec.closed[0]).custom_data[topics.GAPS_KEY])[topics.ODOM]['missing'] == 0


def test_a_recorder_that_misses_samples_says_how_many_and_where_in_its_bag_bag_info_and_analyze(ros, tmp_path):
    """Handed a run with 100 odometry samples left out in the middle and the last 100 of
    /sled/accel never coming (as a subscriber that fell too far behind would), the recorder's
    bag names both gaps, and the commands report them and compute over the samples present."""
    assert sled('run', '--config', config_file(tmp_path), '--out', tmp_path / 'run').returncode == 0
    rec = ros.start(RecorderNode, root=str(tmp_path / 'bags'))
    psi = []  # the yaw of the odometry handed over, by an independent decoding
    for topic, t, raw in Bag(tmp_path / 'run').messages():
        k = round(cdr.header_stamp(raw) / 1e6) if topics.is_sample_topic(topic) else None
        if (topic == topics.ODOM and 500 <= k < 600) or (topic == topics.ACCEL and k > 1900):
            continue
        if topic == topics.ODOM:
            q = cdr.deserialize(raw, topic).pose.pose.orientation
            psi.append(math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y ** 2 + q.z ** 2)))
        rec.inject(topic, t, raw)
    ros.wait_for(lambda: rec.closed, 30, 'the bag to close')
    gaps = json.loads(Bag(rec.closed[0]).custom_data[topics.GAPS_KEY])
    assert gaps[topics.ODOM] == {'missing': 100, 'received': 1901, 'gaps': [[0.5, 0.599]]}
    assert gaps[topics.ACCEL] == {'missing': 100, 'received': 1901, 'gaps': [[1.901, 2.0]]}
    assert gaps[topics.SLIPPERS]['missing'] == 0
    assert rec.missing == 200
    info = sled('bag', 'info', rec.closed[0])
    assert '100 samples missing on /sled/odom (1 gaps: 0.500-0.599 s) (recorded by the recorder)' in info.stdout
    analysis = sled('analyze', rec.closed[0], '--json')
    report = json.loads(analysis.stdout)
    assert report['missing'] == {topics.ACCEL: 100, topics.ODOM: 100}
    assert report['channels']['yaw']['peak'] == pytest.approx(max(map(abs, psi)), rel=1e-12)
    assert not math.isnan(report['channels']['yaw']['dominant_hz'])
    printed = sled('analyze', rec.closed[0]).stdout
    assert 'missing samples: 100 on /sled/accel, 100 on /sled/odom (of 2001)' in printed


def test_the_grid_check_counts_each_missing_sample_once_whether_fed_sample_by_sample_or_whole():
    from sled_ros.telemetry.completeness import TopicGaps
    rng = np.random.default_rng(7)
    for rate in (7.0, 200.0, 3000.0):
        kept = np.sort(rng.choice(600, size=450, replace=False))
        stamps = np.rint(kept * (1e9 / rate)).astype(np.int64)
        live = TopicGaps(rate)
        for stamp in stamps:
            live.add(int(stamp))
        live.end(649)
        assert live.missing == 650 - 450
        assert live.as_dict() == TopicGaps.of_stamps(stamps, rate, 649).as_dict()


@pytest.fixture(scope='module')
def lateral_bag(tmp_path_factory):
    """The issue's 2-s lateral run at 200 Hz: the left slippers never touch their rails."""
    out = tmp_path_factory.mktemp('lateral') / 'run'
    result = sled('run', '--config', REPO / 'config/holloman_1961.yaml', '--set', 'profile.u0=300', '--set',
                  'profile.u_max=300', '--set', 'profile.hold_s=2', '--model', 'lateral', '--rate-hz', '200', '--out', out)
    assert result.returncode == 0, result.stderr
    return out, result.stdout


def test_a_slipper_without_contact_says_so_and_no_number_is_nan(lateral_bag):
    _, printed = lateral_bag
    (left,) = [line for line in printed.splitlines() if line.split()[:1] == ['front_left']]
    assert left.endswith('(no contact)')
    assert not re.search(r'\bnan\b', printed)


def test_the_analysis_of_a_lateral_run_has_nothing_vertical(lateral_bag):
    report = json.loads(sled('analyze', lateral_bag[0], '--json').stdout)
    assert 'vertical_modes_hz' not in report['predicted']
    assert all(set(srs) == {'q', 'lateral'} for srs in report['stations'].values())


def test_the_vertical_srs_of_a_lateral_run_is_refused(lateral_bag):
    result = sled('srs', lateral_bag[0], '--station', 'payload', '--axis', 'vertical')
    assert result.returncode == 2
    assert 'no vertical motion' in result.stderr


def test_a_run_whose_odometry_is_missing_still_analyses(tmp_path):
    """A bag cut short (a SIGINTed demo's) can lack a topic's samples for a whole phase: its
    prediction is left out, and nothing raises (it once ended in numpy's LinAlgError)."""
    from sled_ros.analysis.report import analyze, format_report
    run = read_run(REFERENCE_BAG)
    run.telemetry['u'][:] = np.nan  # as if no /sled/odom had come
    report = analyze(run)
    assert [name for name in report['predicted'] if name != 'vertical_modes_hz'] == []
    assert 'yaw' in format_report(report)


def _header_only(path):
    from mcap.writer import Writer
    with open(path, 'wb') as handle:
        Writer(handle).start(profile='ros2', library='a writer killed at once')  # no message, no footer


@pytest.mark.parametrize('content', ['zero bytes', 'header only'])
def test_repair_of_a_bag_without_a_whole_message_is_refused_and_changes_nothing(tmp_path, content):
    bag = tmp_path / 'cut'
    bag.mkdir()
    file = bag / 'cut.mcap'
    file.write_bytes(b'') if content == 'zero bytes' else _header_only(file)
    before = file.read_bytes()
    result = sled('bag', 'repair', bag)
    assert result.returncode == 2, result.stdout + result.stderr
    assert 'nothing to repair' in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ['cut']  # no .orig, no half-made copy
    assert file.read_bytes() == before
