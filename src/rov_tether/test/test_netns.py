# SPDX-License-Identifier: Apache-2.0
"""Closing a pair of namespaces ends what is still inside them, never its caller."""
import subprocess
import time

import pytest

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(60)]


def gone(proc: subprocess.Popen, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            return True
        time.sleep(0.05)
    return False


def test_close_ends_an_orphan_left_inside_and_removes_both(two_hosts):
    # A process started in the vehicle's namespace and never stopped by its owner, as a
    # node started while its runner was being stopped: without this it would live on in a
    # namespace no name leads to any more.
    orphan = subprocess.Popen(two_hosts.exec_argv(two_hosts.rov, ['sleep', '60']),
                              start_new_session=True)
    try:
        deadline = time.monotonic() + 10
        while str(orphan.pid) not in subprocess.run(
                ['ip', 'netns', 'pids', two_hosts.rov], capture_output=True,
                text=True).stdout.split():
            assert time.monotonic() < deadline, 'the process never showed in the namespace'
            time.sleep(0.05)
        two_hosts.close()
        assert gone(orphan, 10), 'the orphan outlived its namespace'
        assert orphan.returncode == -9
        listed = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True).stdout
        assert two_hosts.rov not in listed and two_hosts.topside not in listed
    finally:
        if orphan.poll() is None:
            orphan.kill()
            orphan.wait(5)
