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


def test_a_message_serialized_through_the_cache_is_what_rosbags_serializes():
    """The second process reads a template's bytes from the cache: they are rosbags' own, and a
    message that differs in one field is not taken for another."""
    T = typestore.TYPESTORE.types
    for x in (1.5, 2.5):
        msg = T['geometry_msgs/msg/Vector3'](x=x, y=-2.0, z=3.0)
        typestore.serialized(msg, 'geometry_msgs/msg/Vector3')  # made, or read, and kept
        assert typestore.serialized(msg, 'geometry_msgs/msg/Vector3') == bytes(
            typestore.TYPESTORE.serialize_cdr(msg, 'geometry_msgs/msg/Vector3'))
