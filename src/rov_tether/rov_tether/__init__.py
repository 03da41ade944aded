# SPDX-License-Identifier: Apache-2.0
"""Tether impairment relay and two-host rigs for the ROV teleoperation suite."""
