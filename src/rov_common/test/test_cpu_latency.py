# SPDX-License-Identifier: Apache-2.0
import os
import struct

import pytest
from rov_common.cpu_latency import CpuLatencyRequest, current_limit_us, DEVICE, MAX_US

pytestmark = [pytest.mark.unit, pytest.mark.timeout(10)]


@pytest.mark.parametrize('bad', [-1, 1.5, True, MAX_US + 1, '0'])
def test_refuses_a_value_the_kernel_would_not_take(bad):
    with pytest.raises(ValueError, match='max_us'):
        CpuLatencyRequest(bad)


def test_holds_the_request_until_released(tmp_path):
    device = tmp_path / 'cpu_dma_latency'
    device.write_bytes(b'')
    request = CpuLatencyRequest(25, device)
    assert not request.held and request.status() == 'not held'
    assert request.hold()
    assert request.held and request.status() == 'held at 25 us'
    # The kernel reads one native 32-bit integer.
    assert struct.unpack('=i', device.read_bytes()) == (25,)
    assert request.hold(), 'a second hold keeps the one request'
    assert device.stat().st_size == 4
    fd = request._fd
    request.release()
    assert not request.held
    with pytest.raises(OSError):
        os.fstat(fd)   # closing the file is what ends the request


def test_a_refusal_is_reported_not_raised(tmp_path):
    request = CpuLatencyRequest(0, tmp_path / 'missing')
    assert not request.hold()
    assert not request.held
    assert 'cannot open' in request.error and 'missing' in request.error
    assert request.status().startswith('not held: cannot open')


def test_context_manager_releases(tmp_path):
    device = tmp_path / 'cpu_dma_latency'
    device.write_bytes(b'')
    with CpuLatencyRequest(0, device) as request:
        assert request.held
    assert not request.held


@pytest.mark.skipif(not os.access(DEVICE, os.W_OK),
                    reason=f'{DEVICE} is not writable here (needs root or a udev rule)')
def test_the_kernel_applies_the_request():
    # Other processes may hold their own requests (the limit is the smallest of all), so
    # only "at most ours while ours is held" is certain.
    with CpuLatencyRequest(0) as request:
        assert request.held, request.error
        assert current_limit_us() == 0
