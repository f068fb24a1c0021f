"""What the tests share (no fixtures: those are in conftest.py): the repository's files, the
short run, parameter files, the `sled` command as a subprocess, the storages."""

import subprocess
import sys
from pathlib import Path

from sled_ros.bag import STORAGES

REPO = Path(__file__).resolve().parents[1]


def repository_files() -> list[str]:
    """The repository's files (relative paths): git's list in a checkout, else every file of the
    tree (a `git archive` copy, as in a colcon workspace), caches left out."""
    if (REPO / '.git').exists():
        return subprocess.run(['git', 'ls-files', '-co', '--exclude-standard'], cwd=REPO, capture_output=True, text=True,
                              check=True).stdout.split()
    return sorted(str(p.relative_to(REPO)) for p in REPO.rglob('*')
                  if p.is_file() and '__pycache__' not in p.parts and '.pytest_cache' not in p.parts)
CONFIG = REPO / 'config'
REFERENCE = CONFIG / 'holloman_1961.yaml'
MONORAIL = CONFIG / 'monorail_damper.yaml'
REFERENCE_BAG = REPO / 'bags' / 'reference'
STORAGE_NAMES = tuple(STORAGES)  # every storage the bag code offers, for parametrized tests

# The short run: 2 s of track at a constant 300 m/s with a steady side wind, so the slippers
# hit the rails from the first second (2001 samples at 1 kHz).
SHORT = {'profile.u0': 300.0, 'profile.u_max': 300.0, 'profile.hold_s': 2.0, 'wind.force': 1500.0}


def config_file(tmp_path: Path, overrides: dict = SHORT, name: str = 'short.yaml') -> Path:
    """A sled_params file of the reference configuration with `overrides`."""
    from sled_ros.model.parameters import resolve
    from sled_ros.model.parameter_files import to_parameter_yaml
    path = tmp_path / name
    path.write_text(to_parameter_yaml(resolve(overrides)))
    return path


def write_params(path: Path, body: str, node: str = 'sled_params') -> Path:
    """A ROS parameter file whose ros__parameters are `body` (YAML, indented by the caller)."""
    path.write_text(f'{node}:\n  ros__parameters:\n{body}')
    return path


def sled_command(*args) -> list[str]:
    """The installed `sled` command as the tests run it (-P: not ./sled_ros)."""
    return [sys.executable, '-P', '-m', 'sled_ros.cli', *map(str, args)]


def sled(*args, cwd=None, timeout: float = 300, **kwargs) -> subprocess.CompletedProcess:
    """Run `sled ARGS` to its end: returncode, stdout, stderr (text)."""
    return subprocess.run(sled_command(*args), capture_output=True, text=True, cwd=cwd, timeout=timeout, **kwargs)


def start_sled(*args, **kwargs) -> subprocess.Popen:
    """Start `sled ARGS` (the caller ends it)."""
    return subprocess.Popen(sled_command(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)


def sled_here(*args, cwd) -> subprocess.CompletedProcess:
    """`sled ARGS` run in this process (sled_ros.cli.main, in `cwd`): what a refusal costs is the
    refusal, not a Python's start. SIGTERM's handler and the working folder are put back."""
    import contextlib
    import io
    import os
    import signal

    from sled_ros import cli
    out, err = io.StringIO(), io.StringIO()
    handler, here = signal.getsignal(signal.SIGTERM), os.getcwd()
    try:
        os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            status = cli.main([str(a) for a in args])
    finally:
        os.chdir(here)
        signal.signal(signal.SIGTERM, handler)
    return subprocess.CompletedProcess(list(args), status, out.getvalue(), err.getvalue())
