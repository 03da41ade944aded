# SPDX-License-Identifier: Apache-2.0
"""Pytest fixtures for tests that load the console in a browser.

Import them into a conftest.py (`from console_testing.fixtures import browser, out_dir,
start_console`, with src/rov_teleop_console/test on sys.path). `start_console` uses the
root conftest's `ros_process` fixture.
"""
from collections.abc import Callable, Iterator
from pathlib import Path
import shutil

import pytest

from console_testing.browser import ensure_chromium, open_chromium, wait_for


@pytest.fixture
def browser() -> Iterator[Callable[[], object]]:
    """Give a function that opens a fresh headless Chromium (selenium WebDriver).

    Skips the test, saying why, where Chromium is missing and cannot be installed. Every
    browser opened is closed, and its profile folder removed, after the test.
    """
    reason = ensure_chromium()
    if reason:
        pytest.skip(reason)
    opened = []

    def open_browser():
        driver, profile = open_chromium()
        opened.append((driver, profile))
        return driver

    yield open_browser
    for driver, profile in opened:
        try:
            driver.quit()
        except Exception:  # noqa: BLE001 - a browser that died already
            pass
        shutil.rmtree(profile, ignore_errors=True)


@pytest.fixture
def start_console(ros_process) -> Callable[..., object]:
    """Give start(port, **params): console_node as a process, once it printed its URL."""
    def start(port: int, **params):
        proc = ros_process('rov_teleop_console', 'console_node',
                           params={'port': port, **params})
        wait_for(lambda: 'console: http' in proc.output() or not proc.alive(), 30,
                 'the console to print its URL')
        assert proc.alive(), proc.output()
        return proc
    return start


@pytest.fixture
def out_dir(request: pytest.FixtureRequest) -> Path:
    """Return the repository's out/console folder (screenshots for the README)."""
    path = Path(request.config.rootpath) / 'out' / 'console'
    path.mkdir(parents=True, exist_ok=True)
    return path
