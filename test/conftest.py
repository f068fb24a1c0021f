"""Fixtures (the shared helpers are in helpers.py). DDS stays on this machine: loopback discovery (unless the caller set
it); each ROS test takes a domain id of its own (see the ros fixtures)."""

import os

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

from helpers import REFERENCE  # noqa: E402  (test/ is on the path)


@pytest.fixture
def reference_cfg():
    from sled_ros.model import load_config
    return load_config(REFERENCE)


@pytest.fixture
def ros():
    """Nodes in this process on a domain of the test's own; all ended at teardown."""
    from ros_harness import RosHarness
    harness = RosHarness()
    try:
        yield harness
    finally:
        harness.close()
