# SPDX-License-Identifier: Apache-2.0
from setuptools import find_packages, setup

package_name = 'rov_bag_tools'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='ROV Teleop Team',
    maintainer_email='rov-teleop@example.com',
    description='Record, play and inspect rosbag2 bags without rosbag2, for any ROS 2 stack.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'bag_record = rov_bag_tools.bag_record:main',
            'bag_play = rov_bag_tools.bag_play:main',
            'bag_info = rov_bag_tools.bag_info:main',
        ],
    },
)
