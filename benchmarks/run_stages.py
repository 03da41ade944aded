# SPDX-License-Identifier: Apache-2.0
"""Where a main job's command latency goes, stage by stage, from its run bag.

Run: . tools/env.sh && ./run.sh --out out/run [--composed] [--no-rov-camera]
     python benchmarks/run_stages.py out/run [--session bags/operator_session]

Prints, per recorded topic that carries a header stamp, the recorder's arrival minus the
stamp (p50, p99), beside the bridge's own command_latency (MAVLink send minus the stamp
of the input that caused the command) and what bag_play said about its lag against the
schedule (out/run/logs/bag_play.log). Then the hops, frame by frame (the messages that
carry one frame's stamp): bag_play to the recorder, the gesture node (landmarks to hand
state), the mapping node (head pose to cmd_vel, hand state to cmd_gripper).

`bag_play --restamp` stamps landmark-level inputs (landmarks, head pose, joy) when it
publishes them, so the age the session recorded them with (the bundled session: 20 ms
after their camera stamps, the perception it stands for) is in none of these figures;
it is printed for reference. The recorder is one more subscriber (its own wake-up is in
every arrival); the bridge's figure is the one the summary gives.
"""
import argparse
from pathlib import Path
import re
import sys

import numpy as np

REPO = Path(__file__).resolve().parents[1]
TOPICS = ('/joy', '/head/pose', '/hand/landmarks', '/hand/state', '/cmd_vel',
          '/cmd_camera_tilt', '/cmd_gripper')


def ages(bag: Path, firsts: dict[str, dict[int, int]] | None = None
         ) -> dict[str, list[float]]:
    """Per topic: arrival (bag time) minus header stamp, ms; command_latency values, ms.

    firsts, when given, is filled with topic -> {stamp: first arrival (ns)}.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    out: dict[str, list[float]] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, arrival, raw in reader.messages():
            if conn.topic not in TOPICS and 'command_latency' not in conn.topic:
                continue
            msg = reader.deserialize(raw, conn.msgtype)
            if 'command_latency' in conn.topic:
                out.setdefault(conn.topic, []).append(msg.data * 1e3)
                continue
            stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            if stamp:
                out.setdefault(conn.topic, []).append((arrival - stamp) * 1e-6)
                if firsts is not None:
                    firsts.setdefault(conn.topic, {}).setdefault(stamp, arrival)
    return out


# (hop, from topic, to topic): both carry the frame's stamp.
HOPS = (('bag_play to the recorder (head pose)', None, '/head/pose'),
        ('gesture_node: landmarks to hand state', '/hand/landmarks', '/hand/state'),
        ('mapping_node: head pose to cmd_vel', '/head/pose', '/cmd_vel'),
        ('mapping_node: head pose to cmd_camera_tilt', '/head/pose', '/cmd_camera_tilt'),
        ('mapping_node: hand state to cmd_gripper', '/hand/state', '/cmd_gripper'))


def hops(firsts: dict[str, dict[int, int]]) -> list[tuple[str, list[float]]]:
    """Per hop, frame by frame: arrival of `to` minus arrival of `from` (or the stamp), ms."""
    rows = []
    for name, source, target in HOPS:
        got = firsts.get(target, {})
        start = firsts.get(source, {}) if source else {s: s for s in got}
        rows.append((name, [(got[s] - start[s]) * 1e-6 for s in got if s in start]))
    return rows


def row(name: str, values: list[float], note: str = '') -> str:
    v = np.asarray(values)
    return (f'| {name} | {len(v)} | {np.percentile(v, 50):.2f} | {np.percentile(v, 99):.2f} '
            f'| {note} |')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('out', type=Path, help="the main job's --out folder")
    parser.add_argument('--session', type=Path, default=REPO / 'bags' / 'operator_session')
    args = parser.parse_args()
    firsts: dict[str, dict[int, int]] = {}
    run = ages(args.out / 'run_bag', firsts)
    recorded = ages(args.session)
    print(f'run {args.out}, session {args.session}')
    print('| stage (ms) | n | p50 | p99 | |')
    print('| --- | --- | --- | --- | --- |')
    for topic in TOPICS:
        if topic in recorded:
            print(row(f'session: {topic} recorded age', recorded[topic],
                      'arrival - stamp in the session bag (restamped away)'))
    log = args.out / 'logs' / 'bag_play.log'
    lag = re.search(r'late against the schedule: (.*)', log.read_text(errors='replace')) \
        if log.is_file() else None
    said = lag.group(1) if lag else "see the run's output (in bag_play.log when quiet)"
    print(f'| bag_play late against its schedule | | | | {said} |')
    for topic in TOPICS:
        if topic in run:
            print(row(f'{topic} at the recorder', run[topic], 'arrival - stamp'))
    for kind in ('velocity', 'tilt', 'gripper'):
        topic = f'/mavlink_bridge/command_latency/{kind}'
        if topic in run:
            print(row(f'MAVLink send ({kind})', run[topic], 'the bridge: send - stamp'))
    every = [v for k, v in run.items() if 'command_latency' in k for v in v]
    if every:
        print(row('MAVLink send, all (the summary)', every))
    print()
    print('| hop, frame by frame (ms) | n | p50 | p99 | |')
    print('| --- | --- | --- | --- | --- |')
    for name, values in hops(firsts):
        if values:
            print(row(name, values, 'first arrival of the stamp at the recorder'))
    return 0


if __name__ == '__main__':
    sys.exit(main())
