"""The QoS of every topic of the project, defined once (no ROS imports).

The nodes turn these into rclpy profiles, the bag writer into rosbag2's offered_qos_profiles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..model.channels import MAX_RATE_HZ
from .topics import (ANALYSIS, CLOCK, CONFIG, DIAGNOSTICS, FAULTS, IDENTIFICATION, PARAMETER_EVENTS, ROBOT_DESCRIPTION,
                     SAMPLE_TOPICS, TF, TF_STATIC, TopicTable)


@dataclass(frozen=True)
class TopicQos:
    reliable: bool
    depth: int  # KEEP_LAST depth
    transient_local: bool = False


# Telemetry is recorded: reliable, and the publisher keeps RIDE_OUT_S of samples at the top rate
# unacknowledged, so that a subscriber stalled that long (a loaded machine, a paced run) loses
# nothing: with the reader's own history (KEEP_ALL, Fast DDS's limit of 5000 samples) a stall of
# (5000 + depth) / rate_hz is ridden out: 2.25 s at 20 kHz, 45 s at 1 kHz. Past that the
# publisher's history is full and publishing fails (the simulator counts it as dropped). It costs
# memory only while a subscriber is behind: a volatile writer lets go of what every reader has.
RIDE_OUT_S = 2.0
TELEMETRY = TopicQos(reliable=True, depth=math.ceil(RIDE_OUT_S * MAX_RATE_HZ))
# /clock as ROS expects it (rclcpp::ClockQoS, rclpy's TimeSource): best effort, depth 1.
CLOCK_QOS = TopicQos(reliable=False, depth=1)
# The effective configuration: latched, so a late subscriber (or recorder) gets it at once.
CONFIG_QOS = TopicQos(reliable=True, depth=1, transient_local=True)
STATUS = TopicQos(reliable=True, depth=100)
# /sled/faults: every fault of a run, for a test to check its node against (a burst of dropouts a second)
FAULTS_QOS = TopicQos(reliable=True, depth=10000)
# rclpy's qos_profile_parameter_events
PARAMETER_EVENTS_QOS = TopicQos(reliable=True, depth=1000)
# as tf2's broadcasters offer them: /tf reliable, depth 100; /tf_static latched (transient local)
TF_QOS = TopicQos(reliable=True, depth=100)
TF_STATIC_QOS = TopicQos(reliable=True, depth=1, transient_local=True)

TOPIC_QOS = TopicTable({topic: TELEMETRY for topic in SAMPLE_TOPICS}, imu=TELEMETRY)  # /sled/imu/* too
TOPIC_QOS.update({CLOCK: CLOCK_QOS, CONFIG: CONFIG_QOS, IDENTIFICATION: CONFIG_QOS, DIAGNOSTICS: STATUS, ANALYSIS: STATUS,
                  PARAMETER_EVENTS: PARAMETER_EVENTS_QOS, TF: TF_QOS, TF_STATIC: TF_STATIC_QOS,
                  ROBOT_DESCRIPTION: CONFIG_QOS, FAULTS: FAULTS_QOS})
