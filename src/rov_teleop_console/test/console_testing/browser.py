# SPDX-License-Identifier: Apache-2.0
"""Headless Chromium for the console's tests and benchmarks.

Debian's chromium and chromium-driver, driven by selenium. Where they are missing they
are installed with apt-get when this machine allows it (root); nothing downloads a
browser of its own.
"""
from collections.abc import Callable
import os
import shutil
import subprocess
import tempfile
import time

CHROMIUM = '/usr/bin/chromium'
CHROMEDRIVER = '/usr/bin/chromedriver'
# As root Chromium needs --no-sandbox; the rest keep it off the network and quiet.
CHROMIUM_FLAGS = ('--headless', '--no-sandbox', '--disable-gpu', '--disable-quic',
                  '--no-first-run', '--disable-background-networking',
                  '--disable-component-update', '--disable-sync',
                  '--disable-dev-shm-usage', '--window-size=1920,1200')
_INSTALL_ATTEMPTED: list[str] = []


def ensure_chromium() -> str | None:
    """Return None where Chromium and its driver are there, else why they are not.

    Missing ones are installed with apt-get where this process is root.
    """
    if os.path.exists(CHROMIUM) and os.path.exists(CHROMEDRIVER):
        return None
    if _INSTALL_ATTEMPTED:
        return _INSTALL_ATTEMPTED[0]
    if os.geteuid() != 0 or shutil.which('apt-get') is None:
        reason = 'chromium and chromium-driver are not installed, and this machine cannot '\
                 'install them (apt-get as root)'
    else:
        env = {**os.environ, 'DEBIAN_FRONTEND': 'noninteractive'}
        steps = [['apt-get', 'update', '-q'],
                 ['apt-get', 'install', '-y', '-q', 'chromium', 'chromium-driver']]
        reason = ''
        for step in steps:
            done = subprocess.run(step, env=env, capture_output=True, text=True, timeout=900)
            if done.returncode != 0:
                reason = f'{" ".join(step)} failed: {done.stderr.strip()[-300:]}'
                break
        if not reason and not (os.path.exists(CHROMIUM) and os.path.exists(CHROMEDRIVER)):
            reason = 'apt-get installed chromium but /usr/bin/chromium or chromedriver is absent'
    _INSTALL_ATTEMPTED.append(reason)
    return reason or None



def open_chromium(profile: str | None = None, flags: tuple[str, ...] = ()):
    """Open a fresh headless Chromium; returns (driver, profile folder to remove).

    It runs with CHROMIUM_FLAGS, then flags.
    """
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    profile = profile or tempfile.mkdtemp(prefix='console_chromium_')
    for flag in (*CHROMIUM_FLAGS, *flags):
        options.add_argument(flag)
    options.add_argument(f'--user-data-dir={profile}')
    driver = webdriver.Chrome(options=options, service=Service(CHROMEDRIVER))
    driver.set_page_load_timeout(30)
    return driver, profile


def wait_for(predicate: Callable[[], object], timeout: float, what: str,
             period: float = 0.05) -> object:
    """Poll predicate until it returns something true; fail with `what` after timeout."""
    deadline = time.monotonic() + timeout
    last = None
    while time.monotonic() < deadline:
        last = predicate()
        if last:
            return last
        time.sleep(period)
    raise AssertionError(f'timed out after {timeout:g} s waiting for {what} (last: {last!r})')
