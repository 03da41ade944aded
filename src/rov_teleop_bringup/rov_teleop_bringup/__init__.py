# SPDX-License-Identifier: Apache-2.0
"""Bring-up of the teleoperation chain: runner, main job, sessions, golden regression."""
