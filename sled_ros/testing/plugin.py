"""pytest fixtures for tests that run sled_ros nodes in-process (docs/testing.md); imports no ROS.

    def test_my_monitor(sled_suite):
        suite = sled_suite(SHORT_RUN)          # simulator, params, analyzer, recorder
        monitor = suite.start(MyMonitor)       # the user's node, on the same executor
        suite.run_to_end()
        assert ...

Fixtures:
    sled_domain_id   a ROS_DOMAIN_ID no other process of this machine holds (leased), with
                     discovery on loopback (unless the caller chose a range)
    sled_context     a fresh rclpy Context on that domain, an executor thread, and a teardown
                     that ends every node started through it, whatever the test's outcome
    sled_suite       a factory: the four sled nodes in this process, from a parameter file or
                     overrides, at time_scale 0 unless asked for real time
"""

from __future__ import annotations

import pytest


@pytest.fixture
def sled_domain_id():
    """A leased ROS_DOMAIN_ID, DDS on loopback and the project's DDS profile."""
    from sled_ros import ros_env
    ros_env.keep_dds_local()
    ros_env.use_project_dds_profile()
    with ros_env.DomainLease() as domain_id:
        yield domain_id


@pytest.fixture
def sled_context(sled_domain_id):
    """A harness: a fresh rclpy Context on the leased domain, an executor thread, and helpers
    (start, probe, call, set_parameters, wait_for); every node it started ends at teardown."""
    from .harness import RosHarness
    harness = RosHarness(sled_domain_id)
    try:
        yield harness
    finally:
        harness.close()


@pytest.fixture
def sled_suite(sled_context, tmp_path):
    """A factory of the sled's four nodes in this process (sled_ros.testing.harness.SledSuite):
    sled_suite(overrides or None, config_file=None, real_time=False, faults=None,
    **simulator_parameters). `faults`: telemetry faults by their names without `faults.`
    ({'dropout.rate': 0.05, 'dead.station': 'nose', ...}: docs/interface.md). Bags go to the
    test's tmp_path. One suite a test."""
    from .harness import SledSuite
    made = []

    def make(overrides=None, config_file=None, real_time=False, faults=None, **simulator_parameters):
        if made:
            raise RuntimeError('one sled_suite a test: it owns the sled node names on the domain')
        overrides = {**(overrides or {}), **{f'faults.{name}': value for name, value in (faults or {}).items()}}
        made.append(SledSuite(sled_context, tmp_path / 'bags', overrides or None, config_file, real_time,
                              simulator_parameters))
        return made[0]

    return make
