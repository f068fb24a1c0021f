"""Both install routes give the layout `ros2 run` uses (docs/interface.md: Package)."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import sled_ros
from helpers import REPO, repository_files

PREFIX = Path(sys.prefix)
INSTALLED = Path(sled_ros.__file__).resolve().is_relative_to(PREFIX.resolve())


def package_prefix() -> Path | None:
    """Where the installed layout is: this environment's root when sled_ros is imported from it
    (pip), else the ament prefix that has the package (`colcon test` imports the source tree,
    with the workspace's install/sled_ros on AMENT_PREFIX_PATH); None with neither."""
    if INSTALLED:
        return PREFIX
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    except ImportError:
        return None
    try:
        return Path(get_package_prefix('sled_ros'))
    except PackageNotFoundError:
        return None


PACKAGE_PREFIX = package_prefix()
needs_install = pytest.mark.skipif(PACKAGE_PREFIX is None, reason='sled_ros is imported from the source tree and no '
                                   'install is on AMENT_PREFIX_PATH (scripts/bootstrap or colcon build makes one)')


def check_layout(prefix: Path):
    assert (prefix / 'share/ament_index/resource_index/packages/sled_ros').is_file()
    assert (prefix / 'share/sled_ros/package.xml').is_file()
    configs = {p.name for p in (prefix / 'share/sled_ros/config').glob('*.yaml')}
    assert {'holloman_1961.yaml', 'monorail_damper.yaml'} <= configs


@needs_install
def test_the_install_has_the_ament_layout():
    check_layout(PACKAGE_PREFIX)


@needs_install
def test_the_installed_package_loads_its_integrator_built_ahead_of_time():
    """The set-up (scripts/bootstrap, or colcon's install step) built it for the installed source:
    a node's first start does not compile."""
    code = 'from sled_ros.model import dynamics; print(dynamics.built_ahead_of_time(), dynamics.__file__)'
    result = subprocess.run([sys.executable, '-P', '-c', code], capture_output=True, text=True, timeout=60,
                            env={k: v for k, v in os.environ.items() if k != 'SLED_ROS_JIT'})
    built, where = result.stdout.split()
    assert Path(where).resolve().is_relative_to(PACKAGE_PREFIX.resolve())
    assert built == 'True'


@needs_install
def test_sled_command_is_installed():
    command = next(p for p in (PACKAGE_PREFIX / 'bin' / 'sled', PACKAGE_PREFIX / 'lib/sled_ros/sled') if p.exists())
    result = subprocess.run([command, 'modes', '--config', REPO / 'config/holloman_1961.yaml'],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert 'n1 =' in result.stdout


def colcon_workspace(tmp_path: Path) -> Path:
    """A colcon workspace of this checkout, built: the one this suite runs in under `colcon test`
    (scripts/test builds it; its install is on AMENT_PREFIX_PATH), else one built here."""
    if not INSTALLED and PACKAGE_PREFIX is not None and PACKAGE_PREFIX.parent.name == 'install':
        return PACKAGE_PREFIX.parent.parent
    src = tmp_path / 'src' / 'sled_ros'
    for name in repository_files():
        if (REPO / name).is_file():
            (src / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / name, src / name)
    env = dict(os.environ, PATH=f'{PREFIX / "bin"}{os.pathsep}{os.environ["PATH"]}')
    build = subprocess.run(['colcon', 'build'], cwd=tmp_path, capture_output=True, text=True, env=env, timeout=600)
    assert build.returncode == 0, build.stdout + build.stderr
    return tmp_path


@pytest.mark.skipif(shutil.which('colcon', path=str(PREFIX / 'bin')) is None, reason='colcon is not installed')
def test_colcon_build_gives_the_same_layout(tmp_path):
    workspace = colcon_workspace(tmp_path)
    prefix = workspace / 'install' / 'sled_ros'
    check_layout(prefix)
    assert os.access(prefix / 'lib/sled_ros/sled', os.X_OK)
    assert os.access(prefix / 'lib/sled_ros/warmup', os.X_OK)
    # the kernels built ahead of time into the installed package: no compile at the first start
    assert list(prefix.glob('lib/python*/site-packages/sled_ros/model/__pycache__/sled_kernel_*'))
    assert list(prefix.glob('lib/python*/site-packages/sled_ros/analysis/__pycache__/sled_srs_*'))
    # the workspace's setup script puts the package on AMENT_PREFIX_PATH and PYTHONPATH
    env = dict(os.environ, PATH=f'{PREFIX / "bin"}{os.pathsep}{os.environ["PATH"]}')
    probe = subprocess.run(['bash', '-c', 'source install/setup.bash && python -c "import sled_ros, os; '
                            'print(sled_ros.__file__); print(os.environ[\'AMENT_PREFIX_PATH\'])"'],
                           cwd=workspace, capture_output=True, text=True, env=env, timeout=120)
    assert probe.returncode == 0, probe.stderr
    module, ament = probe.stdout.split()
    assert module.startswith(str(prefix))
    assert str(prefix) in ament.split(os.pathsep)


NODES = {'simulator': 'sled_simulator', 'params': 'sled_params', 'analyzer': 'sled_analyzer', 'recorder': 'sled_recorder',
         'foxglove': 'sled_foxglove', 'bringup': 'sled_simulator'}


def ros2_run_path(package: str, executable: str) -> Path:
    """What `ros2 run PACKAGE EXECUTABLE` runs: the package's prefix from the ament index
    (AMENT_PREFIX_PATH), then <prefix>/lib/PACKAGE/EXECUTABLE."""
    from ament_index_python.packages import get_package_prefix
    return Path(get_package_prefix(package)) / 'lib' / package / executable


@needs_install
@pytest.mark.parametrize('executable', sorted(NODES))
def test_ros2_run_finds_and_starts_every_executable(executable, ros, monkeypatch, tmp_path):
    import signal
    import time

    from rcl_interfaces.srv import ListParameters
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(PACKAGE_PREFIX))
    path = ros2_run_path('sled_ros', executable)
    assert os.access(path, os.X_OK), path
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros.domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    args = [str(path), '--ros-args', '-p', 'time_scale:=0.0', '-p', 'config_wait_s:=0.5', '-p', 'port:=0']
    proc = subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path)
    try:
        node = NODES[executable]
        deadline = time.monotonic() + 30
        while True:  # the node answers on its parameter service: it is up, on our domain
            try:
                names = ros.call(f'/{node}/list_parameters', ListParameters, timeout=2.0).result.names
                break
            except TimeoutError:
                assert proc.poll() is None, proc.stdout.read()
                assert time.monotonic() < deadline, f'{executable} did not come up'
        assert 'use_sim_time' in names
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_the_launch_file_describes_every_node_when_launch_ros_is_there():
    """launch_ros is not on PyPI: with a full ROS install (colcon) this runs, here it is skipped."""
    pytest.importorskip('launch_ros')
    import importlib.util

    from launch_ros.actions import Node
    spec = importlib.util.spec_from_file_location('sled_launch', REPO / 'launch' / 'sled.launch.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    nodes = [e for e in module.generate_launch_description().entities if isinstance(e, Node)]
    assert sorted(node.node_executable for node in nodes) == ['analyzer', 'params', 'recorder', 'simulator']


def test_launch_file_is_installed_and_names_every_node():
    import ast
    source = (REPO / 'launch' / 'sled.launch.py').read_text()
    ast.parse(source)  # valid Python (launch_ros is not on PyPI to run it here)
    for executable, node in [('params', 'sled_params'), ('simulator', 'sled_simulator'),
                             ('analyzer', 'sled_analyzer'), ('recorder', 'sled_recorder')]:
        assert f"('{executable}', '{node}')" in source
    if PACKAGE_PREFIX is not None:
        assert (PACKAGE_PREFIX / 'share/sled_ros/launch/sled.launch.py').is_file()


def test_the_launch_file_imports_launch_alone_and_defaults_as_the_simulator():
    """ros2 launch may run on another Python than the package's: the launch file imports only
    launch and launch_ros, and its default model is the simulator's."""
    import ast
    from sled_ros.model.channels import DEFAULT_MODEL
    tree = ast.parse((REPO / 'launch' / 'sled.launch.py').read_text())
    imported = {node.module.split('.')[0] for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    imported |= {alias.name.split('.')[0] for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
    assert imported <= {'launch', 'launch_ros'}
    (default,) = [node.value.value for node in tree.body if isinstance(node, ast.Assign)
                  and getattr(node.targets[0], 'id', '') == 'DEFAULT_MODEL']
    assert default == DEFAULT_MODEL
