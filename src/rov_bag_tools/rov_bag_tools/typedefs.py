# SPDX-License-Identifier: Apache-2.0
"""Decode what a bag carries, with the definitions the bag itself holds.

rosbags' Jazzy typestore knows every common_interfaces type. Other types are registered
from the bag: MCAP `ros2msg` schemas and sqlite3 `message_definitions` rows (msg text
with its dependencies after `====` / `MSG: pkg/Type` lines). rosbag2 stores a service's
`_Event` type as the text of the .srv (`request --- response`), which the msg parser
rejects; it is turned into the `_Request`, `_Response` and `_Event` messages that
rosidl generates, so that service events decode too.
"""
from __future__ import annotations

from collections.abc import Iterable
import re

from rov_bag_tools.bagtypes import Definition

_SEPARATOR = re.compile(r'^={10,}\s*$', re.MULTILINE)


def _split(text: str, name: str) -> list[tuple[str, str]]:
    """Split a concatenated definition into (type name, own text) parts."""
    parts = _SEPARATOR.split(text)
    out = [(name, parts[0])]
    for part in parts[1:]:
        head, _, body = part.strip('\n').partition('\n')
        if head.startswith('MSG: '):
            out.append((head[5:].strip(), body))
    return out


def _srv_event_types(name: str, text: str) -> dict[str, str]:
    """Return the msg texts of pkg/srv/X_Request, X_Response and X_Event from a .srv text."""
    base = name.removesuffix('_Event').removesuffix('_Request').removesuffix('_Response')
    pieces = re.split(r'^---\s*$', text, maxsplit=1, flags=re.MULTILINE)
    return {
        f'{base}_Request': pieces[0],
        f'{base}_Response': pieces[1] if len(pieces) > 1 else '',
        f'{base}_Event': ('service_msgs/msg/ServiceEventInfo info\n'
                          f'{base}_Request[<=1] request\n{base}_Response[<=1] response\n'),
    }


def _srv_names(value):
    """Undo rosbags' msg-style naming ('pkg/srv/msg/X') for service types ('pkg/srv/X')."""
    if isinstance(value, str):
        return value.replace('/srv/msg/', '/srv/')
    if isinstance(value, tuple):
        return tuple(_srv_names(v) for v in value)
    if isinstance(value, list):
        return [_srv_names(v) for v in value]
    return value


def bag_typestore(definitions: Iterable[Definition]):
    """Return (Jazzy typestore plus the bag's types, {type: why it is not decodable})."""
    from rosbags.typesys import get_types_from_msg, get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    problems: dict[str, str] = {}
    for definition in definitions:
        name = definition.msgtype
        if name in store.fielddefs:
            continue
        if definition.encoding != 'ros2msg':
            problems[name] = ('the bag holds no definition' if not definition.encoding
                              else f'{definition.encoding} definitions are not read')
            continue
        parts = _split(definition.text, name)
        own = parts[0][1]
        if '/srv/' in name and re.search(r'^---\s*$', own, re.MULTILINE):
            texts = _srv_event_types(name, own)
        else:
            texts = {name: own}
        texts.update({dep: body for dep, body in parts[1:] if dep not in store.fielddefs})
        try:
            types = {}
            for typename, body in texts.items():
                typename = typename if typename.count('/') == 2 else \
                    typename.replace('/', '/msg/', 1)
                types.update(get_types_from_msg(body, typename))
            store.register({_srv_names(k): _srv_names(v) for k, v in types.items()})
        except Exception as err:  # noqa: BLE001 - the parser's errors have no common base
            problems[name] = f'its definition does not parse ({str(err).splitlines()[0]})'
    return store, problems
