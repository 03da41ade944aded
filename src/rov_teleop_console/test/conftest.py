"""Fixtures of the console's tests: headless Chromium, the console as a process."""
from rov_teleop_console.testing.fixtures import browser, out_dir, start_console  # noqa: F401
