# SPDX-License-Identifier: Apache-2.0
"""The parameter policy with real rclpy nodes: start-up refusals and live changes."""
import math
import subprocess
import sys

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rov_common.params import matrix_rule, NodeParameters, Param, ParameterError
from rov_common.processes import program_lines

pytestmark = [pytest.mark.node, pytest.mark.timeout(30)]

PARAMS = [
    Param('rate', 25.0, 'control rate', 'Hz', low=1.0, high=100.0),
    Param('mode', 'alt_hold', 'flight mode', choices=('manual', 'alt_hold')),
    Param('port', 5760, 'TCP port', low=1, high=65535, read_only=True),
    Param('gain', [1.0, 0.0, 0.0, 1.0], 'map', rule=matrix_rule(2, 2), rule_text='2x2'),
]


def make(overrides, check=None, on_change=None):
    node = Node('probe', parameter_overrides=[Parameter(k, value=v)
                                              for k, v in overrides.items()])
    return node, NodeParameters(node, PARAMS, check=check, on_change=on_change)


@pytest.mark.parametrize('overrides, words', [
    ({'rate': -5.0}, ['rate=-5.0', '[1, 100] Hz']),
    ({'rate': 'fast'}, ["rate='fast'", 'float']),
    ({'rate': math.nan}, ['rate=nan', 'finite']),
    ({'mode': 'sideways'}, ["mode='sideways'", 'one of']),
    ({'gain': [1.0, 2.0]}, ['gain=[1.0, 2.0]', '2x2 = 4 numbers']),
    ({'port': 0}, ['port=0', '[1, 65535]']),
])
def test_invalid_start_values_raise_one_line(rclpy_init, overrides, words):
    with pytest.raises(ParameterError) as info:
        make(overrides)
    text = str(info.value)
    assert '\n' not in text and text.startswith('probe: invalid parameter ')
    for word in words:
        assert word in text


def test_integer_for_a_float_is_taken_as_float(rclpy_init):
    node, params = make({'rate': 5, 'gain': [1, 0, 0, 2]})
    assert params['rate'] == 5.0 and isinstance(params['rate'], float)
    assert params['gain'] == [1.0, 0.0, 0.0, 2.0]
    node.destroy_node()


def test_cross_rule_refuses_at_start(rclpy_init):
    def check(values):
        return 'rate must be 25 in manual' if values['mode'] == 'manual' and \
            values['rate'] != 25.0 else None
    with pytest.raises(ParameterError, match='rate must be 25 in manual'):
        make({'mode': 'manual', 'rate': 10.0}, check=check)


def test_live_change_is_validated_then_applied(rclpy_init):
    seen = []
    node, params = make({}, on_change=seen.append)
    bad = node.set_parameters([Parameter('rate', value=500.0)])[0]
    assert not bad.successful and params['rate'] == 25.0 and not seen
    bad = node.set_parameters([Parameter('port', value=6000)])[0]
    assert not bad.successful
    bad = node.set_parameters([Parameter('gain', value=[1.0])])[0]
    assert not bad.successful and '2x2' in bad.reason
    ok = node.set_parameters([Parameter('rate', value=50.0)])[0]
    assert ok.successful and params['rate'] == 50.0
    assert seen == [{'rate': 50.0}]
    node.destroy_node()


def test_a_node_main_exits_non_zero_with_one_line(tmp_path):
    script = tmp_path / 'probe.py'
    script.write_text(
        'from rclpy.node import Node\n'
        'from rov_common.entry import node_main\n'
        'from rov_common.params import NodeParameters, Param\n'
        'class Probe(Node):\n'
        '    def __init__(self):\n'
        '        super().__init__("probe")\n'
        '        NodeParameters(self, [Param("rate", 25.0, "rate", "Hz", 1.0, 100.0)])\n'
        'node_main(Probe, description="probe")\n')
    for ros_args, words in ((['-p', 'rate:=-5.0'], 'rate=-5.0'),
                            (['-p', 'rate:=fast'], "rate='fast'"),
                            (['--params-file', str(tmp_path / 'missing.yaml')],
                             'cannot read parameter file')):
        done = subprocess.run([sys.executable, str(script), '--ros-args', *ros_args],
                              capture_output=True, text=True, timeout=30)
        assert done.returncode != 0
        lines = program_lines(done.stderr)
        assert len(lines) == 1, done.stderr
        assert words in lines[0]


@pytest.mark.unit
def test_program_lines_leave_out_only_the_middleware_log():
    shm = ('\x1b[37;1m2026-12-16 04:10:51.070 \x1b[31;1m[\x1b[37;1mRTPS_TRANSPORT_SHM\x1b[31;1m'
           ' Error] \x1b[37mFailed init_port fastrtps_port7000: open_and_lock_file failed\x1b[m')
    ours = 'mapping_node: invalid parameter head_timeout=-5.0: must be in [0.01, 10] s'
    plain = '2026-12-16 04:10:51.070 [RTPS_TRANSPORT_SHM Error] Failed init_port'
    quoted = 'bridge_node: [RTPS_TRANSPORT_SHM Error] is not ours to hide'
    assert program_lines(f'{shm}\n{ours}\n\n{plain}\n{quoted}\n') == [ours, quoted]
