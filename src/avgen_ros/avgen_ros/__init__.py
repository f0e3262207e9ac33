"""The ROS glue every AV-GeN node uses (as Nav2's nav2_util): QoS profiles, message conversions,
parameters from config dataclasses, the lifecycle node base and running a node."""
