"""A user's node tested against sled telemetry with the sled_ros pytest plugin (docs/testing.md).

SlipperAlarm raises an alarm on /alarm when a slipper's force passes a limit. The test runs
a 2-s sled run (2001 samples) at time_scale 0, paced by its subscribers, with the alarm node
beside it.
"""

from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import String


class SlipperAlarm(Node):
    """Publishes the slipper's name on /alarm when its force is beyond limit_n [N]."""

    def __init__(self, **kwargs):
        super().__init__('slipper_alarm', **kwargs)
        self.limit = self.declare_parameter('limit_n', 5000.0).value
        self.alarm = self.create_publisher(String, '/alarm', 10)
        # the sled's telemetry is reliable: a reliable subscription takes every sample
        self.create_subscription(JointState, '/sled/slippers', self.on_slippers, QoSProfile(depth=1000))

    def on_slippers(self, msg: JointState) -> None:
        for name, force in zip(msg.name, msg.effort):
            if abs(force) > self.limit:
                self.alarm.publish(String(data=name))


SHORT_RUN = {'profile.u0': 300.0, 'profile.u_max': 300.0, 'profile.hold_s': 2.0, 'wind.force': 1500.0}


def test_the_alarm_sounds_when_the_slippers_hit_the_rails(sled_suite):
    suite = sled_suite(SHORT_RUN)                 # params, recorder, analyzer in this process
    suite.start(SlipperAlarm, limit_n=1000.0)     # the node under test, on the same executor
    alarms = suite.probe(('/alarm', String))
    suite.run_to_end()                            # the simulator runs until its bag is closed
    names = {msg.data for msg in alarms.decoded('/alarm')}
    assert 'front_beam' in names


def test_no_alarm_below_the_limit(sled_suite):
    suite = sled_suite(SHORT_RUN)
    suite.start(SlipperAlarm, limit_n=1e9)
    alarms = suite.probe(('/alarm', String))
    bag = suite.run_to_end()
    assert alarms.received['/alarm'] == []
    assert len(suite.read_bag(bag).telemetry['t']) == 2001   # the recorder took every sample
