# SPDX-License-Identifier: Apache-2.0
import socket

import pytest
from rov_common.domains import DOMAIN_GAIN, domain_in_use, lease_free_domain, PORT_BASE

pytestmark = [pytest.mark.unit, pytest.mark.timeout(20)]


def test_a_bound_rtps_port_marks_its_domain_used():
    lease = lease_free_domain()
    try:
        domain = lease.domain_id
        assert not domain_in_use(domain)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.bind(('127.0.0.1', PORT_BASE + DOMAIN_GAIN * domain + 11))
            assert domain_in_use(domain)
    finally:
        lease.close()


def test_two_leases_at_once_never_share_a_domain():
    leases = [lease_free_domain() for _ in range(8)]
    try:
        ids = [lease.domain_id for lease in leases]
        assert len(set(ids)) == len(ids)
        assert 0 not in ids
    finally:
        for lease in leases:
            lease.close()
