"""Fixtures of the bringup tests: the console's browser fixtures, for test_console_chain.

One Chromium set-up for every test that loads the console: the console package's test
support (src/rov_teleop_console/test/console_testing), not a copy.
"""
from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / 'rov_teleop_console' / 'test'))
from console_testing.fixtures import browser, out_dir, start_console  # noqa: F401
