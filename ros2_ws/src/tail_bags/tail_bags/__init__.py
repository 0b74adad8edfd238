"""Recording and replay of the rig's experiments as rosbag2 (MCAP) bags.

Recording and replay of the rig's experiments: crash-safe MCAP bag writer (rosbag2 layout), ROS-free reader,
recorder and player nodes, bag metadata.
"""
