"""Signals to the sled command, on real processes: Ctrl-C (SIGINT to the process group, as a
terminal sends it) and SIGTERM (to the process, as service managers and ros2 launch send it)
end each command with its message and status, close what it writes, mark a cut-short bag,
and leave no process of it running (the process table is read afterwards)."""

import json
import os
import signal
import subprocess
import threading
import time

import pytest
import yaml

from helpers import REFERENCE, REFERENCE_BAG, SHORT, config_file, sled, sled_command

END_S = 20.0  # a command ends this long after the signal at most (it ends in well under 2 s: docs/interface.md)
GONE_S = 10.0  # and every process it started is gone this long after it ended
SWEEP = ['--model', 'lateral', '--set', 'slipper.play_inner,slipper.play_outer=1e-4:1.2e-3:12',
         '--set', 'slipper.front.stiffness=1e6:4e6:10', '--workers', '2']


def wait_for(predicate, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, f'timed out waiting for {what}'
        time.sleep(0.005)


class Session:
    """`sled ARGS` in a session of its own (every process it starts belongs to it), its
    output read as it comes."""

    def __init__(self, *args, cwd):
        self.proc = subprocess.Popen(sled_command(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     cwd=cwd, start_new_session=True)
        self.stdout, self.stderr = [], []
        self._readers = [threading.Thread(target=self._read, args=(s, out), daemon=True)
                         for s, out in ((self.proc.stdout, self.stdout), (self.proc.stderr, self.stderr))]
        for reader in self._readers:
            reader.start()

    @staticmethod
    def _read(stream, into):
        for line in stream:
            into.append(line)

    def processes(self) -> list[str]:
        """The session's live processes (a zombie is not running: it waits for its reaping)."""
        live = []
        for pid in filter(str.isdigit, os.listdir('/proc')):
            try:
                with open(f'/proc/{pid}/stat') as handle:
                    stat = handle.read()
                fields = stat[stat.rfind(')') + 2:].split()
                if int(fields[3]) == self.proc.pid and fields[0] != 'Z':
                    with open(f'/proc/{pid}/cmdline', 'rb') as handle:
                        command = handle.read().replace(b'\0', b' ').decode(errors='replace')
                    live.append(f'{pid} {command[:120]}')
            except (OSError, IndexError, ValueError):  # ended meanwhile
                pass
        return live

    def signal(self, signum: int, group: bool = False) -> None:
        (os.killpg if group else os.kill)(self.proc.pid, signum)

    def end(self) -> int:
        """Its status once it has ended (END_S at most) and every process of its session is gone."""
        self.proc.wait(timeout=END_S)
        for reader in self._readers:
            reader.join(timeout=GONE_S)
        deadline = time.monotonic() + GONE_S
        while self.processes() and time.monotonic() < deadline:
            time.sleep(0.05)
        return self.proc.returncode

    def kill(self) -> None:
        """At teardown: whatever of this session is still running (only its own processes)."""
        for entry in self.processes():
            try:
                os.kill(int(entry.split()[0]), signal.SIGKILL)
            except ProcessLookupError:
                pass
        if self.proc.poll() is None:
            self.proc.wait()

    @property
    def err(self) -> str:
        return ''.join(self.stderr)


@pytest.fixture
def start(tmp_path):
    sessions = []

    def start(*args):
        sessions.append(Session(*args, cwd=tmp_path))
        return sessions[-1]
    yield start
    for session in sessions:
        session.kill()


def pool_running(session: Session) -> bool:
    return len(session.processes()) >= 3  # the command and its two workers (and the resource tracker)


@pytest.mark.parametrize('signum, group, status', [(signal.SIGTERM, False, 143), (signal.SIGINT, True, 130)],
                         ids=['SIGTERM', 'Ctrl-C'])
def test_a_signalled_sweep_ends_its_pool_and_says_how_to_resume(tmp_path, start, signum, group, status):
    out = tmp_path / 's.csv'
    sweep = start('sweep', '--config', config_file(tmp_path, SHORT), *SWEEP, '--out', out)
    wait_for(lambda: (out.exists() and out.read_text().count('\n') >= 2) or sweep.proc.poll() is not None, 120,
             'the first row')
    sweep.signal(signal.SIGSTOP)  # no more rows: the signal comes mid-sweep, however fast the machine
    assert pool_running(sweep), sweep.processes()
    assert out.read_text().count('\n') < 121, 'the sweep was over before it could be signalled'
    sweep.signal(signum, group)
    sweep.signal(signal.SIGCONT)
    assert sweep.end() == status, sweep.err
    assert sweep.processes() == []
    assert '--resume' in sweep.err


def test_a_sweep_killed_outright_takes_its_workers_with_it(tmp_path, start):
    out = tmp_path / 's.csv'
    sweep = start('sweep', '--config', config_file(tmp_path, SHORT), *SWEEP, '--out', out)
    wait_for(lambda: pool_running(sweep) or sweep.proc.poll() is not None, 120, 'the pool')
    sweep.signal(signal.SIGKILL)  # no clean-up can run: the workers must end by themselves
    assert sweep.end() == -signal.SIGKILL
    assert sweep.processes() == []


@pytest.mark.parametrize('signum, group, status', [(signal.SIGTERM, False, 143), (signal.SIGINT, True, 130)],
                         ids=['SIGTERM', 'Ctrl-C'])
def test_a_signalled_identification_ends_its_pool(start, signum, group, status):
    fit = start('identify', REFERENCE_BAG, '--config', REFERENCE, '--workers', '2')
    wait_for(lambda: pool_running(fit) or fit.proc.poll() is not None, 120, 'the pool')
    fit.signal(signum, group)
    assert fit.end() == status, fit.err
    assert fit.processes() == []
    assert 'no estimate' in fit.err


def custom_data(bag) -> dict:
    return yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']['custom_data'] or {}


def test_sigterm_closes_a_runs_bag_marked_as_interrupted(tmp_path, start):
    bag = tmp_path / 'cut'
    run = start('run', '--config', REFERENCE, '--out', bag)
    wait_for(lambda: (bag / 'cut.mcap').exists() or run.proc.poll() is not None, 120, 'the bag')
    run.signal(signal.SIGSTOP)
    assert run.proc.poll() is None, 'the run was over before it could be signalled'
    run.signal(signal.SIGTERM)
    run.signal(signal.SIGCONT)
    assert run.end() == 143, run.err
    assert 'sled run: SIGTERM' in json.loads(custom_data(bag)['sled_ros.interrupted'])['why']
    assert 'interrupted' in sled('bag', 'info', bag).stdout


@pytest.fixture(scope='module')
def interrupted_demo(tmp_path_factory):
    """A real-time demo sent SIGTERM once its bag is being written: (session, bag)."""
    root = tmp_path_factory.mktemp('demo')
    demo = Session('demo', '--real-time', '--out-dir', root, cwd=root)
    try:
        wait_for(lambda: any(root.glob('*/*.mcap')) or demo.proc.poll() is not None, 120, 'the bag')
        assert demo.proc.poll() is None, demo.err
        demo.signal(signal.SIGTERM)
        demo.end()
        yield demo, next(root.glob('*/*.mcap')).parent
    finally:
        demo.kill()


def test_sigterm_ends_the_demo_with_its_bag_closed_and_marked(interrupted_demo):
    demo, bag = interrupted_demo
    assert demo.proc.returncode == 143, demo.err
    assert demo.processes() == []
    assert (bag / 'metadata.yaml').exists()
    assert 'shutdown' in json.loads(custom_data(bag)['sled_ros.interrupted'])['why']
    assert str(bag) in demo.err


def test_analyze_says_how_much_of_the_run_an_interrupted_bag_holds(interrupted_demo):
    _, bag = interrupted_demo
    report = sled('analyze', bag)
    assert report.returncode == 0, report.stderr
    assert 'of a 27.43-s run' in report.stdout


def test_sigterm_ends_a_player(start):
    play = start('play', REFERENCE_BAG)
    wait_for(lambda: 'sled play:' in play.err or play.proc.poll() is not None, 120, 'the player')
    play.signal(signal.SIGTERM)
    assert play.end() == 143, play.err
    assert play.processes() == []
    assert 'interrupted (SIGTERM)' in play.err


@pytest.fixture(scope='module')
def logged_player(tmp_path_factory):
    """`sled play` with its stderr a pipe (not a terminal) until two progress lines: its stderr."""
    play = Session('play', REFERENCE_BAG, cwd=tmp_path_factory.mktemp('play'))
    try:
        wait_for(lambda: sum('s playing' in line for line in play.stderr) >= 2 or play.proc.poll() is not None, 60,
                 'two progress lines')
        play.signal(signal.SIGINT)
        play.end()
        yield play.err
    finally:
        play.kill()


def test_a_player_whose_stderr_is_a_log_prints_a_progress_line_every_few_seconds(logged_player):
    assert logged_player.count('s playing') >= 2, logged_player


def test_a_player_that_waits_for_nobody_does_not_say_it_waits(logged_player):
    assert 'waiting for 0' not in logged_player
