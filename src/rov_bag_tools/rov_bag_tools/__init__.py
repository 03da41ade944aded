# SPDX-License-Identifier: Apache-2.0
"""Record, play and inspect rosbag2 bags without rosbag2 (generic, for any ROS 2 stack)."""
