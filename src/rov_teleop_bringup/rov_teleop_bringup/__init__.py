"""Bring-up of the teleoperation chain: runner, main job, sessions, golden regression."""
