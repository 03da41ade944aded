# SPDX-License-Identifier: Apache-2.0
"""The main job over a tether (issue 12, item 6): `./run.sh --tether PROFILE`.

Where namespaces can be made, the vehicle runs in `rov-<tag>` behind the relay and the rest
of the chain in `topside-<tag>`; the namespaces are gone afterwards, also after SIGTERM or
a killed runner; elsewhere the relay stays on loopback and the run says why; and the whole
run across namespaces through a lossy tether: the summary says which mode ran and what the
relay did both ways, and the grasp in the bundled session still succeeds.
"""
import json
from pathlib import Path
import re
import signal
import subprocess
import time

import pytest
from rov_tether.main_job import loopback_reason, MainJobTether, sweep_stale

from rov_tether import netns

pytestmark = pytest.mark.e2e

REPO = Path(__file__).resolve().parents[3]
SESSION = REPO / 'bags' / 'operator_session'
# What the bridge logs when the vehicle's STATUSTEXT says the bundled session's sample has
# landed in the drop zone (about 58 s of its 72): the checks have their data from then on.
DELIVERED = 'vehicle: Gripper: delivered sample'
NAMES = re.compile(r'vehicle in (rov-m\d+x[0-9a-f]+), topside in (topside-m\d+x[0-9a-f]+)')


@pytest.fixture
def can_netns():
    reason = netns.unavailable()
    if reason:
        pytest.skip(f'the main job across namespaces needs them: {reason}')


def namespaces() -> set[str]:
    listed = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True,
                            timeout=10).stdout
    return {line.split()[0] for line in listed.splitlines() if line.split()}


def start_demo(out: Path, env: dict[str, str], *args: str) -> subprocess.Popen:
    """Start `./run.sh ARGS` from the repository in the user's environment (user_env)."""
    out.mkdir(parents=True, exist_ok=True)
    with open(out / 'stdout', 'w') as so, open(out / 'stderr', 'w') as se:
        return subprocess.Popen([str(REPO / 'run.sh'), *args, '--out', str(out)], cwd=REPO,
                                env=env, stdout=so, stderr=se, stdin=subprocess.DEVNULL)


def wait_for_text(path: Path, pattern: re.Pattern, proc: subprocess.Popen, timeout: float):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        found = pattern.search(path.read_text(errors='replace'))
        if found or proc.poll() is not None:
            return found
        time.sleep(0.1)
    return None


@pytest.mark.unit
@pytest.mark.timeout(10)
def test_loopback_is_chosen_with_a_reason():
    assert loopback_reason(None, composed=False) is None
    assert loopback_reason('network namespaces need root (ip netns add)', False) == \
        'network namespaces need root (ip netns add)'
    assert 'composed' in loopback_reason(None, composed=True)
    assert loopback_reason(None, False, 'the console serves on loopback') == \
        'the console serves on loopback'


@pytest.mark.e2e
@pytest.mark.timeout(60)
def test_a_composed_run_keeps_the_relay_on_loopback_and_says_why(tmp_path):
    tether = MainJobTether('clean', tmp_path, composed=True).start()
    try:
        assert tether.mode == 'loopback'
        assert tether.describe().startswith('on loopback (--composed runs the vehicle in '
                                            'the topside process)')
        assert tether.bridge_connection.startswith('udpin:127.0.0.1:')
        assert tether.vehicle_argv(['sim_server']) == ['sim_server']
    finally:
        report = tether.stop()
    assert report['mode'] == 'loopback' and 'composed' in report['loopback_reason']
    assert 'directions' in report  # the relay's counters


