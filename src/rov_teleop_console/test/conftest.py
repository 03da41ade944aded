# SPDX-License-Identifier: Apache-2.0
"""Fixtures of the console's tests: headless Chromium, the console as a process."""
from pathlib import Path
import sys

# console_testing (this folder) is test support, not part of the installed package.
sys.path.insert(0, str(Path(__file__).resolve().parent))
from console_testing.fixtures import browser, out_dir, start_console  # noqa: F401
