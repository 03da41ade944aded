# SPDX-License-Identifier: Apache-2.0
"""Fixtures shared by every package's tests: isolated DDS, free ports, real processes.

The tests import the packages from the colcon install space (test.sh sources
install/setup.sh), so they exercise what `ros2 run` would start.

Every test module states its tier (README, "Test tiers"): `unit`, `node`, `e2e` or
`chain`; a module that does not fails its collection.
"""
import ast
from collections.abc import Callable, Iterator
import contextlib
import functools
import itertools
import os
from pathlib import Path
import random
import re
import time

import pytest

REPO = Path(__file__).resolve().parent
SHARED_DATA = REPO.parent / 'shared' / 'data'
TIERS = ('unit', 'node', 'e2e', 'chain')

# DDS stays on loopback, and one pytest run is a ROS graph of its own: a domain that no
# participant on this host uses, leased (locked) for the whole run, so that two runs on one
# machine, a chain run or a live stack on domain 0 cannot cross-talk. A ROS_DOMAIN_ID set
# by the caller wins.
#
# Under pytest-xdist every worker is a graph of its own too: the workers inherit the
# controller's environment, so each one leases a domain of its own (a ROS_DOMAIN_ID the
# caller set cannot serve several workers at once without their tests cross-talking).
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
_DOMAIN_LEASE = None
if os.environ.get('PYTEST_XDIST_WORKER'):
    os.environ.pop('ROS_DOMAIN_ID', None)
if not os.environ.get('ROS_DOMAIN_ID', '').strip():
    try:
        from rov_common.domains import lease_free_domain
        _DOMAIN_LEASE = lease_free_domain()
        os.environ['ROS_DOMAIN_ID'] = str(_DOMAIN_LEASE.domain_id)
    except ImportError:  # the workspace is not built/sourced: only ROS-free tests can run
        os.environ['ROS_DOMAIN_ID'] = str(random.Random(os.getpid()).randint(1, 100))
os.environ.setdefault('GLOG_minloglevel', '2')
os.environ.setdefault('TF_CPP_MIN_LOG_LEVEL', '2')


# -- tiers ----------------------------------------------------------------------------
# Every test module states its tier at its top: `pytestmark = pytest.mark.unit` (or node,
# e2e, chain). A test of another tier than its module's says so with its own mark (on the
# function or its class); the closest tier mark wins, and the farther ones are dropped from
# that test's markers, so that it is in exactly one tier (`-m` selects it under that one
# only). A module that states no tier fails its collection (pytest_make_collect_report).
TIER_HELP = ('states no test tier: put `pytestmark = pytest.mark.unit` (or node, e2e, '
             'chain) at its top (README, "Test tiers")')


def tier_of(item: pytest.Item) -> str | None:
    """Return the tier a test belongs to: its closest tier mark, or None where it has none."""
    for marker in item.iter_markers():
        if marker.name in TIERS:
            return marker.name
    return None


def _in_one_tier(item: pytest.Item, tier: str) -> None:
    """Drop the tier marks other than tier from item's markers (the closest one won)."""
    if {m.name for m in item.iter_markers()} & set(TIERS) == {tier}:
        return
    markers_with_node = item.iter_markers_with_node

    def only_its_tier(name: str | None = None):
        return ((node, mark) for node, mark in markers_with_node(name)
                if mark.name not in TIERS or mark.name == tier)
    item.iter_markers_with_node = only_its_tier


@pytest.hookimpl(wrapper=True)
def pytest_make_collect_report(collector: pytest.Collector):
    report = yield
    if isinstance(collector, pytest.Module) and report.passed and \
            not {m.name for m in collector.own_markers} & set(TIERS):
        report.outcome = 'failed'
        path = collector.path
        report.longrepr = f'{path.relative_to(REPO) if path.is_relative_to(REPO) else path} ' \
            f'{TIER_HELP}'
        report.result = []
    return report


