# SPDX-License-Identifier: Apache-2.0
"""The console's HTTP and WebSocket server over real sockets, without ROS.

Access rules, limits, newest-only frames and a client that never reads.
"""
import asyncio
import base64
import concurrent.futures
import os
from pathlib import Path
import socket
import statistics
import threading
import time

import aiohttp
import numpy as np
import pytest
from rov_teleop_console.frames import RawFrame, unpack, unpack_stream
from rov_teleop_console.security import AccessPolicy, COOKIE_NAME
from rov_teleop_console.server import ConsoleServer, ServerSettings
from rov_teleop_console.telemetry import TelemetryModel

pytestmark = [pytest.mark.unit, pytest.mark.timeout(60)]
STATIC = Path(__file__).resolve().parent.parent / 'static'
TOKEN = 'test-token-0123456789abcdef'


class Actions:
    """Stands in for the node's service calls: answers at once, records what was asked."""

    def __init__(self) -> None:
        self.asked: list[tuple[str, dict]] = []

    def __call__(self, action: str, args: dict) -> concurrent.futures.Future:
        self.asked.append((action, args))
        future: concurrent.futures.Future = concurrent.futures.Future()
        future.set_result((True, f'{action} accepted'))
        return future


@pytest.fixture
def console():
    model = TelemetryModel()
    actions = Actions()
    server = ConsoleServer(model, AccessPolicy.create('127.0.0.1', 0, TOKEN), STATIC, actions,
                           ServerSettings(send_timeout=0.5, request_rate=200.0,
                                          request_burst=400.0, action_rate=50.0,
                                          action_burst=50.0))
    server.start()
    server.actions_seen = actions
    yield server
    server.stop()


def base(server: ConsoleServer) -> str:
    return f'http://127.0.0.1:{server.port}'


def run(coro):
    return asyncio.run(asyncio.wait_for(coro, 30))


async def session(server: ConsoleServer, token: str | None = TOKEN) -> aiohttp.ClientSession:
    jar = aiohttp.CookieJar(unsafe=True)  # unsafe: keep cookies of an IP address host
    s = aiohttp.ClientSession(cookie_jar=jar)
    if token is not None:
        async with s.get(base(server) + f'/?token={token}', allow_redirects=False) as r:
            assert r.status == 303
    return s


def test_without_the_token_everything_is_refused(console):
    async def go():
        async with aiohttp.ClientSession() as s:
            for path in ('/', '/static/console.js', '/api/status', '/ws'):
                async with s.get(base(console) + path) as r:
                    assert r.status == 401, path
            async with s.post(base(console) + '/api/action', json={'action': 'disarm'},
                              headers={'Origin': base(console)}) as r:
                assert r.status == 401
            async with s.get(base(console) + '/?token=wrong-token-0123456789') as r:
                assert r.status == 401
        assert console.actions_seen.asked == []
    run(go())


def test_the_token_arrives_once_in_the_url_and_lives_in_a_strict_httponly_cookie(console):
    async def go():
        async with aiohttp.ClientSession(cookie_jar=aiohttp.CookieJar(unsafe=True)) as s:
            async with s.get(base(console) + f'/?token={TOKEN}', allow_redirects=False) as r:
                assert r.status == 303 and r.headers['Location'] == '/'
                cookie = r.headers['Set-Cookie']
                assert f'{COOKIE_NAME}={TOKEN}' in cookie
                assert 'HttpOnly' in cookie and 'SameSite=Strict' in cookie
            async with s.get(base(console) + '/') as r:
                assert r.status == 200
                page = await r.text()
                assert TOKEN not in page  # the page's script never sees it
                assert "script-src 'self'" in r.headers['Content-Security-Policy']
            async with s.get(base(console) + '/static/console.js') as r:
                assert r.status == 200 and r.content_type == 'text/javascript'
    run(go())


