# SPDX-License-Identifier: Apache-2.0
"""Test support for the console and the tests that load it (never installed).

It lives in the console's test folder, outside the installed package, because it needs
pytest and selenium: test dependencies, not run-time ones. The conftest.py files that use
it (this folder's parent, rov_teleop_bringup's tests) put that folder on sys.path.

`browser`: Debian's headless Chromium driven by selenium. `fixtures`: the pytest fixtures
built on it, shared by this package's tests and rov_teleop_bringup's console chain test.
`listener`: a test's own node in a context of its own, to watch a run's topics.
"""
