"""sled sweep beyond one process: on a Dask cluster of processes, and resumed after an
interruption. The CSV must be the same, byte for byte, whichever way it was made."""

import contextlib
import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from helpers import SHORT, config_file, sled, start_sled
from sled_ros.ros_env import end_processes
from sled_ros.grids import batch_size

BIN = Path(sys.executable).parent
GRID = ['--set', 'slipper.play_inner,slipper.play_outer=1e-4:1.2e-3:12', '--set', 'slipper.front.stiffness=1e6:4e6:10']




def rows_in(path: Path) -> int:
    try:
        return max(path.read_text().count('\n') - 1, 0)
    except FileNotFoundError:
        return 0


def wait_for(predicate, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, f'timed out waiting for {what}'
        time.sleep(0.02)


@pytest.fixture
def config(tmp_path):
    return config_file(tmp_path, SHORT)


@pytest.fixture
def local_csv(tmp_path, config):
    out = tmp_path / 'local.csv'
    result = sled('sweep', '--config', config, '--model', 'lateral', *GRID, '--out', out, '--workers', '2')
    assert result.returncode == 0, result.stderr
    assert rows_in(out) == 120
    return out


@pytest.fixture
def cluster(tmp_path):
    """`dask scheduler` and `dask worker` (two worker processes of one thread), as a user starts
    them; yields (address, the worker nanny process)."""
    info = tmp_path / 'scheduler.json'
    scheduler = subprocess.Popen([BIN / 'dask', 'scheduler', '--host', '127.0.0.1', '--port', '0', '--no-dashboard',
                                  '--scheduler-file', info], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers = None
    try:
        wait_for(lambda: info.exists() and info.stat().st_size > 0, 60, 'the scheduler file')
        address = json.loads(info.read_text())['address']
        workers = subprocess.Popen([BIN / 'dask', 'worker', address, '--nworkers', '2', '--nthreads', '1',
                                    '--no-dashboard'], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        yield address, workers
    finally:
        for proc in (workers, scheduler):  # the workers first: they leave a scheduler still there at once
            if proc:
                end_processes(proc)


def worker_pids(address: str) -> list[int]:
    from distributed import Client
    with Client(address, timeout='20s', set_as_default=False) as client:
        client.wait_for_workers(2, timeout=60)
        return sorted(client.run(os.getpid).values())


def test_a_dask_cluster_writes_the_same_csv_row_for_row_and_a_lost_worker_costs_no_case(tmp_path, config,
                                                                                        local_csv, cluster):
    from distributed import Client
    address, nanny = cluster
    first, second = worker_pids(address)
    out = tmp_path / 'dask.csv'
    with Client(address, timeout='20s', set_as_default=False) as watcher:
        worker_of = {pid: worker for worker, pid in watcher.run(os.getpid).items()}
        sweep = start_sled('sweep', '--config', config, '--model', 'lateral', *GRID, '--out', out, '--scheduler', address)
        try:
            # the moment the first worker holds a batch of the sweep, both workers are stopped
            # (processes of the cluster this test started); while they stand still the
            # scheduler is asked again: a batch there, the sweep not over, so the kill loses
            # one, however fast the machine (else they go on, and the next batch is waited for)
            deadline = time.monotonic() + 120
            while True:
                assert time.monotonic() < deadline, 'the first worker was never given a batch'
                assert sweep.poll() is None, 'the sweep ended before a worker could be lost'
                if watcher.processing([worker_of[first]])[worker_of[first]]:
                    for pid in (first, second):
                        os.kill(pid, signal.SIGSTOP)
                    if watcher.processing([worker_of[first]])[worker_of[first]] and rows_in(out) < 120:
                        break
                    for pid in (first, second):
                        os.kill(pid, signal.SIGCONT)
                time.sleep(0.001)
            os.kill(first, signal.SIGKILL)  # with its batch: it must run again elsewhere
            os.kill(second, signal.SIGCONT)
            stdout, stderr = sweep.communicate(timeout=240)
        finally:
            with contextlib.suppress(ProcessLookupError):
                os.kill(second, signal.SIGCONT)
            end_processes(sweep)
    assert sweep.returncode == 0, stderr
    assert out.read_bytes() == local_csv.read_bytes()
    assert f'on the Dask cluster at {address}' in stdout
    assert '120/120 runs' in stderr
    assert nanny.poll() is None


def refused_by_a_worker(address, config, out, env, cwd=None, sweep_cwd=None, fix=()):
    """A third worker (its environment and folder given) joins; what the sweep, refusing to
    run on that cluster (status 1, no row), says."""
    from distributed import Client
    stranger = subprocess.Popen([BIN / 'dask', 'worker', address, '--nthreads', '1', '--no-dashboard'],
                                env=dict(os.environ, **env), cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        with Client(address, timeout='20s', set_as_default=False) as client:
            client.wait_for_workers(3, timeout=60)
        refused = sled('sweep', '--config', config, '--set', 'slipper.play_inner=1e-4,2e-4', *fix, '--out', out,
                       '--scheduler', address, cwd=sweep_cwd)
    finally:
        end_processes(stranger)
        with Client(address, timeout='20s', set_as_default=False) as client:  # back to the cluster's two
            wait_for(lambda: len(client.nthreads()) == 2, 60, 'the third worker to leave')
    assert refused.returncode == 1, refused.stderr
    assert rows_in(out) == 0
    return refused.stderr


def test_a_worker_without_sled_ros_or_no_cluster_at_all_is_refused_with_a_reason(tmp_path, config, cluster):
    address, _ = cluster
    worker_pids(address)
    fake = tmp_path / 'elsewhere' / 'sled_ros'
    fake.mkdir(parents=True)
    (fake / '__init__.py').write_text('')  # a worker that imports some other sled_ros, without .engine
    stranger = subprocess.Popen([BIN / 'dask', 'worker', address, '--nthreads', '1', '--no-dashboard'],
                                env=dict(os.environ, PYTHONPATH=str(fake.parent)),
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        from distributed import Client
        with Client(address, timeout='20s', set_as_default=False) as client:
            client.wait_for_workers(3, timeout=60)
        refused = sled('sweep', '--config', config, '--set', 'slipper.play_inner=1e-4,2e-4', '--out', tmp_path / 'a.csv',
                       '--scheduler', address)
    finally:
        end_processes(stranger)
    assert refused.returncode == 1, refused.stderr
    assert 'cannot run sled_ros' in refused.stderr, refused.stderr
    assert rows_in(tmp_path / 'a.csv') == 0
    other = tmp_path / 'other' / 'sled_ros'  # a sled_ros of another version
    other.mkdir(parents=True)
    (other / '__init__.py').write_text("__version__ = '0.0.1'\n")
    (other / 'engine.py').write_text('def _worker_check(paths):\n    return "0.0.1", {}\n')
    assert 'has sled_ros 0.0.1, this is' in refused_by_a_worker(address, config, tmp_path / 'c.csv',
                                                                  dict(PYTHONPATH=str(other.parent)))
    here, there = tmp_path / 'here', tmp_path / 'there'  # the same rail.file path, another file on the worker
    for folder, offset in ((here, 0.0), (there, 1e-4)):
        folder.mkdir()
        (folder / 'rail.csv').write_text('x,left,right,vertical\n' + ''.join(
            f'{x},{offset},{offset},0\n' for x in range(-100, 2000, 10)))
    # (the cluster's own workers, in another folder, miss it: which worker answers first varies)
    assert 'does not have rail.file rail.csv as here' in refused_by_a_worker(
        address, config, tmp_path / 'd.csv', {}, cwd=there, sweep_cwd=here, fix=['--fix', 'rail.file=rail.csv'])
    nowhere = sled('sweep', '--config', config, '--set', 'slipper.play_inner=1e-4,2e-4', '--out', tmp_path / 'b.csv',
                   '--scheduler', 'tcp://127.0.0.1:9')
    assert nowhere.returncode == 1, nowhere.stderr
    assert 'cannot connect' in nowhere.stderr, nowhere.stderr


def test_an_interrupted_sweep_resumes_where_it_stopped_and_gives_the_uninterrupted_csv(tmp_path, config, local_csv):
    out = tmp_path / 'resumed.csv'
    sweep = start_sled('sweep', '--config', config, '--model', 'lateral', *GRID, '--out', out, '--workers', '2')
    try:
        wait_for(lambda: rows_in(out) >= 1 or sweep.poll() is not None, 120, 'the first row')
        sweep.send_signal(signal.SIGSTOP)  # it writes no more rows: the Ctrl-C comes mid-sweep, whatever the speed
        assert rows_in(out) < 120, 'the sweep was over before it could be interrupted'
        sweep.send_signal(signal.SIGINT)  # Ctrl-C
        sweep.send_signal(signal.SIGCONT)
        _, stderr = sweep.communicate(timeout=60)
    finally:
        end_processes(sweep)
    done = rows_in(out)
    assert sweep.returncode == 130, stderr
    assert 'interrupted' in stderr, stderr
    assert '--resume' in stderr, stderr
    assert 1 <= done < 120
    with out.open('a') as handle:
        handle.write('0.0001,1000000.0,finis')  # a row cut off mid-line, as by a kill
    again = sled('sweep', '--config', config, '--model', 'lateral', *GRID, '--out', out, '--resume')
    assert again.returncode == 0, again.stderr
    assert f'{done} of 120 cases already in' in again.stdout
    assert out.read_bytes() == local_csv.read_bytes()
    assert sled('sweep', '--config', config, '--model', 'lateral', *GRID, '--out', out, '--resume').returncode == 0


@pytest.mark.parametrize('change, fragment', [
    (['--set', 'slipper.play_inner,slipper.play_outer=1e-4:1.2e-3:11', '--set', 'slipper.front.stiffness=1e6:4e6:10'],
     'axes differs'),
    ([*GRID, '--fix', 'wind.force=1000'], 'configuration differs (wind.force)'),
    ([*GRID, '--model', 'both'], 'model differs'),
])
def test_resume_refuses_another_sweep(tmp_path, config, local_csv, change, fragment):
    args = ['--model', 'lateral', *change] if '--model' not in change else change
    result = sled('sweep', '--config', config, *args, '--out', local_csv, '--resume')
    assert result.returncode == 2, result.stderr
    assert fragment in result.stderr, result.stderr


def test_resume_refuses_a_csv_whose_rows_are_not_the_sweeps_cases(tmp_path, config, local_csv):
    rows = list(csv.reader(local_csv.open()))
    rows[1], rows[2] = rows[2], rows[1]
    with local_csv.open('w', newline='') as handle:
        csv.writer(handle).writerows(rows)
    result = sled('sweep', '--config', config, '--model', 'lateral', *GRID, '--out', local_csv, '--resume')
    assert result.returncode == 2
    assert 'row 1 is not case 1' in result.stderr
    assert sled('sweep', '--config', config, *GRID, '--resume').returncode == 2  # --resume needs --out


@pytest.mark.parametrize('args, fragment', [
    (['--workers', '0'], 'at least 1'),
    (['--workers', '2', '--scheduler', 'tcp://127.0.0.1:8786'], 'its own workers'),
    (['--scheduler', '127.0.0.1'], 'tcp://HOST'),
])
def test_bad_pool_or_cluster_arguments_give_one_line_and_status_2(tmp_path, config, args, fragment):
    result = sled('sweep', '--config', config, *GRID, '--out', tmp_path / 'x.csv', *args)
    assert result.returncode == 2, result.stderr
    assert fragment in result.stderr, result.stderr
    assert not (tmp_path / 'x.csv').exists(), result.stderr


def test_batches_keep_every_slot_busy_and_tasks_large():
    assert batch_size(10_000, 2) == 64  # 157 tasks of about 0.75 s
    assert batch_size(120, 2) == 8
    assert batch_size(3, 16) == 1


def test_sigterm_to_a_sweep_on_a_cluster_leaves_the_cluster_nothing_of_it_to_run(tmp_path, config, cluster):
    from distributed import Client
    address, _ = cluster
    worker_pids(address)  # both workers up
    out = tmp_path / 'dask.csv'
    sweep = start_sled('sweep', '--config', config, '--model', 'lateral', *GRID, '--out', out, '--scheduler', address)
    try:
        with Client(address, timeout='20s', set_as_default=False) as watcher:
            wait_for(lambda: any(watcher.processing().values()) or sweep.poll() is not None, 120, 'a batch on a worker')
            sweep.send_signal(signal.SIGTERM)
            _, stderr = sweep.communicate(timeout=60)
            wait_for(lambda: not any(watcher.processing().values()), 30, 'the cluster to drop the sweep\'s tasks')
    finally:
        end_processes(sweep)
    assert sweep.returncode == 143, stderr
    assert '--resume' in stderr