def test_websocket_upgrades_check_the_origin(console):
    async def go():
        s = await session(console)
        async with s:
            for origin in ('http://evil.example', None, f'http://localhost:{console.port}'):
                headers = {'Origin': origin} if origin else {}
                with pytest.raises(aiohttp.WSServerHandshakeError) as err:
                    await s.ws_connect(base(console) + '/ws', headers=headers)
                assert err.value.status == 403, origin
            async with s.ws_connect(base(console) + '/ws',
                                    headers={'Origin': base(console)}) as ws:
                hello = await ws.receive_json(timeout=5)
                assert hello['type'] == 'hello' and 'alt_hold' in hello['modes']
                console.model.set('depth', {'depth': 1.25})
                console.notify()
                while True:
                    msg = await ws.receive_json(timeout=5)
                    if 'depth' in msg.get('groups', {}):
                        break
                assert msg['groups']['depth']['v']['depth'] == pytest.approx(1.25)
    run(go())


def test_actions_are_posts_with_the_token_from_the_console_origin(console):
    async def go():
        url = base(console) + '/api/action'
        s = await session(console)
        async with s:
            async with s.post(url, json={'action': 'disarm'},
                              headers={'Origin': 'http://evil.example'}) as r:
                assert r.status == 403
            async with s.get(url) as r:
                assert r.status == 405   # no state change by GET
            async with s.post(url, data='action=disarm', headers={
                    'Origin': base(console),
                    'Content-Type': 'application/x-www-form-urlencoded'}) as r:
                assert r.status == 415   # a plain HTML form of another site cannot post JSON
            async with s.post(url, json={'action': 'thrust'},
                              headers={'Origin': base(console)}) as r:
                assert r.status == 400
            async with s.post(url, json={'action': 'mode', 'mode': 'guided'},
                              headers={'Origin': base(console)}) as r:
                assert r.status == 400
            async with s.post(url, json={'action': 'mode', 'mode': 'alt_hold'},
                              headers={'Origin': base(console)}) as r:
                answer = await r.json()
                assert r.status == 200 and answer == {
                    'ok': True, 'action': 'mode alt_hold', 'message': 'mode accepted'}
        # A script with the token in a header and no Origin (curl) is fine.
        async with aiohttp.ClientSession() as plain:
            async with plain.post(url, json={'action': 'disarm'},
                                  headers={'Authorization': f'Bearer {TOKEN}'}) as r:
                assert r.status == 200
        assert console.actions_seen.asked == [('mode', {'mode': 'alt_hold'}), ('disarm', {})]
        assert [a['action'] for a in console.model.since({})['actions']['items']] == [
            'mode alt_hold', 'disarm']
    run(go())


def raw_request(port: int, path: str, headers: str = '') -> bytes:
    """Send a request line exactly as given (no client-side path clean-up)."""
    with socket.create_connection(('127.0.0.1', port), timeout=5) as sock:
        sock.sendall(f'GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n'
                     f'Cookie: {COOKIE_NAME}={TOKEN}\r\n{headers}Connection: close\r\n\r\n'
                     .encode())
        data = b''
        while chunk := sock.recv(65536):
            data += chunk
    return data


def test_static_files_never_leave_their_folder(console):
    setup_py = (STATIC.parent / 'setup.py').read_bytes()
    for path in ('/static/../setup.py', '/static/%2e%2e/setup.py', '/static/..%2fsetup.py',
                 '/static/%2e%2e%2fsetup.py', '/static//etc/passwd', '/static/..\\setup.py',
                 '/static/../../../../etc/passwd', '/../setup.py'):
        answer = raw_request(console.port, path)
        status = int(answer.split(b' ', 2)[1])
        assert status in (400, 403, 404), (path, answer[:200])
        assert setup_py not in answer and b'root:' not in answer, path
    assert raw_request(console.port, '/static/console.css').startswith(b'HTTP/1.1 200')


def test_oversized_requests_and_messages_are_refused(console):
    async def go():
        s = await session(console)
        async with s:
            async with s.post(base(console) + '/api/action',
                              json={'action': 'disarm', 'pad': 'x' * 100_000},
                              headers={'Origin': base(console)}) as r:
                assert r.status == 413
            async with s.ws_connect(base(console) + '/ws',
                                    headers={'Origin': base(console)}) as ws:
                await ws.receive_json(timeout=5)
                await ws.send_str('x' * 10_000)
                while True:
                    msg = await ws.receive(timeout=5)
                    if msg.type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED,
                                    aiohttp.WSMsgType.CLOSING):
                        break
                assert ws.close_code == 1009  # message too big
        assert console.actions_seen.asked == []
    run(go())


