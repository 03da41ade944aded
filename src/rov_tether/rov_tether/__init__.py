"""Tether impairment relay and two-host rigs for the ROV teleoperation suite."""
