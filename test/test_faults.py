"""Faults during a run: nodes killed and restarted, a full disk, the extremes of pace and rate."""

import os
import signal
import subprocess
import sys
import time

import pytest

from helpers import config_file
from sled_ros.telemetry import cdr, diagnostics as diag, topics
from sled_ros.bag import Bag, BagError
from sled_ros.nodes.params import ParamsNode
from sled_ros.nodes.recorder import RecorderNode
from sled_ros.nodes.simulator import SimulatorNode

LONG = {'profile.u0': 300.0, 'profile.u_max': 300.0, 'profile.hold_s': 30.0}


class Process:
    """A node in a process of its own (ended, by its PID, whatever happens)."""

    def __init__(self, ros, module, *ros_args, cwd=None):
        env = dict(os.environ, ROS_DOMAIN_ID=str(ros.domain_id))
        self.proc = subprocess.Popen([sys.executable, '-P', '-m', f'sled_ros.nodes.{module}', '--ros-args', *ros_args],
                                     env=env, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)

    def kill(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait(timeout=10)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.kill()


def test_params_killed_and_restarted_the_simulator_carries_on_and_resynchronises(ros, tmp_path):
    sim = ros.start(SimulatorNode, time_scale=1.0, config_wait_s=10.0)
    with Process(ros, 'params', '-p', f'config_file:={config_file(tmp_path, LONG)}'):
        ros.wait_for(lambda: sim.position_s > 0.5, 20, 'the run with sled_params')
        assert sim.config_source == 'sled_params'
    # sled_params is gone (SIGKILL): the simulator keeps its last values and runs on
    before = sim.run_config
    t = sim.position_s
    ros.wait_for(lambda: sim.position_s > t + 1.0, 10, 'the run without sled_params')
    assert sim.run_config == before
    changed = dict(LONG, **{'slipper.play_inner': 1.1e-3, 'slipper.play_outer': 1.1e-3})
    with Process(ros, 'params', '-p', f'config_file:={config_file(tmp_path, changed, "changed.yaml")}'):
        ros.wait_for(lambda: sim.run_config['slipper.play_inner'] == 1.1e-3, 20, 'the new sled_params to be followed')
        assert sim.running
        assert sim.dropped == 0


def test_analyzer_restarted(ros, tmp_path):
    ros.start(ParamsNode, config_file=str(config_file(tmp_path, LONG)))
    probe = ros.probe(topics.ANALYSIS, topics.SLIPPERS)
    sim = ros.start(SimulatorNode, time_scale=1.0, min_subscribers=1)
    with Process(ros, 'analyzer', '-p', 'window_s:=0.5', '-p', 'hop_s:=0.25'):
        ros.wait_for(lambda: len(probe.received[topics.ANALYSIS]) >= 2, 20, 'analyses')
    count = len(probe.received[topics.ANALYSIS])
    with Process(ros, 'analyzer', '-p', 'window_s:=0.5', '-p', 'hop_s:=0.25'):
        ros.wait_for(lambda: len(probe.received[topics.ANALYSIS]) >= count + 2, 20, 'analyses from the new analyzer')
    assert sim.running


def test_recorder_killed_and_restarted_makes_a_new_bag_and_the_old_one_stays_readable(ros, tmp_path):
    ros.start(ParamsNode, config_file=str(config_file(tmp_path, LONG)))
    sim = ros.start(SimulatorNode, time_scale=1.0, min_subscribers=1)
    root = tmp_path / 'bags'
    with Process(ros, 'recorder', '-p', f'root:={root}'):
        ros.wait_for(lambda: sim.position_s > 2.0, 20, 'two seconds')
    with Process(ros, 'recorder', '-p', f'root:={root}'):
        ros.wait_for(lambda: len(list(root.iterdir())) == 2, 20, 'a second bag')
        ros.wait_for(lambda: readable_slippers(sorted(root.iterdir())[1]) > 500, 20, 'half a second in it, on disk')
    first, second = sorted(root.iterdir())
    assert second.name == first.name + '_1'  # the same run, never overwritten
    for path in (first, second):
        bag = Bag(path)
        assert not bag.complete
        assert bag.topics[topics.SLIPPERS].count > 500


def readable_slippers(path) -> int:
    """/sled/slippers messages readable in a bag being written by another process (0 while
    its first flush has not come)."""
    try:
        return sum(1 for _ in Bag(path).messages([topics.SLIPPERS]))
    except BagError:
        return 0


def test_a_full_disk_is_reported_and_recording_stops_cleanly(ros, tmp_path, small_disk):
    ros.start(ParamsNode, config_file=str(config_file(tmp_path, LONG)))
    probe = ros.probe(topics.DIAGNOSTICS)
    recorder = ros.start(RecorderNode, root=str(small_disk))
    sim = ros.start(SimulatorNode, time_scale=0.0, min_subscribers=1)
    ros.wait_for(lambda: recorder.error, 60, 'the disk to fill up')
    assert 'No space left' in recorder.error
    ros.wait_for(lambda: any(s.name == 'sled_recorder' and s.level == diag.ERROR
                             for m in probe.decoded(topics.DIAGNOSTICS) for s in m.status), 10, 'the error on /diagnostics')
    ros.wait_for(lambda: sim.finished, 60, 'the run, which goes on')
    (path,) = [p for p in small_disk.iterdir() if p.is_dir()]
    bag = Bag(path)  # readable up to where the disk was full
    stamps = cdr.TelemetryDecoder().decode(topics.SLIPPERS, [r for _, _, r in bag.messages([topics.SLIPPERS])])['stamp']
    assert len(stamps) > 500  # about 1000 samples' messages (3 kB each, /tf with them) fill the 3 MB
    assert list(stamps) == [k * 1_000_000 for k in range(len(stamps))]


def test_a_subscriber_killed_during_a_fast_run_holds_it_only_until_dds_drops_it(ros, tmp_path):
    """At time_scale 0 the run waits for every reliable subscriber; one that is SIGKILLed
    says nothing, and DDS drops it when its participant's lease (5 s, the project's DDS
    profile) runs out. The run then goes on, and no stall is reported (stall_s is 10 s)."""
    probe = ros.probe(topics.DIAGNOSTICS)
    ros.start(ParamsNode, config_file=str(config_file(tmp_path, dict(LONG, **{'profile.hold_s': 10.0}))))
    with Process(ros, 'analyzer') as analyzer:
        sim = ros.start(SimulatorNode, time_scale=0.0, min_subscribers=1)  # the analyzer
        ros.wait_for(lambda: sim.position_s > 2.0, 30, 'two seconds of the run')
        analyzer.kill()
        killed_at = sim.position_s
    ros.wait_for(lambda: sim.finished, 30, 'the rest of the run')
    assert sim.position_s > killed_at
    errors = [s.message for m in probe.decoded(topics.DIAGNOSTICS) for s in m.status
              if s.name == 'sled_simulator' and s.level == diag.ERROR]
    assert errors == []


@pytest.mark.parametrize('rate_hz, time_scale', [(20000.0, 1.0), (1000.0, 100.0), (5000.0, 1.0)])
def test_a_pace_the_machine_cannot_keep_is_refused_at_start_with_a_reason(tmp_path, rate_hz, time_scale, ros):
    result = subprocess.run([sys.executable, '-P', '-m', 'sled_ros.nodes.simulator', '--ros-args', '-p',
                             f'rate_hz:={rate_hz}', '-p', f'time_scale:={time_scale}'],
                            env=dict(os.environ, ROS_DOMAIN_ID=str(ros.domain_id)), capture_output=True, text=True,
                            timeout=60, cwd=tmp_path)
    assert result.returncode == 2
    assert 'samples per wall second' in result.stdout + result.stderr


def test_the_extremes_that_can_be_kept_run_without_loss(ros, tmp_path):
    ros.start(ParamsNode, config_file=str(config_file(tmp_path, dict(LONG, **{'profile.hold_s': 0.5}))))
    probe = ros.probe(topics.SLIPPERS)
    sim = ros.start(SimulatorNode, time_scale=0.0, rate_hz=20000.0, min_subscribers=1)  # the fastest rate, flow control
    ros.wait_for(lambda: sim.finished, 60, 'the 20 kHz run')
    ros.wait_for(lambda: len(probe.received[topics.SLIPPERS]) == 10001, 10, 'every sample')
    stamps = cdr.TelemetryDecoder().decode(topics.SLIPPERS, probe.received[topics.SLIPPERS])['stamp']
    assert list(stamps) == [k * 50_000 for k in range(10001)]


def test_the_analog_computer_pace(ros, tmp_path):
    """0.25 s simulated at an eighth of real time: the last sample is due 2.0 s after the first
    (wall_start_ns), so the run cannot end sooner, however fast the machine."""
    probe = ros.probe(topics.DIAGNOSTICS)
    ros.start(ParamsNode, config_file=str(config_file(tmp_path, dict(LONG, **{'profile.hold_s': 0.25}))))
    sim = ros.start(SimulatorNode, time_scale=0.125, rate_hz=200.0)
    ros.wait_for(lambda: sim.finished, 20, 'the run')
    seen_end = time.time_ns()
    starts = [int(kv.value) for m in probe.decoded(topics.DIAGNOSTICS) for s in m.status if s.name == 'sled_simulator'
              for kv in s.values if kv.key == 'wall_start_ns' and int(kv.value)]
    assert starts
    assert seen_end - max(starts) >= 2.0e9 - 1e6


def test_at_the_analog_pace_a_recorder_that_joins_late_still_learns_the_run_id(ros, tmp_path):
    """The run's own statuses come once a simulated second, 8 s apart at this pace; the
    simulator speaks at least once a wall second, so a late recorder names its bag after
    the run instead of falling back after run_wait_s."""
    probe = ros.probe(topics.DIAGNOSTICS)
    ros.start(ParamsNode, config_file=str(config_file(tmp_path, dict(LONG, **{'profile.hold_s': 0.5}))))
    sim = ros.start(SimulatorNode, time_scale=0.125, rate_hz=200.0, min_subscribers=0)
    ros.wait_for(lambda: sim.position_s > 0.06, 10, 'half a wall second of the run')
    recorder = ros.start(RecorderNode, root=str(tmp_path / 'bags'), run_wait_s=2.0)
    ros.wait_for(lambda: sim.finished and recorder.closed, 20, 'the run and its bag')
    assert [p.name for p in recorder.bags] == [sim.run_id]
    statuses = [msg.status[0] for msg in probe.decoded(topics.DIAGNOSTICS) if msg.status[0].name == 'sled_simulator']
    running = [float({kv.key: kv.value for kv in s.values}['t_s']) for s in statuses
               if {kv.key: kv.value for kv in s.values}.get('state') == 'running']
    assert len(running) >= 4  # a 0.5-s run's own statuses (once a simulated second) would be one


def test_a_full_disk_during_a_plot_is_status_1_and_leaves_no_half_plot(small_disk):
    """A machine problem, not bad input (docs/interface.md, exit statuses)."""
    from helpers import REFERENCE_BAG, sled
    (small_disk / 'filler').write_bytes(b'\0' * (3 * 1024 * 1024 - 16 * 1024))  # 16 kB left of 3 MB
    result = sled('analyze', REFERENCE_BAG, '--plot', small_disk / 'run.png')
    assert result.returncode == 1, result.stdout + result.stderr
    assert 'No space left' in result.stderr
    assert not (small_disk / 'run.png').exists()


def fill(disk) -> None:
    """Fill the small disk to its last byte."""
    with (disk / 'filler').open('wb') as handle:
        try:
            while True:
                handle.write(b'\0' * 65536)
                handle.flush()
        except OSError:
            pass


def test_a_sweep_that_finds_the_disk_full_leaves_nothing_to_block_the_next(tmp_path, small_disk):
    from helpers import SHORT, config_file, sled
    fill(small_disk)
    out = small_disk / 's.csv'
    sweep = ['sweep', '--config', config_file(tmp_path, SHORT), '--model', 'lateral', '--set',
             'slipper.play_inner=1e-4,2e-4', '--workers', '1', '--out', out]
    full = sled(*sweep)
    assert full.returncode == 1, full.stderr
    assert 'No space left' in full.stderr
    assert sorted(p.name for p in small_disk.iterdir()) == ['filler']
    (small_disk / 'filler').unlink()
    again = sled(*sweep)
    assert again.returncode == 0, again.stderr


def test_an_identification_whose_plot_finds_the_disk_full_still_prints_its_estimates(tmp_path, small_disk):
    from helpers import SHORT, config_file, sled
    from sled_ros import api
    config = config_file(tmp_path, SHORT)
    api.run(config, tmp_path / 'run', rate_hz=200.0)
    fill(small_disk)
    fit = sled('identify', tmp_path / 'run', '--config', config, '--fit', 'slipper.front.stiffness',
               '--rail-from-seed', '--workers', '1', '--plot', small_disk / 'fit.png')
    assert fit.returncode == 1, fit.stderr
    assert fit.stdout.splitlines()[1].startswith('slipper.front.stiffness'), fit.stdout
    assert 'No space left' in fit.stderr
