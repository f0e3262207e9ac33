"""ROS adapters shared by every node: QoS profiles, parameters from config dataclasses, and
message conversions. The only place (with the node modules) that imports rclpy and messages."""
