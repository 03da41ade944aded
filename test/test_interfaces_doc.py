# SPDX-License-Identifier: Apache-2.0
"""docs/interfaces.md's topic table is what the nodes create: names, types, QoS.

Each node of the chain is built in this process (real rclpy, default parameters, in a
namespace so that relative, private and absolute names can be told apart) and its
publishers and subscriptions are read back through rclpy's public API. The table under
"Every topic, by node" must list exactly those, with their QoS profile; on a mismatch the
test prints the table the nodes give, to paste.
"""
from pathlib import Path
import re

import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

pytestmark = [pytest.mark.node, pytest.mark.timeout(120)]

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / 'docs' / 'interfaces.md'
SECTION = '## Every topic, by node'
NAMESPACE = '/doc_check'
# rclpy's own: every node publishes parameter events.
BUILT_IN = {'/parameter_events'}


def build_nodes(free_port):
    """Return {node name: node} of the chain's nodes with their default parameters."""
    from rov_mavlink_bridge.bridge_node import BridgeNode
    from rov_sim.sim_node import SimNode
    from rov_teleop_console.console_node import ConsoleNode
    from rov_teleop_mapping.grasp_feedback_node import GraspFeedbackNode
    from rov_teleop_mapping.mapping_node import MappingNode
    from rov_teleop_perception.gesture_node import GestureNode
    from rov_teleop_perception.landmark_node import LandmarkNode
    from rov_video.video_node import VideoNode
    kwargs = {'namespace': NAMESPACE}
    nobody = free_port('tcp')   # a port no vehicle listens on: the bridge just retries
    makers = [
        lambda: LandmarkNode(**kwargs),
        lambda: GestureNode(**kwargs),
        lambda: MappingNode(**kwargs),
        lambda: BridgeNode(parameter_overrides=[
            Parameter('connection', value=f'tcp:127.0.0.1:{nobody}')], **kwargs),
        lambda: SimNode(parameter_overrides=[
            Parameter('tcp_port', value=free_port('tcp'))], **kwargs),
        lambda: ConsoleNode(parameter_overrides=[Parameter('port', value=0)], **kwargs),
        lambda: GraspFeedbackNode(**kwargs),
        lambda: VideoNode(parameter_overrides=[Parameter('port', value=0)], **kwargs),
    ]
    nodes = {}
    try:
        for make in makers:
            node = make()
            nodes[node.get_name()] = node
    except BaseException:
        for node in nodes.values():
            node.destroy_node()
        raise
    return nodes


def profile_name(qos) -> str:
    """Name a QoS profile after rov_common.qos, or spell it out."""
    from rov_common import qos as profiles
    key = (qos.history, qos.depth, qos.reliability, qos.durability)
    for name in ('SENSOR', 'COMMANDS', 'COMMANDS_SUBSCRIBER', 'LATCHED', 'EVENTS', 'LOG'):
        p = getattr(profiles, name)
        if (p.history, p.depth, p.reliability, p.durability) == key:
            return f'`{name}`'
    reliability = 'reliable' if qos.reliability == ReliabilityPolicy.RELIABLE else \
        'best effort'
    durability = 'transient local' if qos.durability == DurabilityPolicy.TRANSIENT_LOCAL \
        else 'volatile'
    return f'{reliability}, keep last {qos.depth}, {durability}'


def default_name(topic: str, node: str) -> str:
    """Write a resolved name as the node's default: relative, ~/private or /absolute."""
    private = f'{NAMESPACE}/{node}/'
    if topic.startswith(private):
        return '~/' + topic[len(private):]
    if topic.startswith(NAMESPACE + '/'):
        return topic[len(NAMESPACE) + 1:]
    return topic


def type_name(msg_type) -> str:
    module = msg_type.__module__.split('.')[0]
    return f'{module}/{msg_type.__name__}'


def rows_of(nodes) -> list[tuple[str, ...]]:
    rows = set()
    for name, node in nodes.items():
        for direction, endpoints in (('out', node.publishers), ('in', node.subscriptions)):
            for endpoint in endpoints:
                if endpoint.topic_name in BUILT_IN:
                    continue
                rows.add((name, direction, default_name(endpoint.topic_name, name),
                          type_name(endpoint.msg_type), profile_name(endpoint.qos_profile)))
    return sorted(rows)


def documented_rows() -> list[tuple[str, ...]]:
    text = DOC.read_text(encoding='utf-8')
    assert SECTION in text, f'{DOC} has no "{SECTION}" section'
    section = text.split(SECTION, 1)[1].split('\n## ', 1)[0]
    rows = []
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip('|').split('|')]
        if len(cells) != 5 or cells[0] in ('node', '') or set(cells[0]) <= {'-', ' '}:
            continue
        node, direction, topic, kind, qos = cells
        rows.append((node.strip('`'), direction, topic.strip('`'), kind, qos))
    return sorted(rows)


def table(rows) -> str:
    lines = ['| node | direction | topic | type | QoS |', '| --- | --- | --- | --- | --- |']
    lines += [f'| `{n}` | {d} | `{t}` | {k} | {q} |' for n, d, t, k, q in rows]
    return '\n'.join(lines)


def test_the_topic_table_matches_the_nodes(rclpy_init, free_port):
    nodes = build_nodes(free_port)
    try:
        actual = rows_of(nodes)
    finally:
        for node in nodes.values():
            node.destroy_node()
    documented = documented_rows()
    missing = sorted(set(actual) - set(documented))
    stale = sorted(set(documented) - set(actual))
    assert not missing and not stale, (
        f'{DOC.name} disagrees with the nodes.\nnot documented: {missing}\n'
        f'documented, but no node has it: {stale}\nthe nodes give:\n{table(actual)}')


def test_the_section_tables_name_only_topics_of_the_nodes():
    # The per-package tables above the full one explain the topics; every topic they
    # name in their first column is one the full table lists (or a service, or optional).
    documented = {row[2] for row in documented_rows()}
    text = DOC.read_text(encoding='utf-8').split(SECTION, 1)[0]
    named = set()
    for line in text.splitlines():
        if line.startswith('| `'):
            cell = line.split('|')[1].split('(')[0]    # (parameters in brackets)
            named |= set(re.findall(r'`([~/\w]+(?:/[\w]+)*)`', cell))
    unknown = {n for n in named if n not in documented and not re.match(
        r'^(~/(arm|set_mode|recalibrate|debug_image)|[A-Z_]+$)', n)}
    assert not unknown, f'named in a table but created by no node: {sorted(unknown)}'
