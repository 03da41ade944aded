# SPDX-License-Identifier: Apache-2.0
"""Run the simulated ArduSub vehicle on TCP and UDP like SITL, without ROS.

    sim_server [--tcp-port 5760] [--udp-port 0] [--udp-out HOST:PORT] [--bind 127.0.0.1]
               [--speed 1.0] [--config sim.yaml] [--signing-key HEX] [--duration S]
               [--video-udp HOST:PORT] [--log-level info]

Prints 'sim ready tcp=<port> udp=<port>' once listening. `SimServer` is the same loop for
sim_node, the demo and the benchmark: one thread, non-blocking sockets, fixed physics
steps paced against the wall clock by the real-time factor. With --video-udp the ROV
camera streams as RTP/H.264 over UDP like a BlueROV2's (rendered on a thread of its own).
"""
from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
import logging
import select
import signal
import socket
import sys
import threading
import time
from typing import Any

from rov_sim.config import check_value, load_yaml, make_config, SimConfig, SPECS
from rov_sim.mavlink_vehicle import Link, VehicleEndpoint
from rov_sim.pacing import ClockGate
from rov_sim.simulator import Simulator, Snapshot

LOG = logging.getLogger('rov_sim.server')
MAX_PENDING_OUT = 1 << 20  # bytes queued for a slow TCP client before telemetry is dropped


@dataclass
class _TcpClient:
    sock: socket.socket
    link: Link
    pending: bytearray
    dropped: int = 0


