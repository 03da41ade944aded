# SPDX-License-Identifier: Apache-2.0
"""Connection strings (pymavlink and mavros styles) and the byte transports behind them.

The transports are deliberately small: the bridge owns reconnection, byte counting and
timing itself instead of relying on pymavlink's mavutil files, which print to stdout and
sleep inside their reconnect logic.
"""
from dataclasses import dataclass
import fcntl
import re
import select
import socket
import termios
from typing import Protocol

DEFAULT_URL = 'tcp:127.0.0.1:5760'
UDP_MAX_PACKET = 65535
# Bytes a TCP link may hold unsent or unacknowledged before new messages are dropped
# instead of queued behind them: over a dark tether the kernel would otherwise keep
# every command of the outage and deliver them, in order, after the link returns. 1 KB
# is about 1.5 s of the default command stream: room for a lossy link's retransmissions,
# and a bound on what can arrive stale.
TCP_MAX_QUEUED = 1024


class LinkError(OSError):
    """The transport is gone (peer closed, reset, device unplugged)."""


@dataclass(frozen=True)
class LinkSpec:
    """Where and how to reach the vehicle."""

    kind: str  # 'tcp', 'udpin', 'udpout' or 'serial'
    host: str = ''
    port: int = 0
    device: str = ''
    baud: int = 115200

    def describe(self) -> str:
        if self.kind == 'serial':
            return f'{self.device}:{self.baud}'
        return f'{self.kind}:{self.host}:{self.port}'


def _host_port(text: str, url: str, default_host: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(':')
    if not sep:
        raise ValueError(f'connection {url!r}: expected host:port')
    host = host.strip('[]') or default_host
    if host == '@':
        host = default_host
    if not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f'connection {url!r}: port {port!r} is not in 1..65535')
    return host, int(port)


def parse_connection(url: str, baud: int = 115200) -> LinkSpec:
    """Parse a connection string as pymavlink/MAVProxy or mavros users write it.

    Accepted: ``tcp:host:port``, ``udpin:host:port``, ``udpout:host:port``,
    ``udp:host:port`` (= udpin), ``/dev/ttyUSB0`` or ``/dev/ttyUSB0:115200`` (or
    ``/dev/ttyUSB0,115200``), and mavros URLs ``tcp://host:port``,
    ``udp://bind_host:bind_port@remote_host:remote_port`` (``udp://@host:port`` and
    ``udp://:port@`` forms), ``serial:///dev/ttyACM0:57600``.
    Raises ValueError with the reason for anything else.
    """
    url = url.strip()
    if not url:
        raise ValueError('connection string is empty')
    if baud <= 0:
        raise ValueError(f'baud {baud} must be positive')
    match = re.fullmatch(r'(tcp|udp|udp-b|serial)://(.*)', url)
    if match:
        scheme, rest = match.groups()
        if scheme == 'tcp':
            host, port = _host_port(rest, url, '127.0.0.1')
            return LinkSpec('tcp', host, port)
        if scheme == 'serial':
            return _parse_serial(rest, url, baud)
        # mavros udp://[bind_host[:port]]@[remote_host[:port]]
        bind, _, remote = rest.partition('@')
        if remote:
            host, port = _host_port(remote, url, '127.0.0.1')
            return LinkSpec('udpout', host, port)
        if bind:
            host, port = _host_port(bind, url, '0.0.0.0')
            return LinkSpec('udpin', host, port)
        raise ValueError(f'connection {url!r}: no address')
    for prefix, kind in (('tcp:', 'tcp'), ('udpin:', 'udpin'), ('udpout:', 'udpout'),
                         ('udp:', 'udpin')):
        if url.startswith(prefix):
            default = '0.0.0.0' if kind == 'udpin' else '127.0.0.1'
            host, port = _host_port(url[len(prefix):], url, default)
            return LinkSpec(kind, host, port)
    if url.startswith('/') or url.upper().startswith('COM'):
        return _parse_serial(url, url, baud)
    raise ValueError(f'connection {url!r}: unknown form (use tcp:host:port, udpin:host:port, '
                     'udpout:host:port, /dev/ttyX[:baud], or a mavros URL)')


def _parse_serial(text: str, url: str, baud: int) -> LinkSpec:
    match = re.fullmatch(r'(.+?)(?:[:,](\d+))?', text)
    if not match or not match.group(1):
        raise ValueError(f'connection {url!r}: no serial device')
    device, given = match.groups()
    rate = int(given) if given else baud
    if rate <= 0:
        raise ValueError(f'connection {url!r}: baud must be positive')
    return LinkSpec('serial', device=device, baud=rate)


class Transport(Protocol):
    def read(self, timeout: float) -> bytes: ...

    def write(self, data: bytes) -> int: ...

    def close(self) -> None: ...


class _SocketTransport:
    sock: socket.socket

    def _wait(self, timeout: float) -> bool:
        ready, _, _ = select.select([self.sock], [], [], max(timeout, 0.0))
        return bool(ready)

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass


