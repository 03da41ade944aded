# SPDX-License-Identifier: Apache-2.0
"""Watch the vehicle from its own side of the tether: what it does, not what the GCS hears.

    python -m rov_tether.vehicle_probe --connect tcp:127.0.0.1:5760 --out vehicle.jsonl
                                       [--duration S]

A second MAVLink client of the vehicle (rov_sim's sim_server, or SITL's second port),
started next to it (in the `rov` namespace), so the tether does not touch what it sees.
It never sends a HEARTBEAT or sticks (it must not hide the GCS's absence from the
vehicle's failsafes); it only asks for LOCAL_POSITION_NED and ATTITUDE at 20 Hz. One JSON
line per message of interest, with the wall time it arrived:
  {"t": ..., "m": "HEARTBEAT", "armed": true, "mode": 2, "status": 4}
  {"t": ..., "m": "STATUSTEXT", "text": "Lost manual control"}
  {"t": ..., "m": "POS", "x": .., "y": .., "z": .., "vx": .., "vy": .., "vz": .., "yaw": ..}
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import sys
import time

os.environ.setdefault('MAVLINK20', '1')
from pymavlink.dialects.v20 import ardupilotmega as mavlink

PROBE_SYSTEM = 253  # not the GCS (255): the vehicle must not take our messages as sticks


def _connect(url: str, deadline: float) -> socket.socket:
    kind, _, rest = url.partition(':')
    host, _, port = rest.rpartition(':')
    if kind != 'tcp' or not port.isdigit():
        raise ValueError(f'--connect {url!r} must be tcp:HOST:PORT')
    while True:
        try:
            return socket.create_connection((host, int(port)), timeout=1.0)
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog='vehicle_probe', description=__doc__.splitlines()[0])
    p.add_argument('--connect', default='tcp:127.0.0.1:5760')
    p.add_argument('--out', required=True)
    p.add_argument('--duration', type=float, default=600.0,
                   help='exit after this many seconds (it always stops by itself)')
    p.add_argument('--rate', type=float, default=20.0, help='position and attitude rate (Hz)')
    args = p.parse_args(argv)
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(1))
    end = time.monotonic() + args.duration
    try:
        sock = _connect(args.connect, time.monotonic() + 15.0)
    except (OSError, ValueError) as exc:
        print(f'vehicle_probe: {exc}', file=sys.stderr)
        return 1
    sock.settimeout(0.2)
    mav = mavlink.MAVLink(None, srcSystem=PROBE_SYSTEM, srcComponent=191)
    mav.robust_parsing = True
    interval_us = 1e6 / args.rate
    for msg_id in (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_ATTITUDE):
        sock.sendall(mavlink.MAVLink_command_long_message(
            1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, interval_us, 0, 0, 0, 0,
            0).pack(mav))
    yaw = 0.0
    print('vehicle_probe ready', flush=True)
    with open(args.out, 'w', encoding='utf-8') as out:
        while not stop and time.monotonic() < end:
            try:
                data = sock.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                break
            if not data:
                break
            now = round(time.time(), 4)
            for msg in mav.parse_buffer(data) or []:
                kind = msg.get_type()
                record = None
                if kind == 'HEARTBEAT' and msg.get_srcSystem() == 1:
                    record = {'m': kind, 'armed': bool(msg.base_mode
                                                       & mavlink.MAV_MODE_FLAG_SAFETY_ARMED),
                              'mode': msg.custom_mode, 'status': msg.system_status}
                elif kind == 'STATUSTEXT':
                    record = {'m': kind, 'text': msg.text}
                elif kind == 'ATTITUDE':
                    yaw = msg.yaw
                elif kind == 'LOCAL_POSITION_NED':
                    record = {'m': 'POS', 'x': round(msg.x, 4), 'y': round(msg.y, 4),
                              'z': round(msg.z, 4), 'vx': round(msg.vx, 4),
                              'vy': round(msg.vy, 4), 'vz': round(msg.vz, 4),
                              'yaw': round(yaw, 4)}
                if record is not None:
                    record['t'] = now
                    out.write(json.dumps(record) + '\n')
            out.flush()
    sock.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