# -- parallel runs (pytest-xdist, ./test.sh) -------------------------------------------
# The whole suite spreads over WORKERS processes, a test file at a time (`--dist loadfile`,
# so a module-scoped fixture is set up once). What must not run beside its own kind is one
# unit of work, its files one after another on one worker: the whole-chain runs (each
# takes most of a core for a minute or more) and the tether's delivery and timing checks
# through the relay. The chain runs are the critical path (about 7 min one after another),
# so they are two units, 'chain' (the golden jobs, then test_whole_chain's other runs) and
# 'chain_b', which start at once: at most two chain runs at a time, and none beside the
# golden jobs, which run alone (`alone` below; chain_b's first test waits for them). The
# light files, the tether unit and the rest follow (_schedule_rank). (xdist's own
# `loadgroup` cannot be used: it renames node ids, which pytest 9 no longer allows.)
# test_parallel.py checks that every whole-chain test is in one of CHAIN_GROUPS.
# Four: with the real-time waits taken out of the e2e files, a fourth worker fills the
# cores the waits left idle (pytest 6 min 32-36 s against 7 min 21 s to 8 min 9 s on
# three; docs/benchmarks.md, "Where the wall time went").
WORKERS = 4
UNIT_WORKERS = 2
# The whole suite runs on WORKERS unless ROV_TEST_PARALLEL=0 (README, "Tests"): in
# parallel it takes 7-8 min from a fresh clone instead of 21; the golden jobs run alone
# (docs/benchmarks.md, "After the merge: parallel by default").
PARALLEL_DEFAULT = '1'
CHAIN_GROUPS = ('chain', 'chain_b')
SERIAL_GROUPS = {
    'chain': ('src/rov_teleop_bringup/test/test_whole_chain.py',),
    'chain_b': ('src/rov_teleop_bringup/test/test_inputs.py',
                'src/rov_teleop_bringup/test/test_console_chain.py',
                'src/rov_teleop_bringup/test/test_tether_main_job.py',
                'src/rov_teleop_bringup/test/test_main_job_stop.py'),
    'tether': ('src/rov_tether/test/',),
}


def serial_group(nodeid: str) -> str | None:
    """Return the serial group of a test (by its node id's file), or None."""
    path = nodeid.split('::', 1)[0]
    for name, prefixes in SERIAL_GROUPS.items():
        if any(path.startswith(prefix) for prefix in prefixes):
            return name
    return None


def pytest_xdist_auto_num_workers(config: pytest.Config) -> int:
    """Give `-n auto` (./test.sh) its workers: WORKERS for the whole suite, else fewer.

    The unit tier alone (`-m unit` over the test paths) gets UNIT_WORKERS: it is ROS-free
    and parallelises: two workers bring it from 31-33 s to about 26 s where the machine
    has a core free (no gain where it has none: docs/benchmarks.md). Any other run
    narrowed by -m, -k or paths stays in one process: a few selected tests gain nothing
    from the workers' start-up. The whole suite runs on WORKERS unless ROV_TEST_PARALLEL
    is 0 (PARALLEL_DEFAULT when unset), then serially. ROV_TEST_WORKERS overrides.
    """
    given = os.environ.get('ROV_TEST_WORKERS', '').strip()
    if given:
        return int(given)
    whole = config.args_source == pytest.Config.ArgsSource.TESTPATHS and \
        not config.option.keyword
    markexpr = (config.option.markexpr or '').strip()
    if whole and markexpr == 'unit':
        return UNIT_WORKERS
    parallel = os.environ.get('ROV_TEST_PARALLEL', PARALLEL_DEFAULT).strip() == '1'
    return WORKERS if whole and not markexpr and parallel else 0


def pytest_xdist_make_scheduler(config: pytest.Config, log):
    """Schedule `--dist loadfile` with each serial group as one unit, in collection order."""
    if config.getvalue('dist') != 'loadfile':
        return None
    from xdist.scheduler import LoadScopeScheduling

    class SerialGroupsFirst(LoadScopeScheduling):
        def __init__(self, config: pytest.Config, log=None) -> None:
            super().__init__(config, log)
            # The workers list the groups first (pytest_collection_modifyitems): keep
            # that order rather than the largest units first.
            config.option.loadscopereorder = False

        def _split_scope(self, nodeid: str) -> str:
            return serial_group(nodeid) or nodeid.split('::', 1)[0]

    return SerialGroupsFirst(config, log)


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        tier = tier_of(item)
        item.rov_tier = tier
        if tier is not None:
            _in_one_tier(item, tier)
    if hasattr(config, 'workerinput'):  # an xdist worker: the order of the work units
        items.sort(key=_schedule_rank(items, config))


