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
def ros(sled_context):
    """Nodes in this process on a domain of the test's own; all ended at teardown (the
    package's pytest plugin, sled_ros.testing: docs/testing.md)."""
    return sled_context
