"""The run's vocabulary on the wire: topic names and types, frames, node names (no rclpy).

Every module that names a topic takes it from here: the stream, the bag reader and writer,
the nodes, the Foxglove view, the analysis of a recorded run.
"""

from __future__ import annotations

import secrets
from datetime import datetime
from typing import Sequence

from ..model.parameters import NODE_NAMES
from ..model.parameters import STATION_NAME

PARAMS, SIMULATOR, ANALYZER, RECORDER, FOXGLOVE, PLAYER = NODE_NAMES  # the nodes' names

CLOCK, ODOM, ACCEL, SLIPPERS = '/clock', '/sled/odom', '/sled/accel', '/sled/slippers'
CONFIG, ANALYSIS, DIAGNOSTICS, PARAMETER_EVENTS = '/sled/config', '/sled/analysis', '/diagnostics', '/parameter_events'
IDENTIFICATION = '/sled/identification'
FAULTS = '/sled/faults'  # the ground truth of injected telemetry faults (sled_ros.telemetry.faults)
IMU_PREFIX, IMU_TYPE = '/sled/imu/', 'sensor_msgs/msg/Imu'
TF, TF_STATIC, TF_TYPE = '/tf', '/tf_static', 'tf2_msgs/msg/TFMessage'
ROBOT_DESCRIPTION = '/robot_description'  # the URDF, latched, as robot_state_publisher offers it
TRACK_FRAME, SLED_FRAME = 'track', 'sled'
# the simulator's statuses say so: /sled/odom's twist and /sled/accel in the sled (body) frame,
# REP-103; recordings whose statuses lack the key have them in track axes (sled_ros.model.frames)
FRAMES_KEY, FRAMES_BODY = 'frames', 'rep103'
# keys of a bag's custom_data (rosbag2 metadata), each a JSON object
PREDICTABILITY_KEY, ENSEMBLE_KEY = 'sled_ros.predictability', 'sled_ros.ensemble'
GAPS_KEY = 'sled_ros.gaps'  # the samples a recorder did not get, per topic
INTERRUPTED_KEY = 'sled_ros.interrupted'  # the recording ended before its run (completeness.interruption)
IMPORT_KEY = 'sled_ros.import'  # where an imported bag came from (sled import's summary)


# ROS's conventions keep these absolute: a namespace moves every other topic of the suite
ABSOLUTE = (CLOCK, TF, TF_STATIC, DIAGNOSTICS, PARAMETER_EVENTS)


def relative(topic: str) -> str:
    """The name a node gives ROS for a project topic: relative, so that ROS resolves it in the
    node's namespace (/sled/odom in /, /track2/sled/odom in /track2), but the ABSOLUTE ones."""
    return topic if topic in ABSOLUTE or not topic.startswith('/') else topic[1:]


def status_name(node: str, namespace: str = '/') -> str:
    """A node's name in its /diagnostics statuses: qualified outside the root namespace
    (track2/sled_simulator), since /diagnostics is absolute and two suites share it."""
    space = namespace.strip('/')
    return f'{space}/{node}' if space else node


def is_status_of(name: str, node: str) -> bool:
    """A status name is `node`'s, in any namespace."""
    return name == node or name.endswith('/' + node)


def timestamp() -> str:
    """The date stamp of generated names (run ids, bags, sweeps): local time, to the second."""
    return datetime.now().strftime('%Y%m%d-%H%M%S')


def new_run_id() -> str:
    """run_<date>-<time>_<12 hex digits>: the time, and 48 random bits, so unique across
    processes and hosts."""
    return f'run_{timestamp()}_{secrets.token_hex(6)}'


def imu_topic(station: str) -> str:
    """/sled/imu/<station>: a station's accelerometer topic."""
    return IMU_PREFIX + station


def is_imu_topic(topic: str) -> bool:
    """/sled/imu/<station> for a valid station name."""
    return topic.startswith(IMU_PREFIX) and STATION_NAME.fullmatch(topic[len(IMU_PREFIX):]) is not None


def station_of(topic: str) -> str:
    """The station of a /sled/imu/<station> topic."""
    if not is_imu_topic(topic):
        raise ValueError(f'{topic}: not a station topic ({IMU_PREFIX}<station>)')
    return topic[len(IMU_PREFIX):]


class TopicTable(dict):
    """The project's fixed topics, and every station's /sled/imu/<station> (given `imu`)."""

    def __init__(self, fixed, imu):
        super().__init__(fixed)
        self.imu = imu

    def __missing__(self, topic):
        if is_imu_topic(topic):
            return self.imu
        raise KeyError(topic)

    def __contains__(self, topic) -> bool:
        return super().__contains__(topic) or is_imu_topic(topic)

    def get(self, topic, default=None):
        return self[topic] if topic in self else default


TOPIC_TYPES = TopicTable({
    CLOCK: 'rosgraph_msgs/msg/Clock',
    ODOM: 'nav_msgs/msg/Odometry',
    ACCEL: 'geometry_msgs/msg/AccelStamped',
    SLIPPERS: 'sensor_msgs/msg/JointState',
    CONFIG: 'std_msgs/msg/String',
    ANALYSIS: 'diagnostic_msgs/msg/DiagnosticArray',
    IDENTIFICATION: 'diagnostic_msgs/msg/DiagnosticArray',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
    PARAMETER_EVENTS: 'rcl_interfaces/msg/ParameterEvent',
    TF: TF_TYPE,
    TF_STATIC: TF_TYPE,
    ROBOT_DESCRIPTION: 'std_msgs/msg/String',
    FAULTS: 'std_msgs/msg/String',
}, IMU_TYPE)
SAMPLE_TOPICS = (ODOM, ACCEL, SLIPPERS, CLOCK)  # one message each per sample
# what the recorder records and the Foxglove view offers by default (a trailing * takes in
# every topic below it: each station's)
DEFAULT_TOPICS = (CLOCK, ODOM, ACCEL, SLIPPERS, IMU_PREFIX + '*', CONFIG, ANALYSIS, DIAGNOSTICS, PARAMETER_EVENTS, TF,
                  TF_STATIC, ROBOT_DESCRIPTION, FAULTS)
# what a recorder makes from the odometry and the configuration instead of taking it (tf2_msgs, which
# rclpy would need for the transforms, has no PyPI wheel; the description is in every bag even
# without sled_params): docs/nodes.md, "Transforms"
DERIVED_TOPICS = (TF, TF_STATIC, ROBOT_DESCRIPTION)


def is_sample_topic(topic: str) -> bool:
    """One message per sample: the four SAMPLE_TOPICS and every station's."""
    return topic in SAMPLE_TOPICS or is_imu_topic(topic)


def wildcards(topics: Sequence[str]) -> tuple[str, ...]:
    """The prefixes of the topics listed with a trailing `*` (each stands for every topic below it)."""
    return tuple(t[:-1] for t in topics if t.endswith('*'))


def station_topics(config, prefixes: tuple[str, ...] = (IMU_PREFIX,)) -> list[str]:
    """Each configured station's /sled/imu topic that the wildcard prefixes take in."""
    topics = [imu_topic(name) for name in config['instruments.stations']]
    return [t for t in topics if prefixes and t.startswith(prefixes)]
