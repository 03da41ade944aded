# SPDX-License-Identifier: Apache-2.0
"""The console's HTTP and WebSocket server: aiohttp on its own asyncio loop and thread.

Nothing here waits on ROS, and ROS never waits on it. The node hands over camera frames
(offer_frame) and says when telemetry changed (notify); both only store a reference and
wake the loop. On the loop:
- one encoder task per camera stream (the operator's camera, annotated; the ROV's
  camera, the main view) turns the newest frame into JPEG (in a worker thread, at most
  max_fps, and only while a client is connected) and leaves it in every client's queue.
  A JPEG with nothing to draw on it passes through as the camera sent it, on the loop;
- one telemetry task takes a snapshot of the model at most telemetry_rate times a second
  (and at least once a second, as a heartbeat) and leaves it in every client's queue;
- each client has a sender task that sends what its queue holds. A client whose send
  does not finish within send_timeout is dropped. Newer frames replace unsent ones, so
  a slow client sees fewer frames, never older ones.
Actions (arm, disarm, mode, recalibrate) arrive as POSTs and go to the node's
`actions` callable, which returns a concurrent future answered from the ROS thread.
"""
from __future__ import annotations

import asyncio
from collections.abc import Callable
import concurrent.futures
from dataclasses import dataclass
import json
import logging
from pathlib import Path
import socket
import threading
import time
from typing import Any

from aiohttp import web, WSCloseCode, WSMsgType
import cv2

from rov_teleop_console.clients import ClientQueue
from rov_teleop_console.frames import (
    FrameError,
    HEADER,
    pack,
    RawFrame,
    stamp_sent,
    STREAM_MAGIC,
    to_jpeg,
)
from rov_teleop_console.security import (
    AccessPolicy,
    bearer,
    COOKIE_NAME,
    RateLimiter,
    resolve_static,
)
from rov_teleop_console.telemetry import TelemetryModel

# What the page may ask for. 'mode' takes one of the bridge's mode services.
ACTIONS = ('arm', 'disarm', 'mode', 'recalibrate')
CONTENT_TYPES = {'.html': 'text/html', '.js': 'text/javascript', '.css': 'text/css',
                 '.png': 'image/png', '.svg': 'image/svg+xml', '.ico': 'image/x-icon'}
SECURITY_HEADERS = {
    'Content-Security-Policy': "default-src 'self'; img-src 'self' blob: data:; "
                               "connect-src 'self'; style-src 'self'; script-src 'self'; "
                               "frame-ancestors 'none'; base-uri 'none'; form-action 'self'",
    'X-Content-Type-Options': 'nosniff',
    'X-Frame-Options': 'DENY',
    'Referrer-Policy': 'no-referrer',
    'Cache-Control': 'no-store',
}
# What a client's queue holds, one slot each: telemetry and a frame of each stream.
STREAM_KIND = {'operator': 'frame', 'rov': 'rov_frame'}
KINDS = ('telemetry', *STREAM_KIND.values())
# Action answer: (success, message). The future is resolved from the ROS thread.
ActionHandler = Callable[[str, dict[str, Any]], concurrent.futures.Future]

log = logging.getLogger('rov_teleop_console.server')


@dataclass(frozen=True)
class ServerSettings:
    """Limits and rates of the server (the node's parameters)."""

    max_fps: float = 15.0
    rov_max_fps: float = 30.0
    telemetry_rate: float = 25.0
    jpeg_quality: int = 75
    max_width: int = 0
    max_clients: int = 8
    send_timeout: float = 2.0
    # Frames of one camera stream sent to a page and not yet drawn there, at most (one
    # drawn, one waiting, one on the way: two made the server hold frames for the
    # acknowledgement's round trip, p99 41 against 23 ms to the page at load 6); and how
    # long a page's silence holds the next one (a lost acknowledgement must not stop it).
    frames_in_flight: int = 3
    ack_timeout: float = 1.0
    # The kernel's send buffer per client. Small on purpose: a large one (Linux grows it
    # to megabytes) would hold seconds of old frames for a slow browser, and hide a
    # client that stopped reading for as long.
    send_buffer_bytes: int = 128 * 1024
    max_request_bytes: int = 4096
    max_ws_message_bytes: int = 1024
    request_rate: float = 20.0
    request_burst: float = 60.0
    action_rate: float = 1.0
    action_burst: float = 5.0
    # Longer than the console node's wait for a disarm's service (20 s) and the vehicle's
    # answer, so that the page never says "no answer" for a disarm still on its way.
    action_timeout: float = 30.0
    modes: tuple[str, ...] = ('manual', 'stabilize', 'alt_hold', 'surface')


