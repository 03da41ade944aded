# SPDX-License-Identifier: Apache-2.0
"""ROS 2 to ArduSub MAVLink bridge: commands out, vehicle state and telemetry back."""
