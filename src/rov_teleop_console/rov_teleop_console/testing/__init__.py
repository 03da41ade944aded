"""Test support for the console and the tests that load it (never imported by the node).

`browser`: Debian's headless Chromium driven by selenium. `fixtures`: the pytest fixtures
built on it, shared by this package's tests and rov_teleop_bringup's console chain test.
"""
