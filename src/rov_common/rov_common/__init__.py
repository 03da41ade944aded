# SPDX-License-Identifier: Apache-2.0
"""Shared helpers of the ROV teleoperation suite (no nodes)."""
