<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>sled_ros</name>
  <version>0.4.0</version>
  <description>Emulated telemetry of a rocket sled on a test track: lateral/yaw dynamics with slipper play (Brauns and Melkus 1961) and vertical/pitch dynamics of a monorail sled with elastomer dampers, streamed as ROS 2 topics, recorded as rosbag2 bags and analysed.</description>
  <maintainer email="sled-ros@example.com">sled_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- numba compiles the integrator; rosbags, zstandard and lz4 write and read bags.
       requirements.txt pins every version (rosbags has a pip key only). -->
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-zstandard</exec_depend>
  <exec_depend>python3-lz4</exec_depend>
  <!-- Dask for sweeps on a cluster, foxglove-sdk for the foxglove node. -->
  <exec_depend>python3-distributed</exec_depend>
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-websockets</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
