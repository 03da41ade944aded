"""Fixtures of the bringup tests: the console's browser fixtures, for test_console_chain.

One Chromium set-up for every test that loads the console: the console package's test
support (rov_teleop_console.testing), not a copy.
"""
from rov_teleop_console.testing.fixtures import browser, out_dir, start_console  # noqa: F401
