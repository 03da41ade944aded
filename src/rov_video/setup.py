# SPDX-License-Identifier: Apache-2.0
from glob import glob

from setuptools import find_packages, setup

package_name = 'rov_video'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='ROV Teleop Team',
    maintainer_email='rov-teleop@example.com',
    description=('H.264 in RTP over UDP as a BlueROV2 streams its camera: a low-latency '
                 'sender and a receiving node that publishes the camera topics.'),
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'video_send = rov_video.send_cli:main',
            'video_node = rov_video.video_node:main',
        ],
    },
)
