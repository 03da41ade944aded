# SPDX-License-Identifier: Apache-2.0
"""The runner's own ROS client: sees the bridge's vehicle state, arms, sets the mode.

It is what a pilot does at the console before a dive, done over the bridge's services.
It also watches /diagnostics for a perception source the landmark node reports unusable
(a camera that stopped, a video it cannot read), so that the run stops at once instead
of playing a session nobody is in.

The client joins the run's own ROS domain: its private context is initialised with the
run's domain id, whatever the process environment says.
"""
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rov_common.qos import LATCHED
from std_msgs.msg import Bool
from std_srvs.srv import SetBool, Trigger

# Above the bridge's longest answer: an ACK wait and a heartbeat wait of ack_timeout each
# (3 s by default, 8 s on a thin tether).
SERVICE_TIMEOUT = 20.0


class VehicleClient:
    """Context manager around a private rclpy context and one small node."""

    def __init__(self, bridge: str = 'mavlink_bridge', domain_id: int | None = None,
                 watch_source: str | None = None) -> None:
        self._bridge = bridge
        self._context = Context()
        if domain_id is None:
            rclpy.init(context=self._context)
        else:
            rclpy.init(context=self._context, domain_id=domain_id)
        self.node = Node('chain_runner', context=self._context)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self.node)
        self.state: dict[str, str] = {}
        # Name prefix of the diagnostics status whose ERROR means the source is unusable.
        self._watch_source = watch_source
        self.source_error: str | None = None
        # vehicle/state is latched and published on change only: a subscriber that joins
        # after the bridge's first message (or a respawned bridge's) still gets the
        # current state.
        self.node.create_subscription(DiagnosticStatus, 'vehicle/state', self._on_state,
                                      LATCHED)
        # The mapping node's engaged state (latched, on change): None until it is heard.
        self.engaged: bool | None = None
        self.node.create_subscription(Bool, 'engaged', self._on_engaged, LATCHED)
        if watch_source:
            self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)

    def __enter__(self) -> 'VehicleClient':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._context is None:
            return
        self._executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self._context)
        self._context = None

    @property
    def domain_id(self) -> int:
        return self._context.get_domain_id()

    def _on_state(self, msg: DiagnosticStatus) -> None:
        self.state = {kv.key: kv.value for kv in msg.values}

    def _on_engaged(self, msg: Bool) -> None:
        self.engaged = msg.data

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.startswith(self._watch_source) and \
                    status.level == DiagnosticStatus.ERROR and status.message:
                self.source_error = status.message

    def spin(self, seconds: float) -> None:
        self._executor.spin_once(timeout_sec=seconds)

    def connected(self) -> bool:
        return self.state.get('connected', '').lower() in ('true', '1', 'yes')

    def armed(self) -> bool:
        return self.state.get('armed', '').lower() in ('true', '1', 'yes')

    def _call(self, srv_type, name: str, request) -> tuple[bool, str]:
        client = self.node.create_client(srv_type, name)
        try:
            if not client.wait_for_service(timeout_sec=SERVICE_TIMEOUT):
                return False, f'service {name} not available'
            future = client.call_async(request)
            self._executor.spin_until_future_complete(future, timeout_sec=SERVICE_TIMEOUT)
            if not future.done() or future.result() is None:
                return False, f'service {name} did not answer within {SERVICE_TIMEOUT:.0f} s'
            result = future.result()
            return bool(result.success), result.message
        finally:
            self.node.destroy_client(client)

    def call_arm(self, arm: bool) -> tuple[bool, str]:
        return self._call(SetBool, f'/{self._bridge}/arm', SetBool.Request(data=arm))

    def call_mode(self, mode: str) -> tuple[bool, str]:
        return self._call(Trigger, f'/{self._bridge}/set_mode/{mode}', Trigger.Request())
