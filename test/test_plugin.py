"""The pytest plugin as a user meets it: installed with the package, active in any pytest
run, off with -p no:sled_ros; the example of docs/testing.md passes as written."""

import os
import subprocess
import sys

from helpers import REPO

EXAMPLE = REPO / 'docs' / 'examples' / 'test_slipper_alarm.py'


# the nested pytest's environment: not the options of the pytest running this one (colcon test
# passes its own, --junit-xml and the like, through PYTEST_ADDOPTS)
NESTED = {key: value for key, value in os.environ.items() if key != 'PYTEST_ADDOPTS'}


def pytest_run(tmp_path, *args):
    """pytest in a fresh process, outside this repository's configuration."""
    return subprocess.run([sys.executable, '-P', '-m', 'pytest', '-q', '-p', 'no:cacheprovider', '-c', '/dev/null',
                           '--rootdir', str(tmp_path), *args], capture_output=True, text=True, cwd=tmp_path,
                          timeout=300, env=NESTED)


def test_the_documented_example_passes_with_the_installed_plugin(tmp_path):
    result = pytest_run(tmp_path, str(EXAMPLE))
    assert result.returncode == 0, result.stdout[-3000:]
    assert '2 passed' in result.stdout


def test_the_plugin_is_off_with_p_no_sled_ros(tmp_path):
    result = pytest_run(tmp_path, '-p', 'no:sled_ros', str(EXAMPLE))
    assert "fixture 'sled_suite' not found" in result.stdout


PAIR = """
import os, time
from pathlib import Path

def meet(sled_domain_id, me, other):
    # each test holds its lease until the other has written its own: they run at once
    here = Path(os.environ['PAIR_DIR'])
    (here / me).write_text(f"{os.environ.get('PYTEST_XDIST_WORKER')} {sled_domain_id}")
    deadline = time.monotonic() + 60
    while not (here / other).exists():
        assert time.monotonic() < deadline, 'the other worker never came'
        time.sleep(0.05)

def test_a(sled_domain_id):
    meet(sled_domain_id, 'a', 'b')

def test_b(sled_domain_id):
    meet(sled_domain_id, 'b', 'a')
"""


def test_under_pytest_xdist_two_workers_at_once_lease_two_domains(tmp_path):
    (tmp_path / 'test_pair.py').write_text(PAIR)
    result = subprocess.run([sys.executable, '-P', '-m', 'pytest', '-q', '-p', 'no:cacheprovider', '-c', '/dev/null',
                             '--rootdir', str(tmp_path), '-n', '2', 'test_pair.py'], capture_output=True, text=True,
                            cwd=tmp_path, timeout=300, env={**NESTED, 'PAIR_DIR': str(tmp_path)})
    assert result.returncode == 0, result.stdout[-3000:]
    (worker_a, domain_a), (worker_b, domain_b) = ((tmp_path / n).read_text().split() for n in 'ab')
    assert worker_a != worker_b
    assert domain_a != domain_b


def test_the_documented_example_passes_under_pytest_xdist(tmp_path):
    result = pytest_run(tmp_path, '-n', '2', str(EXAMPLE))
    assert result.returncode == 0, result.stdout[-3000:]
    assert '2 passed' in result.stdout


FAULTS_EXAMPLE = REPO / 'docs' / 'examples' / 'test_silence_alarm.py'


def test_the_documented_fault_example_passes_under_two_workers(tmp_path):
    result = pytest_run(tmp_path, '-n', '2', str(FAULTS_EXAMPLE))
    assert result.returncode == 0, result.stdout[-3000:]
    assert '2 passed' in result.stdout
