# SPDX-License-Identifier: Apache-2.0
"""tether_relay: impair a UDP or TCP link between two hosts, as a long or thin tether does.

    tether_relay --profile lossy --listen 127.0.0.1:14551 --forward 10.0.0.1:14550
                 [--mode udp|tcp] [--names commands,telemetry] [--seed N]
                 [--stats FILE] [--trace FILE [--trace-payload]] [--duration S]

Prints 'tether_relay ready <mode> listen=HOST:PORT forward=HOST:PORT' once listening (the
real port when --listen asks for port 0). SIGUSR1 restarts the outage schedule (the
profile's start_s count from then); SIGHUP re-reads the profile file (the link changes
from now on, counters carry on); SIGINT / SIGTERM stop it. The counters go to --stats
as JSON every half second and at exit, and to stdout at exit.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import os
from pathlib import Path
import signal
import sys

from rov_tether.profile import load, ProfileError
from rov_tether.relay import parse_address, Relay, write_json


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='tether_relay', description='Userspace tether impairment relay (UDP or TCP): '
        'delay and jitter, random and bursty loss, duplication, reordering, a bandwidth '
        'cap and scheduled outages, from a YAML profile. See docs/tether.md.')
    p.add_argument('--profile', default='clean',
                   help='preset (clean, lossy, outage, thin, radio) or a YAML file')
    p.add_argument('--listen', required=True, metavar='HOST:PORT',
                   help='where the relay receives (port 0: any free port)')
    p.add_argument('--forward', required=True, metavar='HOST:PORT',
                   help='where it sends what it receives')
    p.add_argument('--mode', choices=('udp', 'tcp', 'ether'), default='udp',
                   help='udp / tcp: relay a port; ether: bridge two interfaces frame by frame '
                   '(--listen IFACE_A --forward IFACE_B, root)')
    p.add_argument('--names', default='forward,reverse', metavar='A,B',
                   help='labels of the two directions in the counters')
    p.add_argument('--source', default='0.0.0.0',
                   help='address the upstream UDP sockets bind to')
    p.add_argument('--seed', type=int, default=None, help="override the profile's seed")
    p.add_argument('--stats', type=Path, default=None, help='write the counters here (JSON)')
    p.add_argument('--trace', type=Path, default=None,
                   help='write one JSON line per packet (forwarded or dropped) here')
    p.add_argument('--trace-payload', action='store_true',
                   help='include each packet in hex in the trace')
    p.add_argument('--duration', type=float, default=0.0,
                   help='exit after this many seconds (0: run until stopped)')
    p.add_argument('--log-level', default='warning',
                   choices=['debug', 'info', 'warning', 'error'])
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), stream=sys.stderr,
                        format='[%(levelname)s] [%(name)s] %(message)s')
    try:
        profile = load(args.profile)
        if args.seed is not None:
            profile = dataclasses.replace(profile, seed=args.seed)
        if args.mode == 'ether':
            listen, forward = (args.listen, 0), (args.forward, 0)
        else:
            listen = parse_address(args.listen)
            forward = parse_address(args.forward)
        names = tuple(n.strip() for n in args.names.split(','))
        if len(names) != 2 or not all(names) or names[0] == names[1]:
            raise ValueError(f'--names {args.names!r} must be two different labels A,B')
    except (ProfileError, ValueError) as exc:
        print(f'tether_relay: {exc}', file=sys.stderr)
        return 2
    if args.mode == 'tcp':
        lossy = [n for n in ('forward', 'reverse') if profile.direction(n).loss
                 or profile.direction(n).burst or profile.direction(n).duplicate
                 or profile.direction(n).reorder]
        if lossy:
            print('tether_relay: tcp: loss, duplication and reordering do not apply to a '
                  'stream (TCP repairs them); delay, jitter, bandwidth and outages do',
                  file=sys.stderr)
    trace = open(args.trace, 'w', encoding='utf-8') if args.trace else None
    try:
        relay = Relay(profile, listen, forward, args.mode, names, trace=trace,
                      trace_payload=args.trace_payload, source=args.source)
    except OSError as exc:
        print(f'tether_relay: cannot listen on {args.listen}: {exc}', file=sys.stderr)
        return 1
    parent = os.getppid()

    def tick() -> None:
        if args.stats:
            write_json(args.stats, relay.stats())
        if trace is not None:
            trace.flush()
        if os.getppid() != parent:
            relay.stop()  # whoever started us is gone: stop by ourselves

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: relay.stop())
    signal.signal(signal.SIGUSR1, lambda *_: relay.restart_schedule())

    def reload(*_) -> None:
        try:
            relay.set_profile(load(args.profile))
        except ProfileError as exc:
            print(f'tether_relay: reload refused, profile unchanged: {exc}', file=sys.stderr)
    signal.signal(signal.SIGHUP, reload)
    print(f'tether_relay ready {args.mode} listen={relay.listen_address[0]}:'
          f'{relay.listen_address[1]} forward={relay.forward_address[0]}:'
          f'{relay.forward_address[1]} profile={profile.name}', flush=True)
    try:
        relay.run(args.duration, on_tick=tick)
    finally:
        stats = relay.stats()
        relay.close()
        if args.stats:
            write_json(args.stats, stats)
        if trace is not None:
            trace.close()
    print(json.dumps(stats['directions'], sort_keys=True), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
