"""The project's type store (sled_ros/telemetry/typestore.py): the project's message types, from
a cache, with the same definitions as rosbags' whole Kilted store."""

import pytest
from rosbags.typesys import Stores, get_typestore

from sled_ros.telemetry import typestore

# the message types of docs/interface.md
PROJECT = ['nav_msgs/msg/Odometry', 'geometry_msgs/msg/AccelStamped', 'sensor_msgs/msg/JointState',
           'sensor_msgs/msg/Imu', 'rosgraph_msgs/msg/Clock', 'std_msgs/msg/String',
           'diagnostic_msgs/msg/DiagnosticArray', 'rcl_interfaces/msg/ParameterEvent']


@pytest.fixture(scope='module')
def kilted():
    return get_typestore(Stores.ROS2_KILTED)


@pytest.mark.parametrize('msgtype', PROJECT)
def test_a_project_type_has_kilteds_definition(kilted, msgtype):
    assert typestore.TYPESTORE.generate_msgdef(msgtype, ros_version=2) == kilted.generate_msgdef(msgtype, ros_version=2)


@pytest.mark.parametrize('msgtype', PROJECT)
def test_a_project_type_has_kilteds_hash(kilted, msgtype):
    assert typestore.TYPESTORE.hash_rihs01(msgtype) == kilted.hash_rihs01(msgtype)


def test_the_project_store_holds_only_what_the_project_uses():
    assert 'sensor_msgs/msg/LaserScan' not in typestore.TYPESTORE.fielddefs


def test_another_type_comes_from_the_whole_kilted_store(kilted):
    assert typestore.for_type('sensor_msgs/msg/LaserScan').hash_rihs01('sensor_msgs/msg/LaserScan') == \
        kilted.hash_rihs01('sensor_msgs/msg/LaserScan')
