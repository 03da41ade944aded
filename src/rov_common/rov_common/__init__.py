"""Shared helpers of the ROV teleoperation suite (no nodes)."""
