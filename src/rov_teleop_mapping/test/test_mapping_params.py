# SPDX-License-Identifier: Apache-2.0
"""The mapping node's parameters under the one policy: start-up refusals, live changes."""
import math

import pytest
from rclpy.parameter import Parameter
from rov_common.params import ParameterError
from rov_common.processes import program_lines
from rov_teleop_mapping.mapping_node import MappingNode, PARAMS

pytestmark = [pytest.mark.node, pytest.mark.timeout(60)]

A_MIN_ABOVE_A_MAX = '[0.6, -0.6, -1.0, -1.0, -0.5]'   # a_max[0] is 0.5


@pytest.mark.e2e
@pytest.mark.parametrize('params, ros_args, words', [
    ({'head_timeout': -5.0}, [], ['head_timeout=-5.0', 'must be in [0.01, 10] s']),
    ({'rate': 'fast'}, [], ["rate='fast'", 'must be of type float, not str']),
    ({'enable_button': 4.5}, [], ['enable_button=4.5', 'must be of type int']),
    ({'gain': '[1.0, 2.0]'}, [], ['gain=[1.0, 2.0]', 'must hold 25 numbers, not 2']),
    ({'yaw_mode': 'sideways'}, [], ["yaw_mode='sideways'", "one of 'rate', 'heading'"]),
    ({'a_min': A_MIN_ABOVE_A_MAX}, [], ['a_min[0] = 0.6 must be below a_max[0] = 0.5']),
    ({'tau': '[0.1, 0.0, 0.1, 0.1, 0.1]'}, [], ['tau=[0.1, 0.0', 'numbers > 0']),
    ({}, ['--params-file', '/nonexistent.yaml'],
     ['/nonexistent.yaml', 'No such file']),
], ids=['out-of-range', 'wrong-type', 'int-for-float', 'invalid-matrix', 'bad-choice',
        'a_min-above-a_max', 'bad-vector', 'missing-params-file'])
def test_invalid_start_value_exits_with_one_line(ros_process, params, ros_args, words):
    proc = ros_process('rov_teleop_mapping', 'mapping_node', params=params, ros_args=ros_args)
    code = proc.wait(30.0)
    output = proc.output()
    assert code is not None, f'still running on an invalid parameter:\n{output}'
    assert code != 0
    lines = program_lines(output)
    assert len(lines) == 1, output
    assert lines[0].startswith('mapping_node: ') and 'Traceback' not in output
    for word in words:
        assert word in lines[0], lines[0]


@pytest.fixture
def node(rclpy_init):
    made = []

    def make(**overrides):
        made.append(MappingNode(parameter_overrides=[Parameter(k, value=v)
                                                     for k, v in overrides.items()]))
        return made[-1]
    yield make
    for n in made:
        n.destroy_node()


@pytest.mark.node
def test_every_parameter_has_a_descriptor(node):
    mapping = node()
    for param in PARAMS:
        desc = mapping.describe_parameter(param.name)
        assert desc.description, param.name
        assert desc.read_only == param.read_only
    for name in ('rate', 'twist_stamped', 'base_frame', 'depth_frame'):
        assert mapping.describe_parameter(name).read_only, name
    timeout = mapping.describe_parameter('head_timeout')
    assert '[s]' in timeout.description and timeout.floating_point_range[0].to_value == 10.0


@pytest.mark.node
def test_same_refusals_in_process(node):
    with pytest.raises(ParameterError, match=r'a_min\[0\] = 0.6 must be below a_max\[0\]'):
        node(a_min=[0.6, -0.6, -1.0, -1.0, -0.5])
    with pytest.raises(ParameterError, match='initial_depth = 5 must lie in'):
        node(initial_depth=5.0, max_depth=2.0)
    with pytest.raises(ParameterError, match='finite'):
        node(gain=[math.nan] * 25)


@pytest.mark.node
def test_integers_for_a_list_of_doubles_are_doubles(node):
    mapping = node(a_min=[-1, -1, -1, -1, -1], head_timeout=1)
    assert mapping.core.config.a_min == [-1.0] * 5
    assert mapping.core.config.head_timeout == 1.0


@pytest.mark.node
def test_live_change_refused_leaves_everything_as_it_was(node):
    mapping = node()
    config = mapping.core.config
    for bad in (Parameter('a_min', value=[0.6, -0.6, -1.0, -1.0, -0.5]),
                Parameter('gain', value=[1.0] * 24),
                Parameter('tau', value=[0.1, 0.0, 0.1, 0.1, 0.1]),
                Parameter('yaw_mode', value='sideways'),
                Parameter('head_timeout', value=20.0),
                Parameter('rate', value=50.0),          # read-only: the timer period
                Parameter('base_frame', value='other')):
        result = mapping.set_parameters([bad])[0]
        assert not result.successful and result.reason, bad.name
        assert mapping.core.config is config, bad.name   # on-set validates, applies nothing
    assert 'a_min[0] = 0.6 must be below a_max[0]' in mapping.set_parameters(
        [Parameter('a_min', value=[0.6, -0.6, -1.0, -1.0, -0.5])])[0].reason
    assert mapping.get_parameter('rate').value == 25.0


@pytest.mark.node
def test_live_change_applied_after_it_is_accepted(node):
    mapping = node()
    tau = [0.1, 0.1, 0.2, 0.2, 0.2]
    result = mapping.set_parameters([Parameter('tau', value=tau),
                                     Parameter('yaw_mode', value='heading')])
    assert all(r.successful for r in result)
    assert mapping.core.config.tau == tau and mapping.core.filters[2].tau == 0.2
    assert mapping.core.yaw_mode == 'heading'
    # Several parameters at once are checked together: a wider box with a wider dead band.
    result = mapping.set_parameters_atomically([
        Parameter('a_min', value=[-1.0, -0.6, -1.0, -1.0, -0.5]),
        Parameter('a_max', value=[1.0, 0.6, 1.0, 1.0, 0.5]),
        Parameter('dead_band', value=[0.7, 0.08, 0.05, 0.05, 0.15])])
    assert result.successful, result.reason
    assert mapping.core.config.dead_band[0] == 0.7
    assert mapping.core.map.a_max[0] == 1.0
    assert mapping.set_parameters([Parameter('min_interval', value=0.01)])[0].successful
    assert mapping.params['min_interval'] == 0.01
