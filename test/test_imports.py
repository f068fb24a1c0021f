"""What each `sled` command loads: nothing its path does not need (issue 21), so that a command's
start-up stays what docs/performance.md measures. Each command runs once in a process of its
own that writes, at exit, every module it imported."""

import json
import subprocess
import sys

import pytest

from helpers import REFERENCE, config_file

DRIVER = '''
import atexit, json, sys
out = sys.argv.pop(1)
atexit.register(lambda: open(out, "w").write(json.dumps(sorted(sys.modules))))
from sled_ros.cli import main
sys.argv[0] = "sled"
sys.exit(main())
'''


@pytest.fixture(scope='module')
def loaded(tmp_path_factory):
    """command -> the set of modules a run of it imported."""
    tmp = tmp_path_factory.mktemp('imports')
    short = config_file(tmp)
    commands = {'run': ['run', '--config', str(short), '--out', str(tmp / 'bag')],
                'analyze': ['analyze', str(tmp / 'bag')],
                'srs': ['srs', str(tmp / 'bag'), '--station', 'payload'],
                'modes': ['modes', '--config', str(REFERENCE)],
                'help': ['--help']}
    out = {}
    for name, args in commands.items():  # in this order: analyze and srs read run's bag
        listing = tmp / f'{name}.json'
        done = subprocess.run([sys.executable, '-P', '-c', DRIVER, str(listing), *args], capture_output=True, text=True,
                              timeout=300)
        assert done.returncode == 0, done.stderr
        out[name] = set(json.loads(listing.read_text()))
    return out


NOT_NEEDED = [('modes', m) for m in ('rclpy', 'matplotlib', 'numba', 'scipy', 'rosbags')] + \
             [('analyze', m) for m in ('rclpy', 'matplotlib', 'numba', 'scipy')] + \
             [('srs', m) for m in ('rclpy', 'matplotlib', 'numba', 'scipy')] + \
             [('run', m) for m in ('rclpy', 'matplotlib', 'numba', 'scipy')] + \
             [('help', m) for m in ('numpy', 'rclpy', 'yaml')] + \
             [(c, 'rosbags.typesys.stores.ros2_kilted') for c in ('run', 'analyze', 'srs')] + \
             [(c, 'tempfile') for c in ('modes', 'analyze', 'srs')]  # (only a build or a cache being made)


@pytest.mark.parametrize('command, module', NOT_NEEDED)
def test_a_command_does_not_import_what_its_path_does_not_need(loaded, command, module):
    assert module not in loaded[command]


@pytest.mark.parametrize('command, module', [('run', 'rosbags.rosbag2'), ('analyze', 'numpy')])
def test_the_listing_sees_what_a_command_does_import(loaded, command, module):
    """The check above could pass by seeing nothing: it sees the modules each path needs."""
    assert module in loaded[command]