class SimServer:
    """The simulator, its MAVLink endpoint and its sockets, stepped in one loop."""

    def __init__(self, config: SimConfig) -> None:
        self.config = config
        self.sim = Simulator(config)
        key = bytes.fromhex(config.signing_key) if config.signing_key else None
        self.endpoint = VehicleEndpoint(self.sim, key, on_change=self._on_param_change)
        self.lock = threading.RLock()
        self._stop = threading.Event()
        self._listener: socket.socket | None = None
        self._udp: socket.socket | None = None
        self._udp_link: Link | None = None
        self._udp_peer: tuple[str, int] | None = None
        self._clients: dict[int, _TcpClient] = {}
        self.tcp_port = 0
        self.udp_port = 0
        self.steps = 0
        self.wall_started = 0.0
        self.on_step = None  # optional callback(snapshot) after each step, under the lock
        # Optional callback(simulated seconds) after each step, outside the lock: sim_node
        # publishes /clock from it (a --rate run's nodes run on simulated time).
        self.on_time = None
        # Simulated seconds the loop may fall behind the wall clock before it re-anchors
        # instead of catching up (None: the rule of _catch_up_too_long). As a clock source
        # for a --rate run a stall of the simulator then stalls the clock too, and a
        # process that stalled with it (all of a composed run) finds no time went by.
        self.max_catch_up: float | None = None
        # A --rate run's ClockGate (rov_sim.pacing): a step waits until the chain has caught
        # up with it; the vehicle reports its last MANUAL_CONTROL to it as 'pilot'.
        self.gate: ClockGate | None = None
        # With the gate: the simulated time the clock's listeners have heard, reported to
        # it as 'clock' (sim_node: its own ROS clock, i.e. what its executor took of /clock).
        self.heard: Callable[[], float | None] | None = None

    # ----- setup ---------------------------------------------------------------------
    def open(self) -> tuple[int, int]:
        """Bind the sockets; returns (tcp_port, udp_port), 0 for a disabled one."""
        c = self.config
        if c.tcp_port:
            listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            listener.bind((c.bind_address, c.tcp_port))
            listener.listen(8)
            listener.setblocking(False)
            self._listener = listener
            self.tcp_port = listener.getsockname()[1]
        if c.udp_port or c.udp_out:
            udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            udp.bind((c.bind_address, c.udp_port))  # udp_out alone: an ephemeral port
            udp.setblocking(False)
            self._udp = udp
            self.udp_port = udp.getsockname()[1]
        if c.udp_out:
            host, _, port = c.udp_out.rpartition(':')
            self._udp_peer = (socket.gethostbyname(host), int(port))
            self._udp_link = self.endpoint.add_link(f'udp:{c.udp_out}')
        return self.tcp_port, self.udp_port

    def ready_line(self) -> str:
        return f'sim ready tcp={self.tcp_port} udp={self.udp_port}'

    def close(self) -> None:
        for client in list(self._clients.values()):
            self._drop_client(client)
        for sock in (self._listener, self._udp):
            if sock is not None:
                sock.close()
        self._listener = self._udp = None

    def stop(self) -> None:
        self._stop.set()

    def _on_param_change(self, key: str, value: Any) -> str | None:
        return None  # every vehicle parameter answered over MAVLink may change live

    def set_speed(self, speed: float) -> None:
        with self.lock:
            self.config.values['speed'] = float(speed)
            self._anchor = None

    # ----- sockets -------------------------------------------------------------------
    def _drop_client(self, client: _TcpClient) -> None:
        self._clients.pop(client.sock.fileno(), None)
        self.endpoint.remove_link(client.link)
        try:
            client.sock.close()
        except OSError:
            pass

    def _accept(self) -> None:
        assert self._listener is not None
        while True:
            try:
                sock, addr = self._listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                LOG.warning('accept failed: %s', exc)
                return
            sock.setblocking(False)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            link = self.endpoint.add_link(f'tcp:{addr[0]}:{addr[1]}')
            self._clients[sock.fileno()] = _TcpClient(sock, link, bytearray())

    def _poll(self, timeout: float) -> None:
        readers = [s for s in (self._listener, self._udp) if s is not None]
        readers += [c.sock for c in self._clients.values()]
        if not readers:
            if timeout > 0:
                time.sleep(timeout)
            return
        try:
            ready, _, _ = select.select(readers, [], [], max(0.0, timeout))
        except (OSError, ValueError):
            return
        for sock in ready:
            if sock is self._listener:
                self._accept()
            elif sock is self._udp:
                self._read_udp()
            else:
                client = self._clients.get(sock.fileno())
                if client is not None:
                    self._read_tcp(client)

    def _read_tcp(self, client: _TcpClient) -> None:
        try:
            data = client.sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b''
        if not data:
            self._drop_client(client)
            return
        with self.lock:
            self.endpoint.receive(client.link, data)

    def _read_udp(self) -> None:
        assert self._udp is not None
        for _ in range(64):
            try:
                data, peer = self._udp.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if self._udp_link is None:
                self._udp_link = self.endpoint.add_link('udp')
            if peer != self._udp_peer:
                LOG.info('udp peer is now %s:%d', *peer)
                self._udp_peer = peer
            with self.lock:
                self.endpoint.receive(self._udp_link, data)

    def _flush(self) -> None:
        for client in list(self._clients.values()):
            out = client.link.take_output()
            if out:
                if len(client.pending) + len(out) > MAX_PENDING_OUT:
                    client.dropped += len(out)  # a GCS that does not read loses telemetry
                else:
                    client.pending += out
            if client.pending:
                try:
                    sent = client.sock.send(client.pending)
                    del client.pending[:sent]
                except (BlockingIOError, InterruptedError):
                    pass
                except OSError:
                    self._drop_client(client)
        if self._udp_link is not None:
            out = self._udp_link.take_output()
            if out and self._udp_peer is not None and self._udp is not None:
                try:
                    self._udp.sendto(out, self._udp_peer)
                except OSError:
                    pass

    # ----- loop ----------------------------------------------------------------------
    def step_once(self) -> None:
        """One physics step and the telemetry that falls due."""
        with self.lock:
            self.sim.step()
            self.endpoint.tick()
            self.steps += 1
            if self.on_step is not None:
                self.on_step(self.sim.snapshot())
            now = self.sim.time
        self._flush()
        if self.on_time is not None:
            self.on_time(now)

    def sim_time(self) -> float:
        """Return the simulated time (s) the vehicle has reached."""
        return self.sim.time

    def snapshot(self) -> Snapshot:
        with self.lock:
            return self.sim.snapshot()

    def _catch_up_too_long(self, behind_wall: float, speed: float) -> bool:
        """Tell whether a backlog is too long to step through in one burst.

        A burst steps faster than any client can answer. Bounded by 1 s of wall time, it
        could still cover more simulated time than FS_PILOT_TIMEOUT at a high speed, and
        fire the pilot-input failsafe (a disarm) on the simulator's own stall: at --speed
        10 a 0.3 s stall of its process is enough (the likely end of a sim_demo run in a
        loaded CI rehearsal). So it is bounded by half that timeout of simulated time too;
        at speed 1 the wall bound still decides.
        """
        if self.max_catch_up is not None and behind_wall * speed > self.max_catch_up:
            return True
        return behind_wall > 1.0 or behind_wall * speed > 0.5 * self.config.fs_pilot_timeout

    def run(self, duration: float | None = None) -> None:
        """Step until stop() or until `duration` simulated seconds have passed."""
        self.wall_started = time.monotonic()
        self._anchor: tuple[float, float] | None = None
        end = None if duration is None else self.sim.time + duration
        while not self._stop.is_set():
            if end is not None and self.sim.time >= end - 1e-9:
                break
            speed = float(self.config.speed)
            now = time.monotonic()
            if speed <= 0:
                if self._gated(now):
                    continue
                self._poll(0.0)
                self.step_once()
                continue
            # set_speed() (another thread) may clear the anchor at any moment: read it once.
            anchor = self._anchor
            if anchor is None:
                anchor = self._anchor = (now, self.sim.time)
            wall0, sim0 = anchor
            due = wall0 + (self.sim.time - sim0) / speed
            if now < due:
                self._poll(min(due - now, 0.05))
                continue
            if self._catch_up_too_long(now - due, speed):
                # Far behind the wall clock (a stall, or too fast a speed): re-anchor
                # rather than burst through the backlog.
                self._anchor = (now, self.sim.time)
            if self._gated(now):
                continue
            self._poll(0.0)
            self.step_once()
        self._flush()

    def _gated(self, now: float) -> bool:
        """Hold the next step while the gate says the chain is behind; True if held.

        Held, the loop still serves its sockets (the bridge's MANUAL_CONTROL releases it)
        and starts its pacing afresh from the release: no burst to catch up.
        """
        gate = self.gate
        if gate is None:
            return False
        pilot = self.sim.last_pilot_input
        if pilot is not None:
            gate.report('pilot', pilot)
        heard = self.heard() if self.heard is not None else None
        if heard is not None:
            gate.report('clock', heard)
        if gate.allow(self.sim.time + self.sim.dt, now):
            return False
        self._anchor = None
        self._poll(0.002)
        return True