@pytest.mark.e2e
@pytest.mark.timeout(120)
def test_the_namespaces_go_after_sigterm_and_after_a_killed_runner(can_netns, tmp_path,
                                                                   user_env):
    # A runner killed outright (SIGKILL) cannot clean up: the next run removes what it
    # left. A runner stopped with SIGTERM cleans up as on Ctrl-C.
    killed = start_demo(tmp_path / 'killed', user_env, '--session', str(SESSION),
                        '--tether', 'clean')
    left = wait_for_text(tmp_path / 'killed' / 'stderr', NAMES, killed, 60)
    assert left, (tmp_path / 'killed' / 'stderr').read_text()
    # The runner is past the namespaces and has started its nodes (the recorder comes last).
    deadline = time.monotonic() + 30
    while not (tmp_path / 'killed' / 'logs' / 'bag_record.log').exists():
        assert killed.poll() is None and time.monotonic() < deadline, \
            (tmp_path / 'killed' / 'stderr').read_text()
        time.sleep(0.05)
    killed.kill()
    killed.wait(10)
    assert set(left.groups()) <= namespaces()
    stopped = start_demo(tmp_path / 'stopped', user_env, '--session', str(SESSION),
                         '--tether', 'clean')
    own = wait_for_text(tmp_path / 'stopped' / 'stderr', NAMES, stopped, 60)
    assert own, (tmp_path / 'stopped' / 'stderr').read_text()
    stopped.send_signal(signal.SIGTERM)
    assert stopped.wait(60) != 0
    err = (tmp_path / 'stopped' / 'stderr').read_text()
    for name in left.groups():
        assert f'tether: removed {name}, left by a run that did not clean up' in err, err
    assert not (set(left.groups()) | set(own.groups())) & namespaces()
    assert 'teleop_demo: interrupted' in err
    sweep_stale()  # the killed run's orphans, had the second run not swept them


@pytest.mark.chain
@pytest.mark.timeout(400)
def test_the_main_job_runs_across_namespaces_through_a_lossy_tether(can_netns, tmp_path,
                                                                    user_env):
    # ./run.sh --tether lossy: the vehicle in rov-<tag> behind the relay, the rest of the
    # chain in topside-<tag>. A run of its own (about 95 s): beside test_whole_chain.py's
    # two golden jobs it made them fail on timing under load.
    out = tmp_path / 'lossy'
    proc = start_demo(out, user_env, '--session', str(SESSION), '--tether', 'lossy')
    bridge_log = out / 'logs' / 'mavlink_bridge.log'
    try:
        # Once the sample is delivered the rest of the session (backing off, idle) adds
        # nothing the checks read: SIGUSR1 ends the replay there, and the run ends as at
        # the session's end (its tail recorded). A STATUSTEXT lost on the lossy link only
        # means the whole session plays.
        deadline, ended = time.monotonic() + 360, False
        while proc.poll() is None and time.monotonic() < deadline:
            if not ended and bridge_log.is_file() and DELIVERED in bridge_log.read_text(
                    errors='replace'):
                proc.send_signal(signal.SIGUSR1)
                ended = True
            time.sleep(0.2)
        code = proc.wait(max(1.0, deadline - time.monotonic()))
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            proc.wait(30)
    stdout, stderr = (out / 'stdout').read_text(), (out / 'stderr').read_text()
    assert code == 0, stdout[-3000:] + stderr[-3000:]
    names = NAMES.search(stderr)
    assert names, stderr[-3000:]
    assert f'tether lossy across namespaces {names[1]} / {names[2]}:' in stdout
    summary = json.loads((out / 'summary.json').read_text())
    tether = summary['tether']
    assert tether['mode'] == 'namespaces', tether
    for direction in ('commands', 'telemetry'):
        d = tether['directions'][direction]
        assert d['forwarded'] > 500, (direction, d)  # both ways through the relay
        assert d['dropped_loss'] > 0, (direction, d)  # and impaired there
        assert d['delay_ms_p50'] >= 150, (direction, d)  # lossy: 200 +- 50 ms
    # The vehicle followed the session from the other host (ground truth from rov-<tag>
    # over DDS across the veth).
    assert summary['grasped'] == ['sample'], stdout
    assert summary['delivered'] == ['sample'], stdout
    assert not set(names.groups()) & namespaces(), 'the namespaces were not removed'
