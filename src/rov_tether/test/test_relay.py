# SPDX-License-Identifier: Apache-2.0
"""The relay on real loopback sockets: UDP and TCP, in-process and as the CLI process."""
import json
import socket
import threading
import time

import pytest
from rov_tether.launch import start_relay
from rov_tether.profile import from_mapping, load, ProfileError
from rov_tether.relay import parse_address, Relay

pytestmark = pytest.mark.e2e


class UdpEcho:
    """A peer on loopback that answers every datagram with b'echo:' + it."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(('127.0.0.1', 0))
        self.sock.settimeout(0.1)
        self.address = self.sock.getsockname()
        self.received = []
        self._stop = False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        while not self._stop:
            try:
                data, peer = self.sock.recvfrom(65535)
            except OSError:
                continue
            self.received.append((time.monotonic(), data))
            self.sock.sendto(b'echo:' + data, peer)

    def close(self):
        self._stop = True
        self.thread.join(2)
        self.sock.close()


@pytest.fixture
def echo():
    peer = UdpEcho()
    yield peer
    peer.close()


def in_thread(relay, seconds):
    thread = threading.Thread(target=relay.run, args=(seconds,), daemon=True)
    thread.start()
    return thread


def collect(sock, until, want):
    got = []
    sock.settimeout(0.05)
    while time.monotonic() < until and len(got) < want:
        try:
            data = sock.recv(65535)
        except OSError:
            continue
        got.append((time.monotonic(), data))
    return got


def test_udp_both_directions_delayed_and_counted(echo):
    profile = from_mapping({'delay_ms': 100, 'seed': 1}, 'test')
    relay = Relay(profile, ('127.0.0.1', 0), echo.address, names=('up', 'down'))
    thread = in_thread(relay, 5.0)
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sent = time.monotonic()
    for i in range(5):
        client.sendto(b'p%d' % i, relay.listen_address)
    got = collect(client, time.monotonic() + 3.0, 5)
    relay.stop()
    thread.join(3)
    relay.close()
    client.close()
    assert [data for _, data in got] == [b'echo:p%d' % i for i in range(5)]
    assert got[0][0] - sent >= 0.2 - 0.01  # 100 ms each way
    stats = relay.stats()['directions']
    assert stats['up']['forwarded'] == 5 and stats['down']['forwarded'] == 5
    assert stats['up']['bytes_in'] == 10 and stats['down']['bytes_in'] == 35
    assert stats['up']['delay_ms_p50'] == pytest.approx(100, abs=5)


def test_udp_loss_is_seeded(echo):
    profile = from_mapping({'loss': 0.3, 'seed': 4}, 'test')
    relays = []
    for _ in range(2):
        relay = Relay(profile, ('127.0.0.1', 0), echo.address)
        thread = in_thread(relay, 10.0)
        client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for i in range(100):
            client.sendto(b'%03d' % i, relay.listen_address)
            time.sleep(0.002)
        # The loss is decided as a packet comes in: once all 100 are in, the count is made.
        deadline = time.monotonic() + 10
        while relay.stats()['directions']['forward']['received'] < 100:
            assert time.monotonic() < deadline, relay.stats()['directions']['forward']
            time.sleep(0.02)
        relay.stop()
        thread.join(3)
        relay.close()
        client.close()
        relays.append(relay.stats()['directions']['forward'])
    assert relays[0]['dropped_loss'] == relays[1]['dropped_loss']
    assert 15 <= relays[0]['dropped_loss'] <= 45


def test_tcp_stream_arrives_whole_in_order_under_delay_and_cap():
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.bind(('127.0.0.1', 0))
    server.listen(1)
    payload = bytes(range(256)) * 40  # 10240 bytes
    profile = from_mapping({'delay_ms': 50, 'jitter_ms': 20, 'bandwidth_bps': 400_000,
                            'loss': 0.5}, 'test')  # loss must not apply to a stream
    relay = Relay(profile, ('127.0.0.1', 0), server.getsockname(), mode='tcp')
    thread = in_thread(relay, 10.0)
    client = socket.create_connection(relay.listen_address, timeout=5)
    conn, _ = server.accept()
    conn.settimeout(5)
    started = time.monotonic()
    client.sendall(payload)
    got = bytearray()
    while len(got) < len(payload):
        chunk = conn.recv(65536)
        if not chunk:
            break
        got += chunk
    elapsed = time.monotonic() - started
    conn.sendall(b'reply')
    client.settimeout(5)
    reply = client.recv(100)
    client.close()
    conn.close()
    relay.stop()
    thread.join(3)
    relay.close()
    server.close()
    assert bytes(got) == payload and reply == b'reply'
    assert elapsed >= len(payload) * 8 / 400_000 + 0.03 - 0.01  # the cap and the delay
    stats = relay.stats()['directions']
    assert stats['forward']['bytes_out'] == len(payload)
    assert stats['forward']['dropped'] == 0


def test_tcp_outage_stalls_then_delivers():
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.bind(('127.0.0.1', 0))
    server.listen(1)
    profile = from_mapping({'outages': [{'start_s': 0.3, 'duration_s': 1.0}]}, 'test')
    relay = Relay(profile, ('127.0.0.1', 0), server.getsockname(), mode='tcp')
    thread = in_thread(relay, 10.0)
    client = socket.create_connection(relay.listen_address, timeout=5)
    conn, _ = server.accept()
    conn.settimeout(5)
    time.sleep(0.5)  # inside the outage (0.3 - 1.3 s after the relay started)
    sent = time.monotonic()
    client.sendall(b'hello')
    data = conn.recv(100)
    waited = time.monotonic() - sent
    for s in (client, conn):
        s.close()
    relay.stop()
    thread.join(3)
    relay.close()
    server.close()
    assert data == b'hello'
    assert waited >= 0.5  # held until the outage ended
    assert relay.stats()['directions']['forward']['stalled_outage'] >= 1


def test_cli_counters_trace_and_schedule_restart(echo, tmp_path):
    profile = tmp_path / 'p.yaml'
    profile.write_text('extends: clean\noutages: [{start_s: 0.5, duration_s: 1.0}]\n')
    target = f'{echo.address[0]}:{echo.address[1]}'
    relay = start_relay(str(profile), '127.0.0.1:0', target, tmp_path,
                        names=('commands', 'telemetry'), trace=True, trace_payload=True,
                        duration=30)
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        # The first scheduled outage (0.5 - 1.5 s after the relay's start) has passed.
        deadline = time.monotonic() + 10
        while not relay.counters().get('outages') or time.time() <= relay.counters()[
                'outages'][0]['end']:
            assert time.monotonic() < deadline, 'the first outage never passed'
            time.sleep(0.05)
        asked = relay.restart_schedule()
        deadline = time.monotonic() + 5
        while not relay.counters().get('outages') or relay.counters()['outages'][0][
                'start'] < asked - 0.01:
            assert time.monotonic() < deadline, 'schedule restart never reported'
            time.sleep(0.05)
        window = relay.counters()['outages'][0]
        for i in range(40):  # 2 s of 20 Hz: before, during and after the outage
            client.sendto(b'%02d' % i, relay.listen)
            time.sleep(0.05)
        # The echoes on their way back: read them until none came for 1 s, not for a
        # fixed time that a loaded machine overruns.
        client.settimeout(1.0)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            try:
                client.recv(100)
            except TimeoutError:
                break
    finally:
        final = relay.stop()
        client.close()
    cmd = final['directions']['commands']
    assert cmd['received'] == 40
    assert 14 <= cmd['dropped_outage'] <= 24  # about 1 s of 20 Hz
    assert cmd['forwarded'] == 40 - cmd['dropped_outage']
    # Every forwarded command came back; an echo of one sent just before the outage may
    # meet the outage on its way back.
    back = final['directions']['telemetry']
    assert back['received'] == cmd['forwarded']
    assert back['forwarded'] + back['dropped_outage'] == back['received']
    records = [r for r in relay.trace() if r.get('dir') == 'commands']
    assert {r['ev'] for r in records} == {'forward', 'drop_outage'}
    for r in records:
        inside = window['start'] <= r['t'] < window['end']
        assert (r['ev'] == 'drop_outage') == inside, r
    assert bytes.fromhex(records[0]['hex']) == b'00'
    assert json.loads(relay.stats_path.read_text())['profile']['name'] == 'p'


def test_cli_rejects_bad_arguments(tmp_path):
    with pytest.raises(RuntimeError, match='must be HOST:PORT'):
        start_relay('clean', 'nowhere', '127.0.0.1:9', tmp_path)
    with pytest.raises(ProfileError, match='no tether profile'):
        start_relay('nonesuch', '127.0.0.1:0', '127.0.0.1:9', tmp_path)


def test_switch_profile_changes_the_link_live(echo, tmp_path):
    dark = tmp_path / 'dark.yaml'
    dark.write_text('loss: 1.0\n')
    target = f'{echo.address[0]}:{echo.address[1]}'
    relay = start_relay('clean', '127.0.0.1:0', target, tmp_path, duration=30)
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for _ in range(5):
            client.sendto(b'a', relay.listen)
        wait = time.monotonic() + 5
        while relay.counters().get('directions', {}).get('forward', {}).get('forwarded', 0) < 5:
            assert time.monotonic() < wait
            time.sleep(0.05)
        relay.switch_profile(str(dark))
        wait = time.monotonic() + 5
        while relay.counters()['profile']['name'] != 'dark':
            assert time.monotonic() < wait, 'the relay never took the new profile'
            time.sleep(0.05)
        for _ in range(5):
            client.sendto(b'b', relay.listen)
        time.sleep(0.3)
    finally:
        final = relay.stop()
        client.close()
    assert final['directions']['forward']['forwarded'] == 5
    assert final['directions']['forward']['dropped_loss'] == 5


def test_parse_address():
    assert parse_address('10.77.0.1:14550') == ('10.77.0.1', 14550)
    assert parse_address(':5') == ('0.0.0.0', 5)
    with pytest.raises(ValueError):
        parse_address('host')
    assert load('clean').seed == 1
