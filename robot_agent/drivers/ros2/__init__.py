"""The ROS 2 driver: drives a robot that speaks rmw_zenoh, with no ROS installed.

:mod:`.mapping` is the pure part (messages <-> hardware contract); the node
that wires it to zenoh comes later. docs/ros2.md.
"""
