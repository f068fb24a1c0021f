"""Shared test set-up. DDS stays on this machine: loopback discovery (unless the caller set
it); each ROS test takes a domain id of its own (see the ros fixtures)."""

import os
from pathlib import Path

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config'
REFERENCE = CONFIG / 'holloman_1961.yaml'
MONORAIL = CONFIG / 'monorail_damper.yaml'


@pytest.fixture
def reference_cfg():
    from sled_ros.model import load_config
    return load_config(REFERENCE)


def config_file(tmp_path: Path, overrides: dict, name: str = 'run.yaml') -> Path:
    """A sled_params file of the reference configuration with `overrides`."""
    from sled_ros.model import resolve
    from sled_ros.model.parameters import to_parameter_yaml
    path = tmp_path / name
    path.write_text(to_parameter_yaml(resolve(overrides)))
    return path


def write_params(path: Path, body: str, node: str = 'sled_params') -> Path:
    """A ROS parameter file whose ros__parameters are `body` (YAML, indented by the caller)."""
    path.write_text(f'{node}:\n  ros__parameters:\n{body}')
    return path


@pytest.fixture
def ros():
    """Nodes in this process on a domain of the test's own; all ended at teardown."""
    from ros_harness import RosHarness
    harness = RosHarness()
    try:
        yield harness
    finally:
        harness.close()
