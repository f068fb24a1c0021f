"""Testing a ROS node against sled telemetry: the pytest plugin and its harness (docs/testing.md).

The plugin (`plugin.py`) is registered as the pytest11 entry point `sled_ros`, so it is
active wherever sled_ros is installed (`-p no:sled_ros` turns it off); importing it loads no
ROS. The harness (`harness.py`) holds the nodes, the executor and the teardown.
"""
