"""Fixtures of the console's tests: headless Chromium, the console as a process."""
from collections.abc import Callable, Iterator
from pathlib import Path
import shutil

import pytest
from rov_teleop_console.browser import ensure_chromium, open_chromium, wait_for


@pytest.fixture
def browser() -> Iterator[Callable[[], object]]:
    """Give a function that opens a fresh headless Chromium (selenium WebDriver).

    Skips the test, saying why, where Chromium is missing and cannot be installed.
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
def out_dir() -> Path:
    """Return the repository's out/console folder (screenshots for the README)."""
    path = Path(__file__).resolve().parents[3] / 'out' / 'console'
    path.mkdir(parents=True, exist_ok=True)
    return path
