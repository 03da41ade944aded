# SPDX-License-Identifier: Apache-2.0
"""Whole-chain regression: the bundled session through every node, compared with its golden.

Every node runs for real, over real DDS and real MAVLink.

Both ways of running are covered by two main jobs started at once (every node in its own
process, and all nodes composed in one process), as README's first command runs them:
each must be a ROS graph of its own, and each must match the golden. The tests that only
read their results share these two runs (the module fixture two_main_jobs).
Re-bless after an intended change (see bags/README.md):
    tools/ros2run rov_teleop_bringup chain_regress --golden bags/operator_session_golden --bless
"""
from collections import Counter
import json
import os
from pathlib import Path
import re
import signal
import subprocess
import time

from ament_index_python.packages import get_package_share_directory
import pytest
from rov_common.processes import executable
from rov_teleop_bringup.chain import ChainConfig, ChainRun
from rov_teleop_bringup.golden import compare, load_series, report
from rov_teleop_bringup.session_report import summarise, World

REPO = Path(__file__).resolve().parents[3]
RUN_SH = REPO / 'run.sh'
SESSION = REPO / 'bags' / 'operator_session'
GOLDEN = REPO / 'bags' / 'operator_session_golden'
RUN_TIMEOUT = 400.0
CHAIN_NODES = ('sim_node', 'mavlink_bridge', 'mapping_node', 'gesture_node')
# Both jobs run on simulated time at rate 5 (docs/chain.md, "--rate"): the simulator's
# clock gate holds simulated time within 0.15 s of what the chain has caught up with, so
# a process stalled on a loaded machine slows the run instead of firing a timeout, and
# the verdict is the one of rate 1.
RATE = '5'
COMPOSED_RATE = '5'
# A whole-chain run takes 80-200 s here, and the shared fixture runs two at once.
pytestmark = [pytest.mark.chain, pytest.mark.timeout(600)]


def check_against_golden(bag: Path, world: World) -> None:
    results = compare(load_series(GOLDEN), load_series(bag))
    text = report(results)
    print(text)
    assert all(r.passed for r in results), f'the run differs from the golden:\n{text}'
    # Beyond "same as before": the run did the job the session scripts.
    summary, _ = summarise(bag, world)
    assert summary.grasped == ['sample'], f'the sample was not grasped:\n{summary.text()}'
    assert summary.delivered == ['sample'], f'not delivered to the zone:\n{summary.text()}'
    assert summary.max_depth > 1.0, summary.text()
    assert summary.distance > 3.0, summary.text()


def session_world() -> World:
    return World.from_params(*ChainRun(ChainConfig(SESSION, Path('unused'))).sim_param_files())