def build_config(args: argparse.Namespace) -> SimConfig:
    overrides: dict[str, Any] = {}
    if args.config:
        for key, value in load_yaml(args.config).items():
            if key in SPECS:
                overrides[key] = value
            else:
                LOG.warning('%s: %s is not a simulator setting (ignored)', args.config, key)
    cli = {'tcp_port': args.tcp_port, 'udp_port': args.udp_port, 'bind_address': args.bind,
           'speed': args.speed, 'signing_key': args.signing_key, 'udp_out': args.udp_out,
           'video_udp': args.video_udp}
    overrides.update({k: v for k, v in cli.items() if v is not None})
    for key, value in overrides.items():
        _, reason = check_value(key, value)
        if reason:
            raise ValueError(reason)
    return make_config(overrides)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='sim_server', description='Simulated BlueROV2 speaking MAVLink like ArduSub '
        'SITL (no ROS). Settings: see docs/rov_sim.md; the same keys as sim_node.')
    p.add_argument('--tcp-port', type=int, default=None,
                   help='TCP server port (default 5760; 0 disables)')
    p.add_argument('--udp-port', type=int, default=None,
                   help='UDP listen port, replies to the last peer (default 0: off)')
    p.add_argument('--udp-out', default=None, metavar='HOST:PORT',
                   help='also send on UDP to this peer from the start (a GCS on udpin)')
    p.add_argument('--bind', default=None, help='address to bind (default 127.0.0.1)')
    p.add_argument('--speed', type=float, default=None,
                   help='real-time factor (default 1.0; >1 faster; 0 as fast as possible)')
    p.add_argument('--config', default=None, help='YAML settings (flat or ros__parameters)')
    p.add_argument('--signing-key', default=None,
                   help='MAVLink 2 signing key, 64 hex chars: then only signed input counts')
    p.add_argument('--duration', type=float, default=None,
                   help='exit after this many simulated seconds')
    p.add_argument('--video-udp', default=None, metavar='HOST:PORT',
                   help='stream the ROV camera as RTP/H.264 over UDP, as a BlueROV2 sends '
                   'it (QGroundControl listens on 127.0.0.1:5600); size and rate: the '
                   'camera_* settings of --config')
    p.add_argument('--log-level', default='info',
                   choices=['debug', 'info', 'warning', 'error'])
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), stream=sys.stderr,
                        format='[%(levelname)s] [%(name)s] %(message)s')
    try:
        config = build_config(args)
    except (ValueError, OSError) as exc:
        print(f'sim_server: {exc}', file=sys.stderr)
        return 2
    server = SimServer(config)
    try:
        server.open()
    except OSError as exc:
        print(f'sim_server: cannot listen: {exc}', file=sys.stderr)
        return 1
    camera = None
    if config.video_udp:
        from rov_sim.camera_stream import CameraStream, VideoUdpSink
        try:
            video = VideoUdpSink(config.video_udp, float(config.camera_fps))
        except (OSError, ValueError) as exc:
            server.close()
            print(f'sim_server: --video-udp {config.video_udp}: {exc}', file=sys.stderr)
            return 2
        camera = CameraStream(server.snapshot, config, [video])
        camera.start()
        LOG.info('ROV camera %dx%d at %g fps: RTP/H.264 to %s', config.camera_width,
                 config.camera_height, config.camera_fps, video.endpoint)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: server.stop())
    print(server.ready_line(), flush=True)
    try:
        server.run(args.duration)
    finally:
        if camera is not None:
            camera.stop()
            video.close()
        server.close()
    snap = server.sim.snapshot()
    LOG.info('stopped at t=%.1f s, x=%.2f y=%.2f depth=%.2f, signature rejects %d',
             snap.time, snap.body.x, snap.body.y, snap.body.depth,
             server.endpoint.signature_rejects)
    return 0


if __name__ == '__main__':
    sys.exit(main())
