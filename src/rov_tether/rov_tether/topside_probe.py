# SPDX-License-Identifier: Apache-2.0
"""A scripted operator on the topside host: commands and requests in, what came back out.

    python -m rov_tether.topside_probe --plan plan.json --out topside.jsonl

Runs beside the bridge (in the `topside` namespace), publishes `cmd_vel` as the mapping
node does (TwistStamped, a steady rate, stamped with the ROS clock), calls the bridge's
arm and mode services when the plan says, and records `vehicle/state` and telemetry
arrivals, one JSON line each with the wall time:

    {"commands": [{"from": 2, "to": 8, "vx": 0.3, "wz": 0.0}], "rate": 25,
     "requests": [{"at": 0.5, "call": "arm", "value": true}, {"at": 1, "call": "alt_hold"}],
     "duration": 20, "wait_connected": 30, "bridge": "mavlink_bridge"}

Plan time 0 is the first `vehicle/state` that says connected (line {"ev": "t0"}); outside
every command segment it publishes a zero command, as a mapping node with the dead-man
button up does. It stops by itself after `duration` s, then spins `grace` s more (default
8) for answers still on the way.

Optional keys, for a caller that can tell when it has what it came for:
- a request with `"after": S` instead of `"at"` is asked S s after the answer to the one
  before it (requests then run one at a time, in the plan's order);
- `"end_when_answered": true` ends the plan at the last answer (at `duration` at most);
- `"grace_until_answered": true` ends the grace once no answer is outstanding.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import TwistStamped
import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rov_common.entry import Tool, tool_main
from sensor_msgs.msg import Imu
from std_srvs.srv import SetBool, Trigger

from rov_common import qos

MODES = ('manual', 'stabilize', 'alt_hold', 'surface')


class TopsideProbe(Node):
    def __init__(self, plan: dict[str, Any], out) -> None:
        super().__init__('topside_probe')
        self.plan = plan
        self.out = out
        self.t0: float | None = None
        self.started = time.monotonic()
        self.finished = False
        bridge = plan.get('bridge', 'mavlink_bridge')
        group = ReentrantCallbackGroup()
        self.pub = self.create_publisher(TwistStamped, 'cmd_vel', qos.COMMANDS)
        # vehicle/state is latched and published on change only: a volatile subscription
        # that discovers the bridge after the connect never hears it, and the plan's
        # clock (t0) would never start.
        state_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(DiagnosticStatus, 'vehicle/state', self._on_state, state_qos)
        self.create_subscription(Imu, 'imu/data', self._on_imu, qos.SENSOR)
        self.arm = self.create_client(SetBool, f'/{bridge}/arm', callback_group=group)
        self.modes = {m: self.create_client(Trigger, f'/{bridge}/set_mode/{m}',
                                            callback_group=group) for m in MODES}
        requests = list(plan.get('requests', []))
        # In time order, unless some follow their predecessor's answer: then as written.
        self.pending = (sorted(requests, key=lambda r: r['at'])
                        if all('at' in r for r in requests) else requests)
        self.outstanding = 0  # requests asked and not answered yet
        self.last_answer: float | None = None  # plan time of the newest answer
        self.create_timer(1.0 / float(plan.get('rate', 25.0)), self._tick)

    def write(self, record: dict[str, Any]) -> None:
        record['t'] = round(time.time(), 4)
        self.out.write(json.dumps(record) + '\n')

    def _on_state(self, msg: DiagnosticStatus) -> None:
        values = {kv.key: kv.value for kv in msg.values}
        connected = values.get('connected') == 'true' or values.get('connected') == 'True'
        self.write({'ev': 'state', 'level': int.from_bytes(msg.level, 'little')
                    if isinstance(msg.level, bytes) else int(msg.level),
                    'connected': connected, 'armed': values.get('armed'),
                    'mode': values.get('mode'), 'age': values.get('heartbeat_age'),
                    'message': msg.message})
        if connected and self.t0 is None:
            self.t0 = time.monotonic()
            self.write({'ev': 't0'})

    def _on_imu(self, msg: Imu) -> None:
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        self.write({'ev': 'imu', 'stamp': round(stamp, 4)})

    def _command(self, t: float) -> tuple[float, float]:
        for seg in self.plan.get('commands', []):
            if seg['from'] <= t < seg['to']:
                return float(seg.get('vx', 0.0)), float(seg.get('wz', 0.0))
        return 0.0, 0.0

    def _tick(self) -> None:
        if self.finished:
            return
        now = time.monotonic()
        if self.t0 is None:
            if now - self.started > float(self.plan.get('wait_connected', 30.0)):
                self.write({'ev': 'error', 'what': 'vehicle never connected'})
                self.finished = True
            return
        t = now - self.t0
        if t > float(self.plan.get('duration', 30.0)) or (
                self.plan.get('end_when_answered') and self.answered()):
            self.finished = True
            return
        vx, wz = self._command(t)
        msg = TwistStamped()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = 'base_link'
        msg.twist.linear.x = vx
        msg.twist.angular.z = wz
        self.pub.publish(msg)
        self.write({'ev': 'cmd', 'vx': vx, 'wz': wz,
                    'stamp': round(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, 6)})
        while self.pending and self._due(self.pending[0], t):
            self._request(self.pending.pop(0))

    def answered(self) -> bool:
        """Whether every request of the plan has been asked and answered."""
        return not self.pending and self.outstanding == 0

    def _due(self, item: dict[str, Any], t: float) -> bool:
        if 'after' not in item:
            return item['at'] <= t
        if self.outstanding:
            return False
        previous = self.last_answer if self.last_answer is not None else 0.0
        return t >= previous + float(item['after'])

    def _request(self, item: dict[str, Any]) -> None:
        call = item['call']
        asked = time.time()
        if call in ('arm', 'disarm'):
            client, request = self.arm, SetBool.Request(data=(call == 'arm'))
        else:
            client, request = self.modes[call], Trigger.Request()
        if not client.service_is_ready():
            self.last_answer = time.monotonic() - self.t0
            self.write({'ev': 'request', 'call': call, 'asked': asked, 'success': False,
                        'message': 'service not available', 'answered': asked})
            return
        future = client.call_async(request)
        self.outstanding += 1

        def done(fut) -> None:
            self.outstanding -= 1
            self.last_answer = time.monotonic() - self.t0
            result = fut.result()
            self.write({'ev': 'request', 'call': call, 'asked': round(asked, 4),
                        'answered': round(time.time(), 4),
                        'success': bool(result.success) if result else False,
                        'message': result.message if result else repr(fut.exception())})
        future.add_done_callback(done)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog='topside_probe', description=__doc__.splitlines()[0])
    p.add_argument('--plan', required=True)
    p.add_argument('--out', required=True)
    args, ros_args = p.parse_known_args(argv)
    with open(args.plan, encoding='utf-8') as stream:
        plan = json.load(stream)
    return tool_main(lambda tool: operate(tool, plan, args.out), [p.prog, *ros_args])


def operate(tool: Tool, plan: dict[str, Any], out_path: str) -> int:
    """Run the plan, bounded by its wait, duration and grace; return the exit code."""
    with open(out_path, 'w', encoding='utf-8', buffering=1) as out:
        node = tool.add(TopsideProbe(plan, out))
        print('topside_probe ready', flush=True)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        # Bounded: the plan's wait and duration, plus room for answers still on the way.
        limit = time.monotonic() + float(plan.get('wait_connected', 30.0)) + float(
            plan.get('duration', 30.0)) + 15.0
        grace = None
        while rclpy.ok() and time.monotonic() < limit:
            executor.spin_once(timeout_sec=0.05)
            if node.finished:
                grace = grace or time.monotonic() + float(plan.get('grace', 8.0))
                if time.monotonic() > grace or (plan.get('grace_until_answered')
                                                and node.outstanding == 0):
                    break
        node.write({'ev': 'end'})
    return 0


if __name__ == '__main__':
    sys.exit(main())
