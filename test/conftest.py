"""Fixtures (the shared helpers are in helpers.py). DDS stays on this machine: loopback discovery (unless the caller set
it); each ROS test takes a domain id of its own (see the ros fixtures)."""

import os

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
if 'ROS_DOMAIN_ID' not in os.environ:  # (scripts/test sets one; colcon test does not) a domain of the run's own
    from sled_ros.ros_env import DomainLease
    _RUN_DOMAIN = DomainLease()  # held until the run ends
    os.environ['ROS_DOMAIN_ID'] = str(_RUN_DOMAIN.acquire())

from helpers import REFERENCE  # noqa: E402  (test/ is on the path)


@pytest.fixture
def reference_cfg():
    from sled_ros.model import load_config
    return load_config(REFERENCE)


@pytest.fixture
def ros(sled_context):
    """Nodes in this process on a domain of the test's own; all ended at teardown (the
    package's pytest plugin, sled_ros.testing: docs/testing.md)."""
    return sled_context


@pytest.fixture
def small_disk(tmp_path):
    """A 3 MB filesystem of the test's own (tmpfs), unmounted afterwards."""
    import subprocess
    mount = tmp_path / 'disk'
    mount.mkdir()
    done = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=3m', 'tmpfs', str(mount)], capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f'cannot mount a small filesystem here: {done.stderr.strip()}')
    try:
        yield mount
    finally:
        subprocess.run(['umount', '-l', str(mount)], capture_output=True)