def test_requests_are_rate_limited():
    server = ConsoleServer(TelemetryModel(), AccessPolicy.create('127.0.0.1', 0), STATIC,
                           Actions(), ServerSettings(request_rate=5.0, request_burst=10.0))
    server.start()
    try:
        async def go():
            async with aiohttp.ClientSession() as s:
                codes = []
                for _ in range(30):
                    async with s.get(base(server) + '/static/console.css') as r:
                        codes.append(r.status)
                return codes
        codes = run(go())
        assert codes[:10] == [200] * 10 and 429 in codes
    finally:
        server.stop()


def test_a_foreign_host_name_is_refused_on_loopback(console):
    answer = raw_request(console.port, '/static/console.css').split(b'\r\n')[0]
    assert b'200' in answer
    with socket.create_connection(('127.0.0.1', console.port), timeout=5) as sock:
        sock.sendall(b'GET / HTTP/1.1\r\nHost: evil.example\r\nConnection: close\r\n\r\n')
        assert b' 403 ' in sock.recv(4096).split(b'\r\n')[0]


def noise_frames(server: ConsoleServer, stop: threading.Event, fps: float = 15.0) -> None:
    # Noise does not compress: each JPEG is a few hundred kB, so a client that does not
    # read fills its socket buffer within a second or two.
    rng = np.random.default_rng(1)
    images = [rng.integers(0, 255, (480, 640, 3), np.uint8).tobytes() for _ in range(3)]
    i = 0
    while not stop.is_set():
        server.offer_frame(RawFrame(time.time(), images[i % 3], 'rgb8', 640, 480, 1920))
        i += 1
        stop.wait(1.0 / fps)


