# SPDX-License-Identifier: Apache-2.0
"""A kinematic BlueROV2 with camera tilt and Newton gripper that speaks MAVLink like ArduSub."""
