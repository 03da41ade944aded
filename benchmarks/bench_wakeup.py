# SPDX-License-Identifier: Apache-2.0
"""Benchmark: what waking up from idle costs, with and without a CPU wake-up request.

Run: . tools/env.sh && python benchmarks/bench_wakeup.py [--rounds 2]

Every node of the chain sleeps for most of each 33 ms camera period, then does a few
hundred microseconds of work. This measures that pattern alone:

1. The same small piece of Python work (serialise a hand/state JointState, a json.dumps,
   a numpy sum), timed right after a sleep of 33 ms, 5 ms or none, and once more straight
   after ("again"): the difference is the price of the wake-up, not of the work.
2. One DDS hop (bench_hop's relay, EventsExecutor) at 30 Hz: latency and the relay's
   CPU per message.

Each with no request and with a request of 0 us on /dev/cpu_dma_latency (what
landmark_node's `cpu_wakeup_latency` asks by default), alternating, `--rounds` times.
Prints tables and the load average; asserts nothing. Needs write access to the device
(root) for the second half of each pair.
"""
import argparse
import json
import os
from pathlib import Path
import sys
import time

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_hop import measure, spun_node
from bench_perception import load, Samples

PERIODS_MS = (1000.0 / 30.0, 5.0, 0.0)


def python_work(period_ms: float, count: int) -> tuple[Samples, Samples]:
    """Time the work after a sleep of period_ms, then again at once (us)."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    msg = JointState(name=['hand_open', 'hand_open_probability', 'hand_openness'],
                     position=[1.0, 0.9, 0.8])

    def work() -> None:
        serialize_message(msg)
        json.dumps({'hand_open': [1, 2, 3], 'state': 'open'})
        np.ones(21).sum()
    for _ in range(20):
        work()
    first, again = Samples(), Samples()
    for _ in range(count):
        if period_ms:
            time.sleep(period_ms * 1e-3)
        t0 = time.perf_counter()
        work()
        t1 = time.perf_counter()
        work()
        t2 = time.perf_counter()
        first.add((t1 - t0) * 1e6)
        again.add((t2 - t1) * 1e6)
    return first, again


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rounds', type=int, default=2)
    parser.add_argument('--count', type=int, default=300, help='samples per period')
    parser.add_argument('--hop-seconds', type=float, default=10.0)
    opts = parser.parse_args()
    from rov_common.cpu_latency import CpuLatencyRequest
    driver = Path('/sys/devices/system/cpu/cpuidle/current_driver')
    work_rows, hop_rows = [], []
    with spun_node('bench_wakeup') as node:
        print(f'bench_wakeup {time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}: '
              f'{os.cpu_count()} cores, {load()}; cpuidle driver '
              f'{driver.read_text().strip() if driver.exists() else "unknown"}')
        for round_ in range(1, opts.rounds + 1):
            for ask in (None, 0):
                request = CpuLatencyRequest(ask) if ask is not None else None
                if request is not None and not request.hold():
                    print(f'  request refused: {request.error}; skipped')
                    continue
                label = 'none' if request is None else f'{ask} us'
                try:
                    for period in PERIODS_MS:
                        first, again = python_work(period, opts.count)
                        work_rows.append((label, round_, period, first, again))
                    hop_rows.append((label, round_,
                                     measure(node, 'events', opts.hop_seconds, 30.0)))
                finally:
                    if request is not None:
                        request.release()
                print(f'  round {round_}, request {label} done; {load()}')
    print()
    print('| request | round | sleep before (ms) | work p50 (us) | p99 | again p50 | again p99 |')
    print('| --- | --- | --- | --- | --- | --- | --- |')
    for label, round_, period, first, again in work_rows:
        print(f'| {label} | {round_} | {period:.1f} | {first.p(50):.1f} | {first.p(99):.1f} '
              f'| {again.p(50):.1f} | {again.p(99):.1f} |')
    print()
    print('| request | round | one hop p50 (ms) | p99 | there and back p50 | p99 '
          '| relay CPU per message (ms) |')
    print('| --- | --- | --- | --- | --- | --- | --- |')
    for label, round_, r in hop_rows:
        one, two = r['one'], r['two']
        if not one.n:
            print(f'| {label} | {round_} | - | - | - | - | - |')
            continue
        print(f'| {label} | {round_} | {one.p(50):.2f} | {one.p(99):.2f} | {two.p(50):.2f} '
              f'| {two.p(99):.2f} | {r["cpu_ms"]:.3f} |')
    print(f'end: {load()}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
