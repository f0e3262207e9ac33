"""What every AV-GeN package shares and that needs no ROS: the one configuration system
(frozen dataclasses from YAML and ROS parameters) and the error users get for bad input."""
