"""`ros2 launch sled_ros sled.launch.py [params_file:=FILE] [time_scale:=1.0] [model:=both] [namespace:=NS]`:
a launch file, the nodes of sled_ros, each in its own process (bringup runs them in one), the run
recorded from its first sample; `namespace` moves the whole suite (a second sled beside the first)."""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

# a launch file imports launch alone: ros2 launch may run on another Python than the package's
# (a test checks that this is sled_ros.model.channels.DEFAULT_MODEL)
DEFAULT_MODEL = 'both'

NODES = [('params', 'sled_params'), ('simulator', 'sled_simulator'), ('analyzer', 'sled_analyzer'),
         ('recorder', 'sled_recorder')]
# the run waits for the recorder and the analyzer started beside it: both take /sled/slippers and
# every station's /sled/imu topic (the simulator logs when they have matched)
WAIT_FOR = {'min_subscribers': 2, 'min_station_subscribers': 2}


def generate_launch_description():
    params_file = LaunchConfiguration('params_file')
    arguments = [
        DeclareLaunchArgument('params_file', default_value=PathJoinSubstitution(
            [FindPackageShare('sled_ros'), 'config', 'holloman_1961.yaml']),
            description='ROS parameter file (sections sled_params, sled_simulator, ...)'),
        DeclareLaunchArgument('time_scale', default_value='1.0', description='1 real time, 0 as fast as possible'),
        DeclareLaunchArgument('model', default_value=DEFAULT_MODEL, description='lateral, vertical or both'),
        DeclareLaunchArgument('namespace', default_value='', description='the suite\'s namespace (empty: /)'),
    ]
    nodes = [Node(package='sled_ros', executable=executable, name=name, output='screen',
                  namespace=LaunchConfiguration('namespace'),
                  parameters=[params_file] + ([{'time_scale': LaunchConfiguration('time_scale'),
                                                'model': LaunchConfiguration('model'), **WAIT_FOR}]
                                              if name == 'sled_simulator' else []))
             for executable, name in NODES]
    return LaunchDescription(arguments + nodes)
