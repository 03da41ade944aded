# SPDX-License-Identifier: Apache-2.0
"""The relay on real sockets: UDP datagrams or TCP streams, impaired per direction.

One thread, one selector, one heap of deliveries. `forward` is the direction from the
listen side to the forward target, `reverse` the replies.

UDP: every peer that sends to the listen address gets its own upstream socket towards the
forward target (as a NAT would), so the target answers the relay and the relay answers
the peer. A MAVLink vehicle sending to a GCS on udpin sees one peer.
Ether: a userspace bridge between two interfaces (AF_PACKET, root): every Ethernet frame
that arrives on one leaves from the other, impaired, so everything between two hosts
(ARP, multicast DDS discovery, RTPS on any port, TCP) crosses the tether as it would a
netem bridge. `listen` and `forward` name the interfaces.
TCP: every accepted connection opens one to the forward target; bytes are impaired in
chunks as they are read (delay, jitter, bandwidth, outages; loss does not exist on a TCP
stream: TCP retransmits it away, so only its cost in delay shows). A full bandwidth queue
stops reading from that side, the way a TCP window does.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
import heapq
import json
import logging
import os
from pathlib import Path
import random
import selectors
import socket
import struct
import time
from typing import Any, TextIO

from rov_tether.impairment import Link, Schedule
from rov_tether.profile import DIRECTIONS, Profile

LOG = logging.getLogger('rov_tether.relay')
MAX_UDP_PEERS = 16
ETH_P_ALL = 0x0003
PACKET_OUTGOING = 4
MAX_DATAGRAM = 65535
TCP_CHUNK = 4096


def parse_address(text: str) -> tuple[str, int]:
    """'HOST:PORT' (or ':PORT' for all addresses) -> (host, port)."""
    host, sep, port = text.rpartition(':')
    if not sep or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f'address {text!r} must be HOST:PORT')
    return host or '0.0.0.0', int(port)


@dataclass
class _Stream:
    """One relayed TCP connection: the two sockets and what each still has to write."""

    down: socket.socket  # accepted from the listen side
    up: socket.socket  # towards the forward target
    connected: bool = False
    out: dict[str, bytearray] = field(default_factory=lambda: {'forward': bytearray(),
                                                               'reverse': bytearray()})
    in_flight: dict[str, int] = field(default_factory=lambda: {'forward': 0, 'reverse': 0})
    eof: dict[str, bool] = field(default_factory=lambda: {'forward': False, 'reverse': False})
    closed: bool = False


class Relay:
    """An impairing relay from `listen` to `forward` for 'udp' or 'tcp'."""

    def __init__(self, profile: Profile, listen: tuple[str, int], forward: tuple[str, int],
                 mode: str = 'udp', names: tuple[str, str] = DIRECTIONS,
                 clock: Callable[[], float] = time.monotonic,
                 trace: TextIO | None = None, trace_payload: bool = False,
                 source: str = '0.0.0.0') -> None:
        if mode not in ('udp', 'tcp', 'ether'):
            raise ValueError(f'mode {mode!r} must be udp, tcp or ether')
        self.profile = profile
        self.mode = mode
        self.names = dict(zip(DIRECTIONS, names, strict=True))
        self.listen_address = listen
        self.forward_address = forward
        self.source = source
        self.clock = clock
        self.trace = trace
        self.trace_payload = trace_payload
        self.started = clock()
        self.started_wall = time.time()
        self.schedule = Schedule(profile.outages, self.started)
        self.links = {
            name: Link(profile.direction(name), self.schedule,
                       random.Random(f'{profile.seed}:{name}'), stream=(mode == 'tcp'))
            for name in DIRECTIONS}
        self._sel = selectors.DefaultSelector()
        self._heap: list[tuple[float, int, Callable[[], None]]] = []
        self._seq = 0
        self._peers: dict[tuple[str, int], socket.socket] = {}  # udp: peer -> upstream
        self._streams: list[_Stream] = []
        self._stop = False
        if mode == 'ether':
            self._ports = {name: self._open_port(str(ifname), name)
                           for name, ifname in (('forward', listen[0]), ('reverse', forward[0]))}
            return
        self._listener = self._open_listener(listen)
        self.listen_address = self._listener.getsockname()[:2]

    # ----- setup -----------------------------------------------------------------------
    def _open_listener(self, address: tuple[str, int]) -> socket.socket:
        kind = socket.SOCK_DGRAM if self.mode == 'udp' else socket.SOCK_STREAM
        sock = socket.socket(socket.AF_INET, kind)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(address)
        if self.mode == 'tcp':
            sock.listen(8)
        sock.setblocking(False)
        self._sel.register(sock, selectors.EVENT_READ, ('listen', None))
        return sock

    def set_profile(self, profile: Profile) -> None:
        """Change what the link does from now on (the link degrading, or a backup modem).

        Counters, queues and the schedule's epoch carry on; the new outages count from it.
        """
        self.profile = profile
        for name, link in self.links.items():
            link.imp = profile.direction(name)
        self.schedule.outages = profile.outages
        self._trace({'ev': 'profile', 'name': profile.name})

    def _open_port(self, ifname: str, direction: str) -> socket.socket:
        # A raw port on one interface: every frame it receives goes out of the other one.
        sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ALL))
        sock.bind((ifname, 0))
        sock.setblocking(False)
        self._sel.register(sock, selectors.EVENT_READ, ('port', direction))
        return sock

    def _ether_from(self, direction: str) -> None:
        sock = self._ports[direction]
        out = self._ports['reverse' if direction == 'forward' else 'forward']
        for _ in range(64):
            try:
                data, address = sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if address[2] == PACKET_OUTGOING:
                continue  # our own sends on this port
            data = complete_checksums(data)

            def send(frame: bytes) -> None:
                try:
                    out.send(frame)
                except OSError:
                    pass  # e.g. a frame larger than the far side's MTU: lost
            self._impair(direction, data, send)

    def restart_schedule(self) -> None:
        """Count the outage schedule from now (the profile's start_s are relative to it)."""
        self.schedule.restart(self.clock())
        self._trace({'ev': 'schedule', 'outages': self._outages_wall()})

    def stop(self) -> None:
        self._stop = True

    def close(self) -> None:
        for key in list(self._sel.get_map().values()):
            try:
                key.fileobj.close()
            except OSError:
                pass
        self._sel.close()

    # ----- reporting -------------------------------------------------------------------
    def _wall(self, t: float) -> float:
        return self.started_wall + (t - self.started)

    def _outages_wall(self) -> list[dict[str, float]]:
        return [{'start': round(self._wall(a), 4), 'end': round(self._wall(b), 4)}
                for a, b in self.schedule.intervals()]

    def stats(self) -> dict[str, Any]:
        """Counters per direction, the profile and the outages (wall clock), for reports."""
        elapsed = max(1e-9, self.clock() - self.started)
        directions = {}
        for name, link in self.links.items():
            d = link.counters.to_dict()
            d['bytes_per_s_in'] = round(d['bytes_in'] / elapsed, 2)
            d['bytes_per_s_out'] = round(d['bytes_out'] / elapsed, 2)
            directions[self.names[name]] = d
        return {'profile': self.profile.summary(), 'mode': self.mode,
                'listen': _text(self.listen_address),
                'forward': _text(self.forward_address),
                'started_wall': round(self.started_wall, 4),
                'elapsed_s': round(elapsed, 3), 'outages': self._outages_wall(),
                'directions': directions}

    def _trace(self, record: dict[str, Any]) -> None:
        if self.trace is not None:
            record.setdefault('t', round(time.time(), 6))
            self.trace.write(json.dumps(record, separators=(',', ':')) + '\n')

    def _trace_packet(self, direction: str, event: str, data: bytes, delay: float = -1.0
                      ) -> None:
        if self.trace is None:
            return
        record: dict[str, Any] = {'dir': self.names[direction], 'ev': event, 'n': len(data)}
        if delay >= 0:
            record['delay_ms'] = round(delay * 1e3, 3)
        if self.trace_payload:
            record['hex'] = data.hex()
        self._trace(record)

    # ----- scheduling ------------------------------------------------------------------
    def _at(self, due: float, action: Callable[[], None]) -> None:
        self._seq += 1
        heapq.heappush(self._heap, (due, self._seq, action))

    def _impair(self, direction: str, data: bytes, send: Callable[[bytes], None]) -> None:
        link = self.links[direction]
        now = self.clock()
        link.last_drop = ''
        dues = link.submit(len(data), now)
        if link.last_drop:
            self._trace_packet(direction, f'drop_{link.last_drop}', data)
        for due in dues:
            def deliver(due=due) -> None:
                if link.deliver(len(data), due, now):
                    self._trace_packet(direction, 'forward', data, due - now)
                    send(data)
                else:
                    self._trace_packet(direction, 'drop_outage', data)
            self._at(due, deliver)

    # ----- UDP ---------------------------------------------------------------------------
    def _udp_upstream(self, peer: tuple[str, int]) -> socket.socket:
        sock = self._peers.get(peer)
        if sock is not None:
            return sock
        if len(self._peers) >= MAX_UDP_PEERS:
            oldest, old_sock = next(iter(self._peers.items()))
            self._sel.unregister(old_sock)
            old_sock.close()
            del self._peers[oldest]
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind((self.source, 0))
        sock.setblocking(False)
        self._sel.register(sock, selectors.EVENT_READ, ('upstream', peer))
        self._peers[peer] = sock
        LOG.info('udp peer %s:%d', *peer)
        return sock

    def _udp_from_listen(self) -> None:
        for _ in range(64):
            try:
                data, peer = self._listener.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            upstream = self._udp_upstream(peer[:2])
            target = self.forward_address

            def send(payload: bytes, sock=upstream, target=target) -> None:
                try:
                    sock.sendto(payload, target)
                except OSError:
                    pass  # an unreachable target is a lost packet, as on a real link
            self._impair('forward', data, send)

    def _udp_from_upstream(self, sock: socket.socket, peer: tuple[str, int]) -> None:
        for _ in range(64):
            try:
                data, _ = sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return

            def send(payload: bytes) -> None:
                try:
                    self._listener.sendto(payload, peer)
                except OSError:
                    pass
            self._impair('reverse', data, send)

    # ----- TCP ---------------------------------------------------------------------------
    def _tcp_accept(self) -> None:
        try:
            down, _ = self._listener.accept()
        except (BlockingIOError, InterruptedError, OSError):
            return
        down.setblocking(False)
        up = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        up.setblocking(False)
        for sock in (down, up):
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        stream = _Stream(down, up)
        try:
            up.connect(self.forward_address)
        except BlockingIOError:
            pass
        except OSError as exc:
            LOG.warning('cannot connect to %s:%d: %s', *self.forward_address, exc)
            down.close()
            up.close()
            return
        self._streams.append(stream)
        self._sel.register(down, selectors.EVENT_READ, ('down', stream))
        self._sel.register(up, selectors.EVENT_WRITE, ('up', stream))

    def _tcp_events(self, stream: _Stream) -> None:
        """Re-register both sockets for what they can do now."""
        if stream.closed:
            return
        queue = {name: self.links[name].imp.queue_bytes for name in DIRECTIONS}
        want_down = 0
        if stream.in_flight['forward'] < queue['forward'] and not stream.eof['forward']:
            want_down |= selectors.EVENT_READ
        if stream.out['reverse']:
            want_down |= selectors.EVENT_WRITE
        want_up = 0
        if not stream.connected:
            want_up = selectors.EVENT_WRITE
        else:
            if stream.in_flight['reverse'] < queue['reverse'] and not stream.eof['reverse']:
                want_up |= selectors.EVENT_READ
            if stream.out['forward']:
                want_up |= selectors.EVENT_WRITE
        for sock, role, want in ((stream.down, 'down', want_down), (stream.up, 'up', want_up)):
            registered = sock in self._sel.get_map()
            try:
                if want and registered:
                    self._sel.modify(sock, want, (role, stream))
                elif want:
                    self._sel.register(sock, want, (role, stream))
                elif registered:
                    self._sel.unregister(sock)
            except (KeyError, ValueError, OSError):
                pass

    def _tcp_close(self, stream: _Stream) -> None:
        if stream.closed:
            return
        stream.closed = True
        for sock in (stream.down, stream.up):
            try:
                self._sel.unregister(sock)
            except (KeyError, ValueError):
                pass
            try:
                sock.close()
            except OSError:
                pass
        if stream in self._streams:
            self._streams.remove(stream)

    def _tcp_ready(self, role: str, stream: _Stream, events: int) -> None:
        sock = stream.down if role == 'down' else stream.up
        direction_in = 'forward' if role == 'down' else 'reverse'
        direction_out = 'reverse' if role == 'down' else 'forward'
        if role == 'up' and not stream.connected and events & selectors.EVENT_WRITE:
            err = stream.up.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
            if err:
                LOG.warning('cannot connect to %s:%d: %s', *self.forward_address,
                            os.strerror(err))
                self._tcp_close(stream)
                return
            stream.connected = True
            self._tcp_events(stream)
            return
        if events & selectors.EVENT_READ:
            try:
                data = sock.recv(TCP_CHUNK)
            except (BlockingIOError, InterruptedError):
                data = None
            except OSError:
                data = b''
            if data == b'':
                stream.eof[direction_in] = True
                self._at(self._stream_drained_at(direction_in),
                         lambda: self._tcp_finish(stream))
            elif data:
                stream.in_flight[direction_in] += len(data)

                def send(payload: bytes, d=direction_in) -> None:
                    stream.in_flight[d] -= len(payload)
                    stream.out[d] += payload
                    self._tcp_flush(stream)
                self._impair(direction_in, data, send)
        if events & selectors.EVENT_WRITE:
            self._tcp_flush(stream, only=direction_out)
        self._tcp_events(stream)

    def _stream_drained_at(self, direction: str) -> float:
        return max(self.clock(), self.links[direction].last_due) + 1e-3

    def _tcp_finish(self, stream: _Stream) -> None:
        # One side closed and what it sent before has been delivered: close both.
        self._tcp_flush(stream)
        self._tcp_close(stream)

    def _tcp_flush(self, stream: _Stream, only: str | None = None) -> None:
        if stream.closed:
            return
        for direction in DIRECTIONS if only is None else (only,):
            buf = stream.out[direction]
            if not buf or (direction == 'forward' and not stream.connected):
                continue
            sock = stream.up if direction == 'forward' else stream.down
            try:
                sent = sock.send(buf)
                del buf[:sent]
            except (BlockingIOError, InterruptedError):
                pass
            except OSError:
                self._tcp_close(stream)
                return
        self._tcp_events(stream)

    # ----- loop --------------------------------------------------------------------------
    def run_once(self, max_wait: float) -> None:
        """Wait up to max_wait s for traffic or a delivery, then handle what is due."""
        now = self.clock()
        wait = max_wait
        if self._heap:
            wait = max(0.0, min(wait, self._heap[0][0] - now))
        for key, events in self._sel.select(wait):
            role, extra = key.data
            if role == 'port':
                self._ether_from(extra)
            elif role == 'listen':
                if self.mode == 'udp':
                    self._udp_from_listen()
                else:
                    self._tcp_accept()
            elif role == 'upstream':
                self._udp_from_upstream(key.fileobj, extra)
            else:
                self._tcp_ready(role, extra, events)
        now = self.clock()
        while self._heap and self._heap[0][0] <= now:
            _, _, action = heapq.heappop(self._heap)
            action()

    def run(self, duration: float | None = None, on_tick: Callable[[], None] | None = None,
            tick: float = 0.5) -> None:
        """Relay until stop(), or for `duration` s; on_tick every `tick` s (stats files)."""
        end = None if duration is None or duration <= 0 else self.clock() + duration
        next_tick = self.clock() + tick
        while not self._stop:
            now = self.clock()
            if end is not None and now >= end:
                break
            limit = min(next_tick - now, 0.2)
            if end is not None:
                limit = min(limit, end - now)
            self.run_once(max(0.0, limit))
            if on_tick is not None and self.clock() >= next_tick:
                next_tick = self.clock() + tick
                on_tick()


def _checksum(data: bytes) -> int:
    if len(data) % 2:
        data += b'\0'
    total = sum(struct.unpack(f'!{len(data) // 2}H', data))
    while total >> 16:
        total = (total & 0xFFFF) + (total >> 16)
    return ~total & 0xFFFF


def complete_checksums(frame: bytes) -> bytes:
    """Give an IPv4 UDP or TCP frame a valid checksum before it is sent on.

    A veth hands a packet socket its frames with the checksum left to the hardware
    (checksum offload); sent on as they are, the far host drops them as corrupt. UDP over
    IPv4 may carry no checksum at all (0); TCP is summed again.
    """
    if len(frame) < 34 or frame[12:14] != b'\x08\x00':
        return frame
    ihl = (frame[14] & 0x0F) * 4
    proto = frame[23]
    flags_offset = struct.unpack('!H', frame[20:22])[0]
    if flags_offset & 0x3FFF and flags_offset & 0x1FFF:
        return frame  # a later fragment: no transport header in it
    start = 14 + ihl
    if proto == 17 and len(frame) >= start + 8:
        return frame[:start + 6] + b'\0\0' + frame[start + 8:]
    if proto == 6 and not flags_offset & 0x2000 and len(frame) >= start + 20:
        total = struct.unpack('!H', frame[16:18])[0]
        segment = bytearray(frame[start:14 + total])
        segment[16:18] = b'\0\0'
        pseudo = frame[26:34] + struct.pack('!BBH', 0, 6, len(segment))
        segment[16:18] = struct.pack('!H', _checksum(pseudo + bytes(segment)))
        return frame[:start] + bytes(segment) + frame[14 + total:]
    return frame


def _text(address: tuple[str, int]) -> str:
    return f'{address[0]}:{address[1]}'


def write_json(path: Path, data: dict[str, Any]) -> None:
    """Write JSON atomically: a reader never sees half a file."""
    tmp = path.with_name(path.name + '.tmp')
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True) + '\n', encoding='utf-8')
    os.replace(tmp, path)
