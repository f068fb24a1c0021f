"""The run on the wire, without rclpy: topic names and types (`topics`), QoS (`qos`), CDR
templates and codecs (`cdr`), diagnostics (`diagnostics`) and the run as a stream of
serialized messages (`stream`). Imports the model; nothing here imports ROS."""
