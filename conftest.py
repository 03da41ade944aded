"""Fixtures shared by every package's tests: isolated DDS, free ports, real processes.

The tests import the packages from the colcon install space (test.sh sources
install/setup.sh), so they exercise what `ros2 run` would start.
"""
from collections.abc import Callable, Iterator
import os
from pathlib import Path
import random
import time

import pytest

REPO = Path(__file__).resolve().parent
SHARED_DATA = REPO.parent / 'shared' / 'data'

# DDS stays on loopback, and one pytest run gets a domain of its own so that two runs on
# one machine (or a stray node) cannot cross-talk. A ROS_DOMAIN_ID set by the caller wins.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(random.Random(os.getpid()).randint(1, 100)))
os.environ.setdefault('GLOG_minloglevel', '2')
os.environ.setdefault('TF_CPP_MIN_LOG_LEVEL', '2')


@pytest.fixture
def shared_data() -> Path:
    """Root of the real recordings in ../shared/data; skips the test where it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f'real data not present at {SHARED_DATA} (a fresh clone has none)')
    return SHARED_DATA


@pytest.fixture
def free_port() -> Callable[[str], int]:
    """Give a function returning an unused loopback port for 'udp' or 'tcp'."""
    from rov_common.processes import free_port as find_free_port
    return find_free_port


def start_process(package: str, executable: str, args: list[str], log_path: Path,
                  env: dict[str, str] | None = None):
    """Start one executable of the workspace as a real process, its output in a file.

    The process class is the one the chain runner uses (rov_teleop_bringup.chain.Process): alive(),
    stop() (SIGINT, then SIGKILL), output(), and the Popen as .proc.
    """
    from rov_common.processes import executable as resolve
    from rov_common.processes import Process
    return Process(f'{package}/{executable}', [resolve(package, executable), *args],
                   log_path, env)


@pytest.fixture
def ros_process(tmp_path: Path,
                request: pytest.FixtureRequest) -> Iterator[Callable[..., object]]:
    """Start workspace executables as real processes; all are stopped at teardown.

    start(package, executable, *args, params={'name': value}, ros_args=[...]) -> Process
    Parameters become `--ros-args -p name:=value`. Output goes to a log file that is
    printed when the test fails.
    """
    started: list = []

    def start(package: str, executable: str, *args: str, params: dict | None = None,
              ros_args: list[str] | None = None, env: dict[str, str] | None = None
              ):
        argv = list(args)
        extra = list(ros_args or [])
        for key, value in (params or {}).items():
            if isinstance(value, bool):
                value = str(value).lower()
            extra += ['-p', f'{key}:={value}']
        if extra:
            argv += ['--ros-args', *extra]
        log = tmp_path / f'{len(started):02d}_{executable}.log'
        proc = start_process(package, executable, argv, log, env)
        started.append(proc)
        return proc

    yield start
    failed = getattr(request.node, 'rep_call', None)
    for proc in started:
        proc.stop()
        if failed is not None and failed.failed:
            print(f'----- output of {proc.name} -----\n{proc.output()[-4000:]}')


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_makereport(item, call):
    report = yield
    setattr(item, f'rep_{report.when}', report)
    return report


@pytest.fixture
def rclpy_init() -> Iterator[None]:
    """Initialise rclpy for an in-process test node and shut it down afterwards."""
    import rclpy
    rclpy.init()
    try:
        yield
    finally:
        rclpy.try_shutdown()


def spin_until(executor_or_node, predicate: Callable[[], bool], timeout: float) -> bool:
    """Spin until predicate() holds or timeout seconds pass; returns predicate()."""
    import rclpy
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        if hasattr(executor_or_node, 'spin_once') and not isinstance(
                executor_or_node, rclpy.node.Node):
            executor_or_node.spin_once(timeout_sec=0.02)
        else:
            rclpy.spin_once(executor_or_node, timeout_sec=0.02)
    return predicate()


@pytest.fixture
def spin() -> Callable[..., bool]:
    """Return spin_until(executor_or_node, predicate, timeout) for in-process tests."""
    return spin_until
