# SPDX-License-Identifier: Apache-2.0
from setuptools import find_packages, setup

package_name = 'rov_gesture_training'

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
    description=('Training and evaluation of the hand-gesture classifier (torch); the nodes '
                 'run its exported weights with numpy.'),
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'train_gesture = rov_gesture_training.train:main',
            'evaluate_gesture = rov_gesture_training.evaluate:main',
        ],
    },
)
