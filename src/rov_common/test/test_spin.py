# SPDX-License-Identifier: Apache-2.0
"""rov_common.spin: what the nodes rely on keeps working on both executors.

In one process with real rclpy (a node spun by rov_common.spin on a thread, a client
node beside it): timers on ROS time follow a /clock publisher (bag replay), steady
timers fire, the parameter services run the on-set check and the post-set apply,
a service answers, latched state reaches a late subscriber, a thread other than the
executor's publishes, and a shutdown ends the spin with ExternalShutdownException.
Then the real node executables on their default executor end cleanly on SIGINT and
SIGTERM.
"""
from __future__ import annotations

import gc
import signal
import threading
import time

import pytest
from rcl_interfaces.msg import ParameterType
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rosgraph_msgs.msg import Clock as ClockMsg
from rov_common.params import NodeParameters, Param
from rov_common.qos import LATCHED, SENSOR
from rov_common.spin import make_executor, SideNode, spin
from std_msgs.msg import String
from std_srvs.srv import Trigger

pytestmark = [pytest.mark.node, pytest.mark.timeout(60)]
# the executors a node offers (--executor); 'multi' is the composed process's
NODE_EXECUTORS = ('events', 'single')


class Spun:
    """A node spun by rov_common.spin on a thread, and a client node in the test thread."""

    def __init__(self, node: Node, kind: str) -> None:
        self.node = node
        self.ended: list[BaseException] = []
        self.thread = threading.Thread(target=self._run, args=(kind,), daemon=True)
        self.client = Node('spin_probe_client')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.client)
        self.thread.start()

    def _run(self, kind: str) -> None:
        try:
            spin(self.node, kind)
        except BaseException as err:  # noqa: BLE001 - the test reads how it ended
            self.ended.append(err)

    def pump(self, until, timeout: float) -> bool:
        """Spin the client until until() holds or timeout s pass."""
        deadline = time.monotonic() + timeout
        while not until() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)
        return bool(until())

    def finish(self) -> None:
        """Shut rclpy down: the spin must end by itself, with ExternalShutdownException."""
        rclpy.shutdown()
        self.thread.join(10.0)
        assert not self.thread.is_alive(), 'spin did not end on shutdown'
        assert [type(e) for e in self.ended] == [ExternalShutdownException], self.ended
        self.executor.shutdown()
        self.client.destroy_node()
        self.node.destroy_node()


@pytest.fixture
def unfreeze():
    """rov_common.spin freezes the heap: give the test process its collector back."""
    yield
    gc.unfreeze()


@pytest.mark.node
@pytest.mark.parametrize('kind', NODE_EXECUTORS)
def test_timers_on_ros_time_follow_the_clock_topic(rclpy_init, unfreeze, kind):
    node = Node('spin_probe', parameter_overrides=[Parameter('use_sim_time', value=True)])
    ros_ticks: list[int] = []
    steady_ticks: list[float] = []
    node.create_timer(0.1, lambda: ros_ticks.append(node.get_clock().now().nanoseconds))
    node.create_timer(0.05, lambda: steady_ticks.append(time.monotonic()),
                      clock=Clock(clock_type=ClockType.STEADY_TIME))
    run = Spun(node, kind)
    try:
        clock_pub = run.client.create_publisher(ClockMsg, '/clock', 10)
        assert run.pump(lambda: clock_pub.get_subscription_count() > 0, 10.0)
        assert run.pump(lambda: len(steady_ticks) >= 5, 10.0), 'steady timer never fired'
        assert not ros_ticks, 'a ROS-time timer fired before any /clock'
        # 2 s of replayed time in 0.1 s steps, from t = 100 s.
        for step in range(1, 21):
            msg = ClockMsg()
            msg.clock.sec, msg.clock.nanosec = 100 + step // 10, (step % 10) * 100_000_000
            clock_pub.publish(msg)
            run.pump(lambda: False, 0.03)
        assert run.pump(lambda: len(ros_ticks) >= 15, 10.0), ros_ticks
        assert all(100.0 <= t * 1e-9 <= 102.0 + 1e-6 for t in ros_ticks), ros_ticks
        held = len(ros_ticks)
        run.pump(lambda: False, 0.5)    # the replayed clock stands still: so do its timers
        assert len(ros_ticks) <= held + 1
    finally:
        run.finish()