class MainJob:
    """`./run.sh ARGS` from the repository in the user's environment (the user_env fixture).

    Its own ROS graph (no ROS_DOMAIN_ID: the run leases one), its own session (autogroup),
    as from a terminal: not one CPU share with the test workers beside it.
    """

    def __init__(self, out: Path, env: dict[str, str], *args: str) -> None:
        self.out = out
        out.mkdir(parents=True, exist_ok=True)
        self.stdout_path, self.stderr_path = out.parent / f'{out.name}.stdout', \
            out.parent / f'{out.name}.stderr'
        with open(self.stdout_path, 'w') as so, open(self.stderr_path, 'w') as se:
            self.proc = subprocess.Popen([str(RUN_SH), *args, '--out', str(out)], cwd=REPO,
                                         stdout=so, stderr=se, stdin=subprocess.DEVNULL,
                                         env=env, start_new_session=True)

    @property
    def stdout(self) -> str:
        return self.stdout_path.read_text(errors='replace')

    @property
    def stderr(self) -> str:
        return self.stderr_path.read_text(errors='replace')

    def wait_for(self, predicate, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            if self.proc.poll() is not None:
                return predicate()
            time.sleep(0.2)
        return predicate()

    def domain(self) -> int | None:
        found = re.search(r'\[chain\] ROS domain (\d+)', self.stderr)
        return int(found.group(1)) if found else None

    def session_time(self) -> float:
        """Return how far the replay is (session seconds), from bag_play's progress."""
        times = re.findall(r'([0-9.]+)/[0-9.]+ s', self.stderr)
        return float(times[-1]) if times else 0.0

    def finish(self) -> int:
        try:
            return self.proc.wait(RUN_TIMEOUT)
        except subprocess.TimeoutExpired:
            self.proc.send_signal(signal.SIGINT)
            self.proc.wait(30)
            raise

    def failure(self) -> str:
        return self.stdout[-3000:] + self.stderr.replace('\r', '\n')[-3000:]


def probe_graph(domain: int, settle: float = 2.0, timeout: float = 20.0) -> dict:
    """Look into one ROS domain from outside: which nodes, how many cmd_vel publishers."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = Node('graph_probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        def names() -> Counter:
            return Counter(name for name, _ in node.get_node_names_and_namespaces())
        # Until the chain and its runner are discovered (under load that takes seconds),
        # then a moment more for anything else in the domain (a second chain would show).
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not all(
                names()[n] for n in (*CHAIN_NODES, 'chain_runner')):
            executor.spin_once(timeout_sec=0.1)
        settled = time.monotonic() + settle
        while time.monotonic() < settled:
            executor.spin_once(timeout_sec=0.1)
        return {'nodes': names(), 'cmd_vel_publishers': node.count_publishers('/cmd_vel')}
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


@pytest.fixture(scope='module')
def two_main_jobs(tmp_path_factory, alone, user_env):
    """Start two main jobs at once on one host, and look into each one's graph.

    One runs every node in its own process, the other all composed in one process. Each
    must be a graph of its own; the tests that only read their results share these runs.
    In a parallel run no other process-starting test runs beside them (the root
    conftest's `alone`): they are compared with the golden at 250 ms.
    """
    with alone():
        return run_two_main_jobs(tmp_path_factory.mktemp('two_main_jobs'), user_env)


def run_two_main_jobs(base: Path, env: dict[str, str]) -> tuple[dict, dict, dict]:
    jobs = {'separate': MainJob(base / 'separate', env, '--rate', RATE,
                                '--session', str(SESSION)),
            'composed': MainJob(base / 'composed', env, '--rate', COMPOSED_RATE, '--composed',
                                '--session', str(SESSION))}
    probes = {}
    try:
        for name, job in jobs.items():
            # While both replay, look into this job's domain.
            if job.wait_for(lambda job=job: '[chain] playing' in job.stderr, 120):
                probes[name] = probe_graph(job.domain())
        codes = {name: job.finish() for name, job in jobs.items()}
    finally:
        for job in jobs.values():
            if job.proc.poll() is None:
                job.proc.send_signal(signal.SIGINT)
                job.proc.wait(30)
    return jobs, codes, probes


def test_two_main_jobs_at_once_are_separate_graphs(two_main_jobs):
    jobs, codes, probes = two_main_jobs
    for name, job in jobs.items():
        assert codes[name] == 0, job.failure()
    domains = {name: job.domain() for name, job in jobs.items()}
    assert None not in domains.values() and len(set(domains.values())) == 2, domains
    for name, job in jobs.items():
        summary = json.loads((job.out / 'summary.json').read_text())
        assert summary['domain_id'] == domains[name]
        assert f'ROS domain          {domains[name]} (leased, free on this host)' in job.stdout
        # Each job's domain holds one chain: its own.
        assert set(probes) == {'separate', 'composed'}, probes
        nodes = probes[name]['nodes']
        assert all(nodes[n] == 1 for n in CHAIN_NODES), (name, nodes)
        assert nodes['chain_runner'] == 1, (name, nodes)
        assert probes[name]['cmd_vel_publishers'] == 1, probes[name]


def test_main_job_in_separate_processes_matches_golden(two_main_jobs):
    jobs, codes, _ = two_main_jobs
    job = jobs['separate']
    assert codes['separate'] == 0, job.failure()
    for node in CHAIN_NODES:
        assert (job.out / 'logs' / f'{node}.log').is_file(), f'{node} had no process'
    check_against_golden(job.out / 'run_bag', session_world())


def test_main_job_composed_in_one_process_matches_golden(two_main_jobs):
    jobs, codes, _ = two_main_jobs
    job = jobs['composed']
    assert codes['composed'] == 0, job.failure()
    assert 'run summary' in job.stdout and 'objects grasped' in job.stdout
    assert (job.out / 'logs' / 'teleop_composed.log').is_file()
    assert (job.out / 'run.png').stat().st_size > 10_000
    summary = json.loads((job.out / 'summary.json').read_text())
    assert summary['delivered'] == ['sample'] and summary['bridge_respawns'] == 0
    check_against_golden(job.out / 'run_bag', session_world())


@pytest.mark.unit
def test_golden_bag_is_committed_and_aligned():
    if not (GOLDEN / 'metadata.yaml').is_file():
        pytest.fail(f'no golden run at {GOLDEN}: bless one (see bags/README.md)')
    series = load_series(GOLDEN)
    for topic in ('cmd_vel', 'cmd_depth', 'cmd_camera_tilt', 'cmd_gripper', 'hand/state',
                  'sim_node/odom', 'sim_node/grasped'):
        assert series.get(topic) and series[topic].values, f'golden lacks {topic}'


def child_pids(pid: int) -> list[int]:
    """Return every descendant of a process (Linux /proc)."""
    out = []
    try:
        children = Path(f'/proc/{pid}/task/{pid}/children').read_text().split()
    except OSError:
        return out
    for child in map(int, children):
        out += [child, *child_pids(child)]
    return out


def cmdline(pid: int) -> str:
    try:
        return Path(f'/proc/{pid}/cmdline').read_bytes().replace(b'\0', b' ').decode()
    except OSError:
        return ''


def first_seconds_of(session: Path, seconds: float, out: Path) -> Path:
    """Write a session's first seconds as a session of its own: every topic, with its QoS."""
    from rov_bag_tools.bagio import BagReader, BagWriter
    with BagReader(session) as reader:
        writer = BagWriter(out, compress=False, flush_interval=3600.0)
        try:
            for info in reader.topics.values():
                writer.add_topic(info.name, info.msgtype, info.qos)
            start = None
            for msg in reader.messages():
                start = msg.stamp_ns if start is None else start
                if msg.stamp_ns - start > seconds * 1e9:
                    break
                writer.write(msg.topic, msg.stamp_ns, msg.data)
        finally:
            writer.close()
    return out


def test_main_job_against_a_vehicle_it_does_not_start_survives_a_bridge_crash(
        tmp_path, free_port, user_env):
    # --connection: the demo starts no simulator and talks to whatever listens there,
    # here sim_server without ROS, as ArduSub SITL would be; positions then come from
    # the vehicle's own telemetry through the bridge, and what the jaws hold is unknown.
    # Mid-session the bridge is killed as a crash would end it: the runner starts it
    # again, as the launch file respawns it, and the run goes on.
    port = free_port('tcp')
    world = Path(get_package_share_directory('rov_teleop_bringup')) / 'config' / \
        'operator_session_world.yaml'
    vehicle = subprocess.Popen([executable('rov_sim', 'sim_server'), '--tcp-port', str(port),
                                '--config', str(world)], stdout=subprocess.PIPE, text=True)
    try:
        assert 'sim ready' in vehicle.stdout.readline()
        # The session's first 50 s: the respawn at 25 s, then the drive on to 4.6 m (the
        # golden run's track; 2.9 m before the crash), which the checks below read.
        session = first_seconds_of(SESSION, 50.0, tmp_path / 'session_50s')
        job = MainJob(tmp_path / 'demo', user_env, '--session', str(session),
                      '--connection', f'tcp:127.0.0.1:{port}')
        # While the operator only tilts the camera (25-30 s), so the path hardly changes.
        assert job.wait_for(lambda: job.session_time() >= 25.0, 200), job.failure()
        bridges = [p for p in child_pids(job.proc.pid) if 'bridge_node' in cmdline(p)]
        assert len(bridges) == 1, [cmdline(p) for p in child_pids(job.proc.pid)]
        os.kill(bridges[0], signal.SIGKILL)
        code = job.finish()
    finally:
        vehicle.terminate()
        vehicle.wait(10)
    assert code == 0, job.failure()
    assert 'mavlink_bridge exited with code -9: respawning it (respawn 1)' in job.stderr
    assert 'bridge respawns     1' in job.stdout
    assert (job.out / 'logs' / 'mavlink_bridge.respawn1.log').is_file()
    assert 'positions from      vehicle telemetry' in job.stdout
    assert 'objects grasped     unknown' in job.stdout
    summary = json.loads((job.out / 'summary.json').read_text())
    assert summary['bridge_respawns'] == 1
    assert summary['grasped'] is None and summary['delivered'] is None
    assert summary['distance'] > 3.0 and summary['max_depth'] > 1.0, job.stdout


def label_at(records: list[dict], stamp: float) -> dict:
    """Return the offline record of the frame nearest to a stamp (s from the first frame)."""
    return min(records, key=lambda r: abs(r['stamp'] - stamp))


def test_main_job_on_an_image_session_bag_matches_the_perception_core(tmp_path, shared_data,
                                                                      user_env):
    # An image-level session built at test time (the frames of the real video as JPEG on
    # /image_raw/compressed, a gamepad script beside them): the main job sees the image
    # topic and brings in the landmark node, so the chain runs from camera images to
    # MAVLink. Its hand states must agree with the ROS-free perception core run offline
    # on the same video, frame by frame.
    video = shared_data / 'hand_videos' / 'coderenko007_hand.mp4'
    session = tmp_path / 'image_session'
    made = subprocess.run([executable('rov_teleop_bringup', 'session_generate'), '--from-video',
                           str(video), '--out', str(session)],
                          capture_output=True, text=True, timeout=120)
    assert made.returncode == 0, made.stderr
    assert '/image_raw/compressed 493' in made.stdout
    out = tmp_path / 'demo'
    proc = subprocess.run([str(RUN_SH), '--session', str(session), '--out', str(out)],
                          cwd=REPO, env=user_env, capture_output=True, text=True,
                          timeout=RUN_TIMEOUT)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert (out / 'logs' / 'landmark_node.log').is_file(), 'the landmark node did not run'
    offline = subprocess.run([executable('rov_teleop_perception', 'perception_offline'),
                              str(video)], capture_output=True, text=True, timeout=300)
    assert offline.returncode == 0, offline.stderr[-3000:]
    records = [json.loads(line) for line in offline.stdout.splitlines() if line.strip()]
    assert len(records) == 493

    series = load_series(out / 'run_bag')
    compared = agreed = 0
    for stamp, values in zip(series['hand/state'].stamps, series['hand/state'].values):
        if stamp is None or stamp < 0 or 'hand_open_probability' not in values:
            continue
        compared += 1
        chain_open = values['hand_open_probability'] >= 0.5
        agreed += chain_open == (label_at(records, stamp)['label'] == 'open')
    # The player sends a frame only once the landmark node answered the last one (the
    # chain's bag_play --pace), so a slow machine takes longer instead of dropping frames:
    # the hand shows in every frame, and every one is classified (a few may be lost in
    # best-effort transport).
    played = (out / 'logs' / 'bag_play.log').read_text(errors='replace')
    assert compared > 0.9 * 493, f'only {compared} hand states from the chain:\n{played[-600:]}'
    assert agreed >= 0.95 * compared, f'{agreed}/{compared} frames agree with offline'
    speeds = [v['gripper'] for v in series['cmd_gripper'].values]
    assert max(speeds) > 0.3 and min(speeds) < -0.3, 'the hand opened and closed the gripper'
