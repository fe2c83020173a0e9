"""ROS 2 without ROS: message types and CDR (rosbags), rmw_zenoh's key
expressions, attachments and liveliness tokens, and MCAP rosbag2 recordings.

Pure modules; nothing here opens a zenoh session. Importing this package is
cheap: the rosbags typestore is built on first use (:func:`shared.ros2.types.typestore`).
Formats and their sources: docs/ros2.md.
"""