class Client:
    """One connected browser: its queue, its cursors into the model's series, its stats."""

    def __init__(self, ws: web.WebSocketResponse, request: web.Request, number: int) -> None:
        self.ws = ws
        self.request = request
        self.number = number
        self.queue = ClientQueue(KINDS)
        self.cursors: dict[str, int] = {}
        self.sent = {kind: 0 for kind in KINDS}
        self.dropped_reason = ''
        # Camera flow control, once the page acknowledges frames (the console's page
        # does; a client that never acknowledges is sent frames as its socket takes them):
        # the newest frame number sent and acknowledged per stream.
        self.frame_sent: dict[str, int] = {}
        self.frame_acked: dict[str, int] = {}


class ConsoleServer:
    """Serve the page, the WebSocket and the actions; start() runs it in its own thread."""

    def __init__(self, model: TelemetryModel, policy: AccessPolicy, static_dir: Path,
                 actions: ActionHandler, settings: ServerSettings | None = None) -> None:
        self.model = model
        self.policy = policy
        self.static_dir = Path(static_dir)
        self.actions = actions
        self.settings = settings or ServerSettings()
        self.port = 0
        self.clients: set[Client] = set()
        self.dropped = 0
        self.frames_encoded = 0
        self.frames_sent = {stream: 0 for stream in STREAM_MAGIC}
        self.frame_errors = 0
        self.last_frame_error = ''
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._runner: web.AppRunner | None = None
        self._ready = threading.Event()
        self._start_error: BaseException | None = None
        # The newest frame of each stream, and the event that wakes its encoder task.
        self._frames: dict[str, RawFrame | None] = {stream: None for stream in STREAM_MAGIC}
        self._frame_lock = threading.Lock()
        self._frame_events: dict[str, asyncio.Event] = {}
        self._dirty: asyncio.Event | None = None
        self._dirty_pending = False
        self._tasks: list[asyncio.Task] = []
        # One worker, and OpenCV without its own thread pool: on a machine shared with
        # the chain, a JPEG is cheaper encoded on one thread than handed to many.
        self._encoder = concurrent.futures.ThreadPoolExecutor(
            1, 'console_jpeg', initializer=cv2.setNumThreads, initargs=(1,))
        self._requests = RateLimiter(self.settings.request_rate, self.settings.request_burst)
        self._action_limit = RateLimiter(self.settings.action_rate, self.settings.action_burst)
        self._numbers = 0

    # ----- life cycle (any thread) -----------------------------------------------------
    def start(self, timeout: float = 10.0) -> int:
        """Start the server thread; returns the bound port. Raises OSError where it cannot."""
        self._thread = threading.Thread(target=self._run, name='console_server', daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout):
            raise OSError('the console server did not start in time')
        if self._start_error is not None:
            raise self._start_error
        return self.port

    def stop(self, timeout: float = 5.0) -> None:
        loop = self._loop
        if loop is not None and loop.is_running():
            asyncio.run_coroutine_threadsafe(self._shutdown(), loop)
        if self._thread is not None:
            self._thread.join(timeout)
        self._encoder.shutdown(wait=False, cancel_futures=True)

    def url(self) -> str:
        return self.policy.url(self.port)

    # ----- from the ROS thread: never blocks -------------------------------------------
    @property
    def has_clients(self) -> bool:
        return bool(self.clients)

    def offer_frame(self, frame: RawFrame, stream: str = 'operator') -> None:
        """Keep this frame as its stream's newest; the stream's encoder takes it when due."""
        with self._frame_lock:
            self._frames[stream] = frame
        self._wake(self._frame_events.get(stream))

    def notify(self) -> None:
        """Say that the model changed; wakes the telemetry task once per change burst."""
        if self._dirty_pending:
            return
        self._dirty_pending = True
        self._wake(self._dirty)

    def _wake(self, event: asyncio.Event | None) -> None:
        loop = self._loop
        if event is not None and loop is not None and not loop.is_closed():
            try:
                loop.call_soon_threadsafe(event.set)
            except RuntimeError:  # the loop closed between the check and the call
                pass

    # ----- the loop --------------------------------------------------------------------
    def _run(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        asyncio.set_event_loop(loop)
        try:
            loop.run_until_complete(self._startup())
        except BaseException as err:  # noqa: BLE001 - handed to start() in the caller
            self._start_error = err if isinstance(err, OSError) else OSError(str(err))
            self._ready.set()
            loop.close()
            return
        self._ready.set()
        try:
            loop.run_forever()
        finally:
            loop.run_until_complete(loop.shutdown_asyncgens())
            loop.close()

    async def _startup(self) -> None:
        self._frame_events = {stream: asyncio.Event() for stream in STREAM_MAGIC}
        self._dirty = asyncio.Event()
        app = web.Application(client_max_size=self.settings.max_request_bytes,
                              middlewares=[self._guard])
        app.router.add_get('/', self._index)
        app.router.add_get('/ws', self._websocket)
        app.router.add_get('/static/{name:.*}', self._static)
        app.router.add_post('/api/action', self._action)
        app.router.add_get('/api/status', self._status)
        self._runner = web.AppRunner(app, access_log=None, handle_signals=False,
                                     shutdown_timeout=1.0)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.policy.bind, self.policy.port,
                           reuse_address=True)
        await site.start()
        server = site._server  # private, but the only way to learn an ephemeral port
        self.port = server.sockets[0].getsockname()[1] if server and server.sockets \
            else self.policy.port
        self._tasks = [*(asyncio.ensure_future(self._encode_frames(stream))
                         for stream in STREAM_MAGIC),
                       asyncio.ensure_future(self._send_telemetry())]

    async def _shutdown(self) -> None:
        for task in self._tasks:
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        for client in list(self.clients):
            client.queue.close()
            await client.ws.close(code=WSCloseCode.GOING_AWAY, message=b'console stopping')
        if self._runner is not None:
            await self._runner.cleanup()
        asyncio.get_running_loop().stop()

    # ----- producers -------------------------------------------------------------------
    async def _encode_frames(self, stream: str) -> None:
        loop = asyncio.get_running_loop()
        event = self._frame_events[stream]
        kind = STREAM_KIND[stream]
        seq = 0
        # A token bucket, not a fixed period: the camera's own jitter must not make a frame
        # wait for the next slot, yet on average no more than max_fps go out. It holds a
        # second's worth: with two, a camera at just max_fps (30 fps, the default of
        # both) hit the empty bucket whenever its frames bunched, and waited (p50 13 ms
        # between the callback and the clients' queues at load 20).
        allowance, last = 2.0, time.monotonic()
        while True:
            await event.wait()
            event.clear()
            rate = self._max_fps(stream)
            depth = max(2.0, rate)
            now = time.monotonic()
            allowance = min(depth, allowance + (now - last) * rate)
            last = now
            if allowance < 1.0:
                await asyncio.sleep((1.0 - allowance) / rate)  # a newer frame may come: it wins
                event.clear()
                now = time.monotonic()
                allowance = min(depth, allowance + (now - last) * rate)
                last = now
            if not self.clients:
                continue
            with self._frame_lock:
                frame, self._frames[stream] = self._frames[stream], None
            if frame is None:
                continue
            allowance -= 1.0
            # The ROV camera's JPEG goes out as the camera made it: no decode, no encode.
            max_width = self.settings.max_width if stream == 'operator' else 0
            try:
                if frame.encoding == 'jpeg' and frame.overlay is None and not max_width:
                    jpeg = bytes(frame.data)
                else:
                    jpeg = await loop.run_in_executor(self._encoder, to_jpeg, frame,
                                                      self.settings.jpeg_quality, max_width)
            except FrameError as err:
                self.frame_errors += 1
                self.last_frame_error = f'{stream}: {err}'
                continue
            seq += 1
            if stream == 'operator':
                self.frames_encoded += 1
            self.frames_sent[stream] += 1
            message = pack(seq, frame.stamp, jpeg, stream, frame.arrived, time.time())
            for client in list(self.clients):
                client.queue.put(kind, message)

    def _max_fps(self, stream: str) -> float:
        return self.settings.max_fps if stream == 'operator' else self.settings.rov_max_fps

    async def _send_telemetry(self) -> None:
        period = 1.0 / self.settings.telemetry_rate
        while True:
            try:
                await asyncio.wait_for(self._dirty.wait(), timeout=1.0)
            except TimeoutError:
                pass  # a heartbeat: the ages still move, and the page sees the server live
            self._dirty.clear()
            self._dirty_pending = False
            if self.clients:
                snapshot = self.model.snapshot()
                snapshot['server'] = self.stats()
                for client in list(self.clients):
                    client.queue.put('telemetry', snapshot)
            await asyncio.sleep(period)

    def stats(self) -> dict[str, Any]:
        return {'clients': len(self.clients), 'dropped': self.dropped,
                'frames_encoded': self.frames_encoded, 'frames_sent': dict(self.frames_sent),
                'frame_errors': self.frame_errors,
                'last_frame_error': self.last_frame_error,
                'per_client': [{'client': c.number, 'sent': dict(c.sent),
                                'skipped': dict(c.queue.skipped)} for c in self.clients]}

    # ----- per-client sender -----------------------------------------------------------
    async def _sender(self, client: Client) -> None:
        timeout = self.settings.send_timeout
        while True:
            item = await client.queue.get()
            if item is None:
                return
            kind, payload = item
            try:
                if kind == 'telemetry':
                    series = self.model.since(client.cursors)
                    client.cursors = {name: part['next'] for name, part in series.items()}
                    message = json.dumps({**payload, 'series': series}, separators=(',', ':'))
                    await asyncio.wait_for(client.ws.send_str(message), timeout)
                else:
                    await asyncio.wait_for(client.ws.send_bytes(stamp_sent(payload,
                                                                           time.time())),
                                           timeout)
                    self._frame_sent(client, kind, payload)
                client.sent[kind] += 1
            except TimeoutError:
                self._drop(client, f'did not read for {timeout:g} s')
                return
            except (ConnectionError, RuntimeError) as err:
                self._drop(client, f'connection lost: {err}')
                return

    def _frame_sent(self, client: Client, kind: str, message: bytes) -> None:
        seq = HEADER.unpack_from(message)[1]
        client.frame_sent[kind] = seq
        self._flow(client, kind)

    def _flow(self, client: Client, kind: str) -> None:
        """Hold a camera stream while the page has frames_in_flight not yet drawn."""
        acked = client.frame_acked.get(kind)
        if acked is None:
            return   # a client that does not acknowledge: the socket's pace only
        in_flight = (client.frame_sent.get(kind, acked) - acked) & 0xFFFFFFFF
        if in_flight >= self.settings.frames_in_flight:
            client.queue.hold(kind, time.monotonic() + self.settings.ack_timeout)
        else:
            client.queue.hold(kind, None)

    def _acknowledged(self, client: Client, text: str) -> bool:
        """Take a page's 'drawn up to frame N' message; False where it is not one."""
        try:
            msg = json.loads(text)
            kind = STREAM_KIND[msg['ack']]
            seq = int(msg['seq'])
        except (ValueError, KeyError, TypeError):
            return False
        client.frame_acked[kind] = seq & 0xFFFFFFFF
        self._flow(client, kind)
        return True

    def _drop(self, client: Client, reason: str) -> None:
        if client not in self.clients:
            return
        self.clients.discard(client)
        client.queue.close()
        client.dropped_reason = reason
        self.dropped += 1
        log.info('client %d dropped: %s', client.number, reason)
        transport = client.request.transport
        if transport is not None:
            transport.abort()  # its socket buffer is full: closing politely would wait

    # ----- HTTP ------------------------------------------------------------------------
    @web.middleware
    async def _guard(self, request: web.Request, handler):
        """Every request: Host check, rate limit, token; then the security headers."""
        if not self.policy.host_ok(request.host):
            return self._refuse(403, 'this console answers only to its own address')
        if not self._requests.allow(request.remote or '?'):
            return self._refuse(429, 'too many requests')
        if request.path != '/' and not self._authorised(request):
            return self._refuse(401, 'an access token is needed: open the URL the console '
                                     'printed')
        try:
            response = await handler(request)
        except web.HTTPException as err:
            response = err
        for key, value in SECURITY_HEADERS.items():
            response.headers.setdefault(key, value)
        return response

    def _authorised(self, request: web.Request) -> bool:
        presented = request.cookies.get(COOKIE_NAME) or bearer(
            request.headers.get('Authorization'))
        return self.policy.token_ok(presented)

    @staticmethod
    def _refuse(status: int, text: str) -> web.Response:
        response = web.json_response({'ok': False, 'message': text}, status=status)
        for key, value in SECURITY_HEADERS.items():
            response.headers[key] = value
        return response

    async def _index(self, request: web.Request) -> web.StreamResponse:
        given = request.query.get('token')
        if given is not None:
            if not self.policy.token_ok(given):
                return self._refuse(401, 'wrong access token')
            # Keep the token in a cookie only, and drop it from the address bar and history.
            response = web.HTTPSeeOther('/')
            if self.policy.token is not None:
                response.set_cookie(COOKIE_NAME, given, httponly=True, samesite='Strict',
                                    path='/')
            raise response
        if not self._authorised(request):
            return self._refuse(401, 'an access token is needed: open the URL the console '
                                     'printed')
        return self._file(self.static_dir / 'index.html')

    async def _static(self, request: web.Request) -> web.StreamResponse:
        path = resolve_static(self.static_dir, request.match_info['name'])
        if path is None:
            return self._refuse(404, 'no such file')
        return self._file(path)

    @staticmethod
    def _file(path: Path) -> web.Response:
        kind = CONTENT_TYPES.get(path.suffix, 'application/octet-stream')
        return web.Response(body=path.read_bytes(), content_type=kind,
                            charset='utf-8' if kind.startswith('text') else None)

    async def _status(self, request: web.Request) -> web.Response:
        return web.json_response({'ok': True, **self.stats()})

    async def _action(self, request: web.Request) -> web.Response:
        origin = request.headers.get('Origin')
        # Browsers send Origin on every POST; a script (curl) may not, but then it must
        # have shown the token in a header, which no other site's page can make it do.
        if origin is not None and not self.policy.origin_ok(origin, request.host):
            return self._refuse(403, 'cross-origin request refused')
        if origin is None and self.policy.token is not None and not bearer(
                request.headers.get('Authorization')):
            return self._refuse(403, 'a POST without Origin must carry the token in '
                                     'an Authorization header')
        if request.content_type != 'application/json':
            return self._refuse(415, 'actions are JSON')
        if not self._action_limit.allow(request.remote or '?'):
            return self._refuse(429, 'too many actions')
        try:
            body = await request.json()
        except web.HTTPRequestEntityTooLarge:
            return self._refuse(413, 'request too large')
        except ValueError:
            return self._refuse(400, 'the body is not JSON')
        problem = self._action_problem(body)
        if problem:
            return self._refuse(400, problem)
        action = body['action']
        args = {'mode': body['mode']} if action == 'mode' else {}
        label = f'{action} {body["mode"]}' if action == 'mode' else action
        try:
            ok, message = await asyncio.wait_for(
                asyncio.wrap_future(self.actions(action, args)), self.settings.action_timeout)
        except TimeoutError:
            ok, message = False, f'no answer within {self.settings.action_timeout:g} s'
        self.model.add_action(label, ok, message)
        self.notify()
        return web.json_response({'ok': ok, 'action': label, 'message': message})

    def _action_problem(self, body: Any) -> str | None:
        if not isinstance(body, dict) or body.get('action') not in ACTIONS:
            return 'action must be one of ' + ', '.join(ACTIONS)
        if body['action'] == 'mode' and body.get('mode') not in self.settings.modes:
            return 'mode must be one of ' + ', '.join(self.settings.modes)
        return None

    # ----- WebSocket -------------------------------------------------------------------
    async def _websocket(self, request: web.Request) -> web.StreamResponse:
        if not self.policy.origin_ok(request.headers.get('Origin'), request.host):
            return self._refuse(403, 'WebSocket from another origin refused')
        if len(self.clients) >= self.settings.max_clients:
            return self._refuse(503, f'at most {self.settings.max_clients} clients at once')
        ws = web.WebSocketResponse(max_msg_size=self.settings.max_ws_message_bytes,
                                   heartbeat=10.0, compress=False)
        sock = request.transport.get_extra_info('socket') if request.transport else None
        if sock is not None:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF,
                            self.settings.send_buffer_bytes)
        await ws.prepare(request)
        self._numbers += 1
        client = Client(ws, request, self._numbers)
        self.clients.add(client)
        await ws.send_str(json.dumps({
            'type': 'hello', 'client': client.number, 'modes': list(self.settings.modes),
            'max_fps': self.settings.max_fps, 'rov_max_fps': self.settings.rov_max_fps,
            'telemetry_rate': self.settings.telemetry_rate}))
        self.notify()
        sender = asyncio.ensure_future(self._sender(client))
        incoming = RateLimiter(5.0, 20.0)
        # Acknowledgements come with every frame drawn: two cameras at up to 60 fps.
        acks = RateLimiter(150.0, 300.0)
        try:
            async for msg in ws:
                # The page sends nothing that changes state: only which frames it drew.
                # Anything else is bounded.
                if msg.type == WSMsgType.TEXT and acks.allow('ack') and \
                        self._acknowledged(client, msg.data):
                    continue
                if msg.type == WSMsgType.ERROR or not incoming.allow('ws'):
                    await ws.close(code=WSCloseCode.POLICY_VIOLATION, message=b'too fast')
                    break
        finally:
            self.clients.discard(client)
            client.queue.close()
            sender.cancel()
        return ws