class TcpClient(_SocketTransport):
    """TCP client, as ArduSub SITL (a server on 5760) expects."""

    def __init__(self, host: str, port: int, connect_timeout: float = 2.0,
                 max_queued: int = TCP_MAX_QUEUED) -> None:
        self.sock = socket.create_connection((host, port), timeout=connect_timeout)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock.settimeout(None)
        self.max_queued = max_queued
        self.dropped = 0  # messages not written because the link was backed up

    def queued(self) -> int:
        """Bytes the kernel holds for this socket, not yet acknowledged by the peer."""
        try:
            buf = fcntl.ioctl(self.sock.fileno(), termios.TIOCOUTQ, b'\0\0\0\0')
        except OSError:
            return 0
        return int.from_bytes(buf, 'little', signed=True)

    def read(self, timeout: float) -> bytes:
        if not self._wait(timeout):
            return b''
        try:
            data = self.sock.recv(4096)
        except (ConnectionError, OSError) as err:
            raise LinkError(f'tcp receive failed: {err}') from err
        if not data:
            raise LinkError('tcp peer closed the connection')
        return data

    def write(self, data: bytes) -> int:
        # Never block the sender (the executor, the control loop) on a dark link, and
        # never queue a backlog: a message that does not fit is dropped whole.
        if self.queued() + len(data) > self.max_queued:
            self.dropped += 1
            return 0
        try:
            sent = self.sock.send(data, socket.MSG_DONTWAIT)
        except (BlockingIOError, InterruptedError):
            self.dropped += 1
            return 0
        except (ConnectionError, OSError) as err:
            raise LinkError(f'tcp send failed: {err}') from err
        if sent < len(data):
            # The kernel buffer is far larger than max_queued, so this is rare; the rest
            # is written blocking-free or the link counts as broken.
            try:
                self.sock.settimeout(0.05)
                self.sock.sendall(data[sent:])
            except OSError as err:
                raise LinkError(f'tcp send stalled: {err}') from err
            finally:
                self.sock.settimeout(None)
        return len(data)


class UdpIn(_SocketTransport):
    """Listen on a UDP port; answer whoever sent last (what mavutil udpin does)."""

    def __init__(self, host: str, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, port))
        self.peer: tuple[str, int] | None = None

    def read(self, timeout: float) -> bytes:
        if not self._wait(timeout):
            return b''
        try:
            data, addr = self.sock.recvfrom(UDP_MAX_PACKET)
        except OSError:
            return b''
        self.peer = addr
        return data

    def write(self, data: bytes) -> int:
        if self.peer is None:
            return 0  # nobody to talk to yet: a udpin link learns its peer from traffic
        try:
            return self.sock.sendto(data, self.peer)
        except OSError:
            return 0


class UdpOut(_SocketTransport):
    """Send to a fixed UDP address and read the replies on the same socket."""

    def __init__(self, host: str, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.addr = (socket.gethostbyname(host), port)

    def read(self, timeout: float) -> bytes:
        if not self._wait(timeout):
            return b''
        try:
            data, _ = self.sock.recvfrom(UDP_MAX_PACKET)
        except OSError:
            return b''  # ICMP port unreachable while the vehicle is away
        return data

    def write(self, data: bytes) -> int:
        try:
            return self.sock.sendto(data, self.addr)
        except OSError:
            return 0


class SerialLink:
    """A serial device (USB telemetry radio, FTDI on the tether)."""

    def __init__(self, device: str, baud: int) -> None:
        import serial  # pyserial, only needed for serial links
        self.port = serial.Serial(device, baud, timeout=0, write_timeout=0.5)

    def read(self, timeout: float) -> bytes:
        try:
            ready, _, _ = select.select([self.port.fileno()], [], [], max(timeout, 0.0))
            if not ready:
                return b''
            return self.port.read(4096)
        except Exception as err:  # pyserial raises its own exception types
            raise LinkError(f'serial read failed: {err}') from err

    def write(self, data: bytes) -> int:
        try:
            return self.port.write(data) or 0
        except Exception as err:
            raise LinkError(f'serial write failed: {err}') from err

    def close(self) -> None:
        try:
            self.port.close()
        except Exception:  # noqa: BLE001 - closing a dead port may fail; nothing to do
            pass


def open_transport(spec: LinkSpec) -> Transport:
    """Open the transport for spec; raises OSError (or LinkError) when it cannot."""
    if spec.kind == 'tcp':
        return TcpClient(spec.host, spec.port)
    if spec.kind == 'udpin':
        return UdpIn(spec.host, spec.port)
    if spec.kind == 'udpout':
        return UdpOut(spec.host, spec.port)
    if spec.kind == 'serial':
        try:
            return SerialLink(spec.device, spec.baud)
        except Exception as err:
            raise LinkError(f'cannot open {spec.device}: {err}') from err
    raise ValueError(f'unknown link kind {spec.kind!r}')
