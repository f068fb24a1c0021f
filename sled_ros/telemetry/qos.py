"""The QoS of every topic of the project, defined once (no ROS imports).

The nodes turn these into rclpy profiles, the bag writer into rosbag2's offered_qos_profiles.
"""

from __future__ import annotations

from dataclasses import dataclass

from .topics import ANALYSIS, CLOCK, CONFIG, DIAGNOSTICS, IDENTIFICATION, PARAMETER_EVENTS, SAMPLE_TOPICS, TopicTable


@dataclass(frozen=True)
class TopicQos:
    reliable: bool
    depth: int  # KEEP_LAST depth
    transient_local: bool = False


# Telemetry is recorded: reliable, deep enough to ride out a slow subscriber's hiccup.
TELEMETRY = TopicQos(reliable=True, depth=1000)
# /clock as ROS expects it (rclcpp::ClockQoS, rclpy's TimeSource): best effort, depth 1.
CLOCK_QOS = TopicQos(reliable=False, depth=1)
# The effective configuration: latched, so a late subscriber (or recorder) gets it at once.
CONFIG_QOS = TopicQos(reliable=True, depth=1, transient_local=True)
STATUS = TopicQos(reliable=True, depth=100)
# rclpy's qos_profile_parameter_events
PARAMETER_EVENTS_QOS = TopicQos(reliable=True, depth=1000)

TOPIC_QOS = TopicTable({topic: TELEMETRY for topic in SAMPLE_TOPICS}, imu=TELEMETRY)  # /sled/imu/* too
TOPIC_QOS.update({CLOCK: CLOCK_QOS, CONFIG: CONFIG_QOS, IDENTIFICATION: CONFIG_QOS, DIAGNOSTICS: STATUS, ANALYSIS: STATUS,
                  PARAMETER_EVENTS: PARAMETER_EVENTS_QOS})
