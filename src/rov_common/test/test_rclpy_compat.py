# SPDX-License-Identifier: Apache-2.0
"""rov_common.rclpy_compat: the private rclpy API the suite uses still works as assumed.

Fails loudly, naming what to re-check, when the pinned rclpy changes under it: another
version than the ones checked (TESTED_WITH), Node._parameter_overrides gone or no longer
what declare_parameter reads, or RCLError no longer what a publish on a shut-down context
raises.
"""
import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String

from rov_common import rclpy_compat

pytestmark = [pytest.mark.node, pytest.mark.timeout(60)]


def test_the_installed_rclpy_is_one_the_private_uses_were_checked_against():
    version = rclpy_compat.rclpy_version()
    assert version in rclpy_compat.TESTED_WITH, (
        f'rclpy {version} is installed, rov_common.rclpy_compat was checked against '
        f'{rclpy_compat.TESTED_WITH}: re-check every use it lists, then add the version')


def test_parameter_overrides_are_read_and_replaced_before_declaring():
    context = Context()
    rclpy.init(context=context, args=['probe', '--ros-args', '-p', 'rate:=5'])
    try:
        node = Node('probe', context=context)
        overrides = rclpy_compat.parameter_overrides(node)
        assert isinstance(overrides, dict), type(overrides)
        given = overrides['rate']
        assert isinstance(given, Parameter) and given.type_ == Parameter.Type.INTEGER
        overrides['rate'] = Parameter('rate', Parameter.Type.DOUBLE, 5.0)
        assert node.declare_parameter('rate', 1.0).value == 5.0
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_rclerror_is_what_a_publish_after_shutdown_raises():
    assert issubclass(rclpy_compat.RCLError, Exception)
    context = Context()
    rclpy.init(context=context)
    node = Node('probe', context=context)
    publisher = node.create_publisher(String, 'probe', 1)
    rclpy.try_shutdown(context=context)
    with pytest.raises(rclpy_compat.RCLError):
        publisher.publish(String(data='after shutdown'))
    node.destroy_node()
