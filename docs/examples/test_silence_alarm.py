"""A user's node tested against telemetry faults with the sled_ros pytest plugin (docs/testing.md).

SilenceAlarm raises an alarm on /alarm when a station sends nothing for 50 ms of run time (it
watches each message's stamp, so a paced or a fast run tells it the same), and another when a
station repeats one reading for 50 ms (a stuck sensor). The tests inject a 0.2-s dropout and
a stuck sensor (`sled_suite(..., faults={...})`) and check the alarms against the ground truth
on /sled/faults. They pass under `pytest -n 2` too: each test has a ROS domain of its own.
"""

import json

from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile
from sensor_msgs.msg import Imu
from std_msgs.msg import String

SILENCE_NS = 50_000_000  # 50 ms
STATIONS = ('nose', 'payload')
SHORT_RUN = {'profile.u0': 300.0, 'profile.u_max': 300.0, 'profile.hold_s': 2.0, 'wind.force': 1500.0}


class SilenceAlarm(Node):
    """Publishes 'silent <station> <from_ns>' and 'stuck <station> <from_ns>' on /alarm."""

    def __init__(self, **kwargs):
        super().__init__('silence_alarm', **kwargs)
        self.alarm = self.create_publisher(String, '/alarm', 100)
        self.last = {}  # station -> (stamp [ns], reading, stamp the reading began)
        # every message counts here: KEEP_ALL, so that a busy moment of this node's loses none (a
        # kept-last history would drop the oldest, and the node would see a silence that was not)
        every = QoSProfile(history=HistoryPolicy.KEEP_ALL)
        for station in STATIONS:
            self.create_subscription(Imu, f'/sled/imu/{station}', lambda msg, s=station: self.on_imu(s, msg), every)

    def on_imu(self, station: str, msg: Imu) -> None:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        a = msg.linear_acceleration
        reading = (a.x, a.y, a.z)
        if station in self.last:
            last, previous, since = self.last[station]
            if stamp - last > SILENCE_NS:
                self.alarm.publish(String(data=f'silent {station} {last}'))
            if reading == previous and stamp - since > SILENCE_NS and last - since <= SILENCE_NS:
                self.alarm.publish(String(data=f'stuck {station} {since}'))
            since = since if reading == previous else stamp
        else:
            since = stamp
        self.last[station] = (stamp, reading, since)


def alarms(suite):
    """The alarms the node raised over the run, and the faults the suite injected (/sled/faults)."""
    suite.start(SilenceAlarm)
    heard = suite.probe(('/alarm', String), '/sled/faults')
    suite.run_to_end()
    truth = [json.loads(m.data) for m in heard.decoded('/sled/faults')]
    return [m.data.split() for m in heard.decoded('/alarm')], truth


def test_a_dropout_of_a_fifth_of_a_second_raises_the_silence_alarm(sled_suite):
    suite = sled_suite(SHORT_RUN, faults={'dead.station': 'nose', 'dead.start_s': 1.0, 'dead.end_s': 1.2})
    raised, truth = alarms(suite)
    (dead,) = [f for f in truth if f['kind'] == 'dead']
    assert [a for a in raised if a[0] == 'silent'] == [['silent', 'nose', str(dead['start_ns'] - 1_000_000)]]


def test_a_stuck_sensor_raises_the_stuck_alarm_and_nothing_else(sled_suite):
    suite = sled_suite(SHORT_RUN, faults={'stuck.station': 'payload', 'stuck.start_s': 0.5, 'stuck.end_s': 0.9})
    raised, truth = alarms(suite)
    (stuck,) = [f for f in truth if f['kind'] == 'stuck']
    assert raised == [['stuck', 'payload', str(stuck['start_ns'])]]
