"""The runner's own ROS client: sees the bridge's vehicle state, arms, sets the mode.

It is what a pilot does at the console before a dive, done over the bridge's services.
"""
from diagnostic_msgs.msg import DiagnosticStatus
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import SetBool, Trigger

SERVICE_TIMEOUT = 10.0


class VehicleClient:
    """Context manager around a private rclpy context and one small node."""

    def __init__(self, bridge: str = 'mavlink_bridge') -> None:
        self._bridge = bridge
        self._context = Context()
        rclpy.init(context=self._context)
        self.node = Node('chain_runner', context=self._context)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self.node)
        self.state: dict[str, str] = {}
        self.node.create_subscription(DiagnosticStatus, 'vehicle/state', self._on_state, 10)

    def __enter__(self) -> 'VehicleClient':
        return self

    def __exit__(self, *exc) -> None:
        self._executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self._context)

    def _on_state(self, msg: DiagnosticStatus) -> None:
        self.state = {kv.key: kv.value for kv in msg.values}

    def spin(self, seconds: float) -> None:
        self._executor.spin_once(timeout_sec=seconds)

    def connected(self) -> bool:
        return self.state.get('connected', '').lower() in ('true', '1', 'yes')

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