@pytest.mark.node
@pytest.mark.parametrize('kind', NODE_EXECUTORS)
def test_parameters_services_latched_state_and_threads(rclpy_init, unfreeze, kind):
    node = Node('spin_probe')
    applied: list[dict] = []
    params = NodeParameters(node, [Param('mode', 'manual', 'mode', choices=('manual', 'hold'))],
                            on_change=applied.append)
    calls: list[int] = []

    def trigger(request, response):
        calls.append(1)
        response.success, response.message = True, 'done'
        return response
    node.create_service(Trigger, '~/trigger', trigger)
    latched = node.create_publisher(String, 'state', LATCHED)
    latched.publish(String(data='armed'))
    stream = node.create_publisher(String, 'stream', SENSOR)
    run = Spun(node, kind)
    try:
        client = run.client
        parameters = AsyncParameterClient(client, 'spin_probe')
        assert parameters.wait_for_services(10.0)
        results = []
        for value in ('hold', 'sideways'):   # the on-set check refuses the second
            future = parameters.set_parameters([Parameter('mode', value=value)])
            assert run.pump(future.done, 10.0)
            results.append(future.result().results[0])
        assert results[0].successful
        assert not results[1].successful and 'must be one of' in results[1].reason
        assert run.pump(lambda: params['mode'] == 'hold', 5.0)  # applied after the set
        assert [list(change) for change in applied] == [['mode']]
        future = parameters.get_parameters(['mode'])
        assert run.pump(future.done, 10.0)
        value = future.result().values[0]
        assert value.type == ParameterType.PARAMETER_STRING and value.string_value == 'hold'

        service = client.create_client(Trigger, '/spin_probe/trigger')
        assert service.wait_for_service(10.0)
        future = service.call_async(Trigger.Request())
        assert run.pump(future.done, 10.0)
        assert future.result().message == 'done' and calls == [1]

        late: list[str] = []    # joins after the publish: gets it all the same
        client.create_subscription(String, 'state', lambda m: late.append(m.data), LATCHED)
        assert run.pump(lambda: late == ['armed'], 10.0), late

        # A worker thread publishes while the executor spins (the landmark node's worker,
        # the bridge's link thread do so).
        seen: list[str] = []
        client.create_subscription(String, 'stream', lambda m: seen.append(m.data), SENSOR)
        assert run.pump(lambda: stream.get_subscription_count() > 0, 10.0)
        worker = threading.Thread(target=lambda: [stream.publish(String(data=str(i)))
                                                  or time.sleep(0.01) for i in range(20)])
        worker.start()
        assert run.pump(lambda: len(seen) >= 15, 10.0), seen
        worker.join(5.0)
    finally:
        run.finish()


@pytest.mark.node
@pytest.mark.parametrize('kind', NODE_EXECUTORS)
def test_a_callback_caught_by_the_shutdown_ends_the_spin_as_a_shutdown(rclpy_init, unfreeze,
                                                                         kind):
    """A signal shuts the context down while a timer runs: its publish fails, the node ends.

    The race a SIGINT can hit in a node (the mapping node's timer publishing as rclpy's
    handler shuts the context down), made certain: the callback shuts down, then publishes.
    """
    node = Node('spin_probe')
    pub = node.create_publisher(String, 'stream', SENSOR)

    def tick() -> None:
        rclpy.shutdown()
        pub.publish(String(data='after'))
    node.create_timer(0.05, tick)
    ended: list[BaseException] = []

    def run() -> None:
        try:
            spin(node, kind)
        except BaseException as err:  # noqa: BLE001 - the test reads how it ended
            ended.append(err)
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(20.0)
    assert not thread.is_alive(), 'spin did not end'
    assert [type(e) for e in ended] == [ExternalShutdownException], ended
    node.destroy_node()


@pytest.mark.node
def test_a_side_node_serves_a_coroutine_beside_the_events_executor(rclpy_init, unfreeze):
    """The bridge's services: async callbacks under the parent's names, on their thread."""
    parent = Node('side_parent', namespace='/side_check')
    side = SideNode(parent, '_services')

    async def answer(request, response):
        response.success, response.message = True, 'pong'
        return response
    name = parent.resolve_service_name('~/ping')
    assert name == '/side_check/side_parent/ping'
    side.node.create_service(Trigger, name, answer)
    spun = Spun(parent, 'events')
    client = spun.client.create_client(Trigger, '/side_check/side_parent/ping')
    assert client.wait_for_service(10.0)
    future = client.call_async(Trigger.Request())
    assert spun.pump(future.done, 10.0)
    assert future.result().message == 'pong'
    assert ('side_parent_services', '/side_check') in \
        spun.client.get_node_names_and_namespaces()
    start = time.monotonic()
    side.destroy()
    assert time.monotonic() - start < 1.0
    spun.finish()


@pytest.mark.node
def test_an_unknown_executor_is_refused():
    with pytest.raises(ValueError, match="not 'threads'"):
        make_executor('threads')


@pytest.mark.e2e
@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_nodes_on_the_events_executor_end_cleanly_on_a_signal(ros_process, free_port, signum):
    """The mapping, sim and bridge nodes (default executor: events) stop at once."""
    nobody = free_port('tcp')   # no vehicle there: the bridge retries, as it does at sea
    procs = [ros_process('rov_teleop_mapping', 'mapping_node'),
             ros_process('rov_sim', 'sim_node', params={'tcp_port': 0}),
             ros_process('rov_mavlink_bridge', 'bridge_node',
                         params={'connection': f'tcp:127.0.0.1:{nobody}'})]
    deadline = time.monotonic() + 60.0
    # Both log a line once their node is built; then they are spinning.
    while (not all(p.output().strip() for p in procs) or not all(p.alive() for p in procs)
           ) and time.monotonic() < deadline:
        time.sleep(0.05)
    for proc in procs:
        assert proc.alive() and proc.output().strip(), proc.output()
    time.sleep(0.5)
    for proc in procs:
        proc.proc.send_signal(signum)
    for proc in procs:
        assert proc.proc.wait(20) == 0, proc.output()
        assert 'Traceback' not in proc.output(), proc.output()