def _schedule_rank(items: list[pytest.Item], config: pytest.Config
                   ) -> Callable[[pytest.Item], tuple[int, float]]:
    """Order the tests for the workers, who take units of work in this order.

    The chain unit first, and in it the runs that must run alone (ALONE_FIXTURE, the
    golden jobs): they start at once, while the other workers take the light files (unit
    and node tiers only: in-process, no process of their own) and then the tether unit
    and the rest, whose tests wait anyway while those runs go on (pytest_runtest_protocol).
    """
    light: dict[str, bool] = {}
    # In a run of the unit tier alone, the files whose tests ask the longest timeouts (0
    # where none sets one) go first, so that no worker is left alone at the end with a long
    # one (the labelled video in test_offline took the last 9 s of the tier's 22 on one
    # worker while the other stood idle). Not in the whole suite: there it moved the
    # CPU-heavy files beside the tether's timing checks, which failed twice (ci20, ci21).
    by_asks = (config.option.markexpr or '').strip() == 'unit'
    asks: dict[str, float] = {}
    for item in items:
        path = item.nodeid.split('::', 1)[0]
        light[path] = light.get(path, True) and getattr(item, 'rov_tier', '') in LIGHT_TIERS
        mark = item.get_closest_marker('timeout')
        asked = float(mark.args[0]) if mark is not None and mark.args else 0.0
        asks[path] = max(asks.get(path, 0.0), asked)

    def rank(item: pytest.Item) -> tuple[int, float]:
        group = serial_group(item.nodeid)
        if group in CHAIN_GROUPS:
            return 0, 0 if ALONE_FIXTURE in item.fixturenames else 1 + (group != 'chain')
        if group is not None:
            return 2, 0
        path = item.nodeid.split('::', 1)[0]
        return (1 if light[path] else 3), -asks[path] if by_asks else 0
    return rank


# -- runs that must run alone (the golden jobs) ------------------------------------------
# The golden comparison holds the chain to 250 ms, and one input later than the mapping
# node's joy_timeout (0.5 s) disengages it, which shifts the whole rest of the run. In a
# parallel run the tests that need ALONE_FIXTURE (two_main_jobs) therefore run with no
# process-starting test beside them: while the fixture's runs go on, a test of the e2e or
# chain tier on another worker waits before it starts (outside its timeout), and the
# fixture waits for those already running to end. Two locks make this a barrier no stream
# of tests can starve: the gate (held exclusively by the alone run, shared for a moment by
# each heavy test on its way in) and the run lock (shared by heavy tests while they run).
# Light tests (in-process, in the test session's one CPU share) go on beside it, on one
# worker at a time: a light test that finds the gate closed takes the light slot first.
ALONE_FIXTURE = 'alone'
LIGHT_TIERS = ('unit', 'node')
# How long a heavy test waits for the run alone to be done, at most (s): a worker lost
# before its end must not hold the others for ever.
ALONE_WAIT_LIMIT = 600.0


def _barrier_files(config: pytest.Config) -> tuple[Path, ...] | None:
    """Return the barrier's files of this parallel run (locks, done mark), or None."""
    if not hasattr(config, 'workerinput'):
        return None
    # Every worker's basetemp is <the run's basetemp>/popen-gwN: the parent is the run's.
    base = config._tmp_path_factory.getbasetemp().parent
    return tuple(base / f'alone.{name}' for name in ('gate', 'run', 'light', 'done'))


