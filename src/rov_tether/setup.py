# SPDX-License-Identifier: Apache-2.0
from glob import glob

from setuptools import find_packages, setup

package_name = 'rov_tether'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/profiles', glob('profiles/*.yaml')),
        ('share/' + package_name + '/config', glob('config/*.xml')),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='ROV Teleop Team',
    maintainer_email='rov-teleop@example.com',
    description=('A userspace tether impairment relay for UDP and TCP (delay, jitter, random '
                 'and bursty loss, duplication, reordering, a bandwidth cap, outages) and '
                 'two-host test rigs in network namespaces.'),
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'tether_relay = rov_tether.cli:main',
        ],
    },
)
