# SPDX-License-Identifier: Apache-2.0
import socket

import pytest
from rov_mavlink_bridge.connection import LinkError, LinkSpec, open_transport, parse_connection

pytestmark = pytest.mark.unit


@pytest.mark.parametrize('url, spec', [
    ('tcp:127.0.0.1:5760', LinkSpec('tcp', '127.0.0.1', 5760)),
    ('tcp://192.168.2.2:5760', LinkSpec('tcp', '192.168.2.2', 5760)),
    ('udpin:0.0.0.0:14550', LinkSpec('udpin', '0.0.0.0', 14550)),
    ('udp:0.0.0.0:14550', LinkSpec('udpin', '0.0.0.0', 14550)),
    ('udpout:192.168.2.1:14550', LinkSpec('udpout', '192.168.2.1', 14550)),
    ('udp://:14550@', LinkSpec('udpin', '0.0.0.0', 14550)),
    ('udp://0.0.0.0:14550@', LinkSpec('udpin', '0.0.0.0', 14550)),
    ('udp://@192.168.2.2:14555', LinkSpec('udpout', '192.168.2.2', 14555)),
    ('/dev/ttyUSB0', LinkSpec('serial', device='/dev/ttyUSB0', baud=57600)),
    ('/dev/ttyUSB0:115200', LinkSpec('serial', device='/dev/ttyUSB0', baud=115200)),
    ('/dev/ttyACM0,921600', LinkSpec('serial', device='/dev/ttyACM0', baud=921600)),
    ('serial:///dev/ttyACM0:57600', LinkSpec('serial', device='/dev/ttyACM0', baud=57600)),
])
def test_parses_pymavlink_and_mavros_forms(url, spec):
    assert parse_connection(url, baud=57600) == spec


@pytest.mark.parametrize('url', ['', 'tcp:host', 'tcp:host:99999', 'tcp:host:abc',
                                 'bogus:1:2', 'udp://', 'http://x:1'])
def test_rejects_malformed_with_a_reason(url):
    with pytest.raises(ValueError, match=r'.+'):
        parse_connection(url)


def test_describe_round_trips():
    for url in ('tcp:127.0.0.1:5760', 'udpin:0.0.0.0:14550', '/dev/ttyUSB0:115200'):
        spec = parse_connection(url)
        assert parse_connection(spec.describe()) == spec


def test_tcp_transport_moves_bytes_and_reports_peer_close(free_port):
    port = free_port('tcp')
    server = socket.socket()
    server.bind(('127.0.0.1', port))
    server.listen(1)
    link = open_transport(LinkSpec('tcp', '127.0.0.1', port))
    peer, _ = server.accept()
    link.write(b'abc')
    assert peer.recv(3) == b'abc'
    peer.sendall(b'xyz')
    assert link.read(1.0) == b'xyz'
    assert link.read(0.01) == b''
    peer.close()
    with pytest.raises(LinkError):
        for _ in range(10):
            link.read(0.2)
    link.close()
    server.close()


def test_udpin_answers_the_last_sender(free_port):
    port = free_port('udp')
    link = open_transport(LinkSpec('udpin', '127.0.0.1', port))
    assert link.write(b'nobody yet') == 0
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(('127.0.0.1', 0))
    peer.sendto(b'hello', ('127.0.0.1', port))
    assert link.read(1.0) == b'hello'
    link.write(b'back')
    peer.settimeout(1.0)
    assert peer.recvfrom(100)[0] == b'back'
    link.close()
    peer.close()


def test_tcp_refused_is_an_oserror(free_port):
    with pytest.raises(OSError):
        open_transport(LinkSpec('tcp', '127.0.0.1', free_port('tcp')))