class _Barrier:
    """Hold the barrier's locks (fcntl.flock) for a run alone, a heavy or a light test."""

    def __init__(self, config: pytest.Config, role: str, after_alone: bool = False) -> None:
        self.files = _barrier_files(config)
        self.role = role    # 'alone', 'heavy' or 'light'
        # A heavy test of a run that has a run alone waits until it is done: started at
        # once on another worker, it would pass the gate before the run alone closes it,
        # and the run alone would then wait for it (a minute for a chain run).
        self.after_alone = after_alone
        # A light test that found a run alone going on and took the light slot to run
        # beside it (test_parallel.py reads this off the test item).
        self.beside_alone = False
        self._held: list = []

    def __enter__(self) -> '_Barrier':
        if self.files is None:
            return self
        import fcntl
        if self.role == 'heavy' and self.after_alone:
            deadline = time.monotonic() + ALONE_WAIT_LIMIT
            while not self.files[3].exists() and time.monotonic() < deadline:
                time.sleep(0.5)
        gate, run, light = (open(path, 'a') for path in self.files[:3])
        if self.role == 'alone':
            fcntl.flock(gate, fcntl.LOCK_EX)
            fcntl.flock(run, fcntl.LOCK_EX)
            self._held = [gate, run]
            light.close()
        elif self.role == 'heavy':
            fcntl.flock(gate, fcntl.LOCK_SH)
            fcntl.flock(run, fcntl.LOCK_SH)
            gate.close()  # through the gate: the next run alone may close it behind
            self._held = [run]
            light.close()
        else:
            try:
                fcntl.flock(gate, fcntl.LOCK_SH | fcntl.LOCK_NB)
            except BlockingIOError:   # a run alone: one light test at a time beside it
                fcntl.flock(light, fcntl.LOCK_EX)
                self._held = [light]
                self.beside_alone = True
            else:
                light.close()
            gate.close()
            run.close()
        return self

    def __exit__(self, *exc) -> None:
        if self.files is not None and self.role == 'alone':
            self.files[3].touch()
        for lock in reversed(self._held):
            lock.close()  # closing the last descriptor releases the flock
        self._held = []


@pytest.fixture(scope='module')
def alone(request: pytest.FixtureRequest) -> Callable[[], _Barrier]:
    """Give a context manager inside which no e2e or chain test of another worker runs.

    For runs held to real-time tolerances (the golden jobs); a no-op in a serial run.
    """
    return lambda: _Barrier(request.config, 'alone')


# -- not importing what -m would deselect -----------------------------------------------
# A tier is known only once a module is imported, and importing every node and e2e module
# (rclpy, message types, the console's server, selenium) only to deselect it cost about a
# second of `-m unit`. A module whose `pytestmark` names a tier can only hold tests with
# the tier marks its text names, so where -m is false for every such combination (whatever
# the other marks), the module is not imported at all.
_TIER_MARK = re.compile(r'\bmark\.(unit|node|e2e|chain)\b')
_EXPR_NAME = re.compile(r'[\w:+\-.\[\]\\/]+')


def module_tiers(path: Path) -> set[str] | None:
    """Return the tier marks a test module's tests can carry; None when its text cannot say.

    Only a module-level `pytestmark` naming a tier makes the module's tiers certain: the
    root conftest then adds none (an explicit mark wins), so every test has that mark
    and at most the other tier marks written in the module.
    """
    try:
        text = path.read_text(encoding='utf-8')
        tree = ast.parse(text, str(path))
    except (OSError, UnicodeDecodeError, SyntaxError, ValueError):
        return None     # let pytest import it and report the error
    for node in tree.body:
        targets = node.targets if isinstance(node, ast.Assign) else \
            [node.target] if isinstance(node, ast.AnnAssign) else []
        if any(isinstance(t, ast.Name) and t.id == 'pytestmark' for t in targets) and \
                _TIER_MARK.search(ast.get_source_segment(text, node) or ''):
            return set(_TIER_MARK.findall(text))
    return None


def _matcher(on: set[str]) -> Callable[..., bool]:
    return lambda name, /, **kwargs: name in on


def could_match(markexpr: str, tiers: set[str]) -> bool:
    """Tell whether a -m expression can select a test whose tier marks are among tiers."""
    from _pytest.mark.expression import Expression
    if '(' in markexpr and '=' in markexpr:
        return True     # marks with arguments: not worth reasoning about
    others = sorted(set(_EXPR_NAME.findall(markexpr)) - {'and', 'or', 'not', *TIERS})
    if len(others) > 8:
        return True
    expr = Expression.compile(markexpr)
    present = [set(c) for n in range(1, len(tiers) + 1)
               for c in itertools.combinations(sorted(tiers), n)]
    for marks in present:
        for values in itertools.product((False, True), repeat=len(others)):
            on = marks | {name for name, v in zip(others, values, strict=True) if v}
            if expr.evaluate(_matcher(on)):
                return True
    return False


def pytest_ignore_collect(collection_path: Path, config: pytest.Config) -> bool | None:
    markexpr = config.getoption('markexpr', '') or ''
    name = collection_path.name
    if not markexpr or collection_path.suffix != '.py' or not name.startswith('test_'):
        return None
    tiers = module_tiers(collection_path)
    try:
        if tiers is not None and not could_match(markexpr, tiers):
            return True
    except Exception:  # noqa: BLE001 - an expression pytest itself will report on
        return None
    return None     # never False: that would collect what pytest ignores by default


