"""The pytest plugin as a user meets it: installed with the package, active in any pytest
run, off with -p no:sled_ros; the example of docs/testing.md passes as written."""

import subprocess
import sys

from helpers import REPO

EXAMPLE = REPO / 'docs' / 'examples' / 'test_slipper_alarm.py'


def pytest_run(tmp_path, *args):
    """pytest in a fresh process, outside this repository's configuration."""
    return subprocess.run([sys.executable, '-P', '-m', 'pytest', '-q', '-p', 'no:cacheprovider', '-c', '/dev/null',
                           '--rootdir', str(tmp_path), *args], capture_output=True, text=True, cwd=tmp_path,
                          timeout=300)


def test_the_documented_example_passes_with_the_installed_plugin(tmp_path):
    result = pytest_run(tmp_path, str(EXAMPLE))
    assert result.returncode == 0, result.stdout[-3000:]
    assert '2 passed' in result.stdout


def test_the_plugin_is_off_with_p_no_sled_ros(tmp_path):
    result = pytest_run(tmp_path, '-p', 'no:sled_ros', str(EXAMPLE))
    assert "fixture 'sled_suite' not found" in result.stdout
