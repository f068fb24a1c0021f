"""Both install routes give the layout `ros2 run` uses (INTERFACE.md: Package)."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import sled_ros
from conftest import REPO

PREFIX = Path(sys.prefix)
INSTALLED = Path(sled_ros.__file__).resolve().is_relative_to(PREFIX.resolve())
needs_install = pytest.mark.skipif(not INSTALLED, reason='sled_ros is imported from the source tree; '
                                   'the installed layout is checked on an install (scripts/bootstrap)')


def check_layout(prefix: Path):
    assert (prefix / 'share/ament_index/resource_index/packages/sled_ros').is_file()
    assert (prefix / 'share/sled_ros/package.xml').is_file()
    configs = {p.name for p in (prefix / 'share/sled_ros/config').glob('*.yaml')}
    assert {'holloman_1961.yaml', 'monorail_damper.yaml'} <= configs


@needs_install
def test_pip_install_has_the_ament_layout():
    check_layout(PREFIX)


@needs_install
def test_sled_command_is_installed():
    result = subprocess.run([PREFIX / 'bin' / 'sled', 'modes', '--config', REPO / 'config/holloman_1961.yaml'],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert 'n1 =' in result.stdout


@pytest.mark.skipif(shutil.which('colcon', path=str(PREFIX / 'bin')) is None, reason='colcon is not installed')
def test_colcon_build_gives_the_same_layout(tmp_path):
    src = tmp_path / 'src' / 'sled_ros'
    files = subprocess.run(['git', 'ls-files', '-co', '--exclude-standard'], cwd=REPO, capture_output=True,
                           text=True, check=True).stdout.split()
    for name in files:
        if (REPO / name).is_file():
            (src / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / name, src / name)
    env = dict(os.environ, PATH=f'{PREFIX / "bin"}{os.pathsep}{os.environ["PATH"]}')
    build = subprocess.run(['colcon', 'build'], cwd=tmp_path, capture_output=True, text=True, env=env, timeout=600)
    assert build.returncode == 0, build.stdout + build.stderr
    prefix = tmp_path / 'install' / 'sled_ros'
    check_layout(prefix)
    assert os.access(prefix / 'lib/sled_ros/sled', os.X_OK)
    # the workspace's setup script puts the package on AMENT_PREFIX_PATH and PYTHONPATH
    probe = subprocess.run(['bash', '-c', 'source install/setup.bash && python -c "import sled_ros, os; '
                            'print(sled_ros.__file__); print(os.environ[\'AMENT_PREFIX_PATH\'])"'],
                           cwd=tmp_path, capture_output=True, text=True, env=env, timeout=120)
    assert probe.returncode == 0, probe.stderr
    module, ament = probe.stdout.split()
    assert module.startswith(str(prefix)) and str(prefix) in ament.split(os.pathsep)