class RosInUnitTierError(RuntimeError):
    """A test of the unit tier initialised rclpy or started a workspace executable."""


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem):
    # Outermost (tryfirst), so that a wait at the barrier does not count in the timeout.
    tier = getattr(item, 'rov_tier', None)
    role = None if tier is None or ALONE_FIXTURE in item.fixturenames else \
        'light' if tier in LIGHT_TIERS else 'heavy'
    with contextlib.ExitStack() as stack:
        if role is not None:
            barrier = stack.enter_context(_Barrier(item.config, role, _has_alone(item.session)))
            item.rov_beside_alone = barrier.beside_alone
        stack.callback(_arm_hang_watchdog(item))
        # A unit-tier test runs with ROS refused, so that the tier's promise ("no ROS")
        # holds on every run, not only where the classification guessed right.
        if tier == 'unit':
            stack.callback(_refuse_ros())
        return (yield)


# pytest-timeout's signal method cannot interrupt a thread stuck in C: a Fast DDS 2.14
# deadlock while a DataWriter was destroyed (its issue 6193) held a worker for good (ci9).
# Past its timeout and this grace, faulthandler's own C thread dumps every thread's stack
# and ends the worker: xdist reports the test as failed and starts another worker.
HANG_GRACE_S = 60.0


def _arm_hang_watchdog(item: pytest.Item) -> Callable[[], None]:
    import faulthandler
    mark = item.get_closest_marker('timeout')
    limit = float(mark.args[0]) if mark is not None and mark.args else \
        float(item.config.getini('timeout') or 0)
    if limit <= 0:
        return lambda: None
    faulthandler.dump_traceback_later(limit + HANG_GRACE_S, exit=True)
    return faulthandler.cancel_dump_traceback_later


def _has_alone(session: pytest.Session) -> bool:
    """Tell whether a test this session runs needs the run alone (ALONE_FIXTURE)."""
    found = getattr(session, 'rov_has_alone', None)
    if found is None:
        found = any(ALONE_FIXTURE in item.fixturenames for item in session.items)
        session.rov_has_alone = found
    return found


def _refuse_ros() -> Callable[[], None]:
    import subprocess
    try:
        from rclpy import context as rclpy_context
    except ImportError:  # no ROS here at all: nothing to refuse
        rclpy_context = None
    Context = getattr(rclpy_context, 'Context', None)  # noqa: N806 - the class
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    popen_init = subprocess.Popen.__init__
    context_init = Context.init if Context is not None else None

    def refuse_init(self, *args, **kwargs):
        raise RosInUnitTierError('rclpy initialised by a test of the unit tier: mark it '
                                'node (or e2e/chain)')

    def refuse_workspace_process(self, args, *rest, **kwargs):
        first = str(args[0] if isinstance(args, (list, tuple)) else args)
        if any(first.startswith(prefix + os.sep) for prefix in prefixes):
            raise RosInUnitTierError(f'a test of the unit tier started {first}: mark it e2e')
        popen_init(self, args, *rest, **kwargs)

    subprocess.Popen.__init__ = refuse_workspace_process
    if Context is not None:
        Context.init = refuse_init

    def undo() -> None:
        subprocess.Popen.__init__ = popen_init
        if Context is not None:
            Context.init = context_init
    return undo


@pytest.fixture
def shared_data() -> Path:
    """Root of the real recordings in ../shared/data; skips the test where it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f'real data not present at {SHARED_DATA} (a fresh clone has none)')
    return SHARED_DATA


# The real open/closed keypoint recordings, for the perception and training tests.
RECORDINGS = ('kazuhito00', 'huyg1108', 'bubupenguin')


@functools.cache
def _keypoints(path: Path):
    from rov_teleop_perception.datasets import read_keypoint_csv
    return read_keypoint_csv(path)


@pytest.fixture
def real_rows(shared_data):
    """(features, labels) of the kazuhito00 open/closed keypoints, read once per run."""
    return _keypoints(shared_data / 'keypoints' / 'kazuhito00_open_close.csv')


@pytest.fixture
def recordings(shared_data):
    """{name: (features, labels)} of the three real recordings, in a fixed order."""
    return {name: _keypoints(shared_data / 'keypoints' / f'{name}_open_close.csv')
            for name in RECORDINGS}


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
