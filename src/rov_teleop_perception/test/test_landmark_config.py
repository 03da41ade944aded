# SPDX-License-Identifier: Apache-2.0
"""config/landmark.yaml and launch/perception.launch.xml match what the node declares."""
from pathlib import Path
import xml.etree.ElementTree as ET

from ament_index_python.packages import get_package_share_directory
import pytest
from rclpy.parameter import Parameter
from rov_teleop_perception.landmark_node import LandmarkNode
import yaml

pytestmark = pytest.mark.unit

SHARE = Path(get_package_share_directory('rov_teleop_perception'))


@pytest.mark.node
def test_yaml_lists_every_parameter_with_its_default(rclpy_init):
    params = yaml.safe_load((SHARE / 'config' / 'landmark.yaml').read_text())
    values = params['landmark_node']['ros__parameters']
    node = LandmarkNode(parameter_overrides=[Parameter(k, value=v) for k, v in values.items()])
    try:
        declared = set(node.list_parameters([], 0).names) - {'use_sim_time',
                                                             'start_type_description_service'}
        assert set(values) == declared
        fresh = LandmarkNode()
        try:
            for name, value in values.items():
                assert fresh.get_parameter(name).value == value, name
                assert fresh.describe_parameter(name).description, name
        finally:
            fresh.destroy_node()
    finally:
        node.destroy_node()


def test_launch_file_names_installed_executables_and_files():
    root = ET.parse(SHARE / 'launch' / 'perception.launch.xml').getroot()
    assert root.tag == 'launch'
    prefix = SHARE.parent.parent / 'lib' / 'rov_teleop_perception'
    nodes = root.findall('node')
    assert {n.get('exec') for n in nodes} == {'landmark_node', 'gesture_node'}
    for node in nodes:
        assert (prefix / node.get('exec')).is_file()
    defaults = {a.get('name'): a.get('default') for a in root.findall('arg')}
    for key in ('landmark_params', 'gesture_params'):
        name = Path(defaults[key].split(')', 1)[1].lstrip('/'))
        assert (SHARE / name).is_file(), name
    landmark = next(n for n in nodes if n.get('exec') == 'landmark_node')
    names = {p.get('name') for p in landmark.findall('param') if p.get('name')}
    assert names == {'source', 'mirror', 'publish_debug_image'}
