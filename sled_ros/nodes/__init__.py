"""The ROS 2 nodes: thin layers between ROS and sled_ros.model / sled_ros.analysis."""