def stalled_client(port: int) -> socket.socket:
    """Open a WebSocket and never read from it."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # before connect: a tiny window
    sock.settimeout(5)
    sock.connect(('127.0.0.1', port))
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall(f'GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n'
                 f'Origin: http://127.0.0.1:{port}\r\nCookie: {COOKIE_NAME}={TOKEN}\r\n'
                 f'Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n'
                 'Sec-WebSocket-Version: 13\r\n\r\n'.encode())
    assert b'101' in sock.recv(200)
    return sock


def test_a_client_that_never_reads_is_dropped_and_the_others_keep_their_rate(console):
    stop = threading.Event()
    producer = threading.Thread(target=noise_frames, args=(console, stop), daemon=True)
    stalled = stalled_client(console.port)
    try:
        producer.start()

        async def reader() -> tuple[list[float], float]:
            s = await session(console)
            arrivals = []
            async with s, s.ws_connect(base(console) + '/ws',
                                       headers={'Origin': base(console)}) as ws:
                # Read until the stalled client is gone and for at least 2.5 s (10 s at
                # most): the reader's rate is judged over the time it read.
                start = time.monotonic()
                while True:
                    elapsed = time.monotonic() - start
                    if elapsed >= 10.0 or (elapsed >= 2.5 and console.dropped):
                        break
                    msg = await ws.receive(timeout=5)
                    if msg.type == aiohttp.WSMsgType.BINARY:
                        seq, stamp, jpeg = unpack(msg.data)
                        arrivals.append(time.time() - stamp)
            return arrivals, elapsed
        ages, seconds = run(reader())
    finally:
        stop.set()
        producer.join()
        stalled.close()
    assert console.dropped == 1, 'the stalled client was not dropped'
    # The reading client got frames at about max_fps throughout, and fresh ones.
    assert len(ages) >= seconds * 15 * 0.6, (len(ages), seconds)
    assert sorted(ages)[len(ages) // 2] < 0.5


def test_rov_frames_reach_the_page_as_the_camera_sent_them_beside_the_operator_camera(
        console):
    import cv2
    jpegs = [cv2.imencode('.jpg', np.full((48, 64, 3), 10 * i, np.uint8))[1].tobytes()
             for i in range(5)]
    rgb = np.zeros((48, 64, 3), np.uint8).tobytes()

    async def go() -> dict:
        s = await session(console)
        got: dict[str, list] = {'rov': [], 'operator': []}
        async with s, s.ws_connect(base(console) + '/ws',
                                   headers={'Origin': base(console)}) as ws:
            deadline = time.monotonic() + 10
            i = 0
            while time.monotonic() < deadline and (len(got['rov']) < 5 or
                                                   not got['operator']):
                console.offer_frame(RawFrame(100.0 + i, jpegs[i % 5], 'jpeg'), 'rov')
                console.offer_frame(RawFrame(200.0 + i, rgb, 'rgb8', 64, 48), 'operator')
                i += 1
                try:
                    msg = await ws.receive(timeout=0.2)
                except TimeoutError:
                    continue
                if msg.type == aiohttp.WSMsgType.BINARY:
                    stream, seq, stamp, body = unpack_stream(msg.data)
                    got[stream].append((seq, stamp, body))
        return got
    got = run(go())
    assert len(got['rov']) >= 5 and got['operator']
    for _seq, stamp, body in got['rov']:
        # Passed through: the very bytes of the frame of that stamp, no re-encoding.
        assert body == jpegs[int(stamp - 100.0) % 5]
    assert [seq for seq, _, _ in got['rov']] == sorted({seq for seq, _, _ in got['rov']})
    assert console.stats()['frames_sent']['rov'] >= 5


def test_a_page_that_acknowledges_frames_has_at_most_three_undrawn(console):
    import json

    import cv2
    jpeg = cv2.imencode('.jpg', np.full((48, 64, 3), 90, np.uint8))[1].tobytes()

    async def go() -> tuple[int, int, list[float]]:
        s = await session(console)
        stop = asyncio.Event()

        async def camera() -> None:   # 100 frames a second, far more than drawn
            i = 0
            while not stop.is_set():
                console.offer_frame(RawFrame(float(i), jpeg, 'jpeg'), 'rov')
                i += 1
                await asyncio.sleep(0.01)

        async def frames_for(ws, seconds: float) -> list[int]:
            seqs = []
            deadline = time.monotonic() + seconds
            while time.monotonic() < deadline:
                try:
                    msg = await ws.receive(timeout=max(0.01, deadline - time.monotonic()))
                except TimeoutError:
                    break
                if msg.type == aiohttp.WSMsgType.BINARY:
                    stream, seq, _, _ = unpack_stream(msg.data)
                    if stream == 'rov':
                        seqs.append(seq)
            return seqs
        async with s, s.ws_connect(base(console) + '/ws',
                                   headers={'Origin': base(console)}) as ws:
            producer = asyncio.ensure_future(camera())
            before = await frames_for(ws, 1.0)          # no acknowledgement yet: the
            await ws.send_str(json.dumps({'ack': 'rov', 'seq': before[-1]}))  # socket's pace
            silent = await frames_for(ws, 1.5)          # acknowledging nothing more
            drawn: list[float] = []                     # a page drawing every frame:
            deadline = time.monotonic() + 10.0          # when each one came
            while len(drawn) < 15 and time.monotonic() < deadline:
                got = await frames_for(ws, 0.05)
                if got:
                    drawn += [time.monotonic()] * len(got)
                    await ws.send_str(json.dumps({'ack': 'rov', 'seq': got[-1]}))
            stop.set()
            await producer
        return len(before), len(silent), drawn
    before, silent, drawn = run(go())
    # Up to rov_max_fps (30) without flow control: more than a held stream's
    # frames_in_flight (3) and one per ack_timeout (1 s), which is what comes while the
    # page draws nothing; while it draws, each ack lets the next frames out at once: far
    # closer together than one per ack_timeout, however slow this machine is.
    assert before >= 3 + 2 + 1, before
    assert silent <= 3 + 2, silent
    assert len(drawn) >= 15, drawn
    gaps = [b - a for a, b in zip(drawn, drawn[1:])]
    assert statistics.median(gaps) < 0.5, gaps
