# SPDX-License-Identifier: Apache-2.0
from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'rov_teleop_bringup'


def session_bags():
    # The repository's bags/ (two levels up) install to share/rov_teleop_bringup/bags/<bag>/
    # so the main job and the regression find the bundled session through the ament index.
    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.relpath(os.path.join(here, '..', '..', 'bags'))
    return [(os.path.join('share', package_name, 'bags', os.path.basename(os.path.dirname(m))),
             sorted(f for f in glob(os.path.join(os.path.dirname(m), '*')) if os.path.isfile(f)))
            for m in sorted(glob(os.path.join(root, '*', 'metadata.yaml')))]


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.xml')),
        *session_bags(),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='ROV Teleop Team',
    maintainer_email='rov-teleop@example.com',
    description=('Bring-up of the ROV teleoperation chain: launch files, the chain runner, the '
                 'main job, session generation and the golden regression.'),
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'session_generate = rov_teleop_bringup.session_generate:main',
            'teleop_demo = rov_teleop_bringup.teleop_demo:main',
            'teleop_composed = rov_teleop_bringup.teleop_composed:main',
            'chain_regress = rov_teleop_bringup.chain_regress:main',
        ],
    },
)
