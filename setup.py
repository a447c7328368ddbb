import os
from glob import glob

from setuptools import find_packages, setup

package_name = 'hvroc_ros'

setup(
    name=package_name,
    version='0.2.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.xml')),
        (os.path.join('share', package_name, 'launch'), glob('launch/*.launch.py')),
        (os.path.join('share', package_name, 'urdf'), glob('urdf/*.urdf')),
    ],
    install_requires=['setuptools'],
    # The ROS 2 Jazzy wheels on PyPI exist for 3.11 to 3.13; Ubuntu 24.04 ships 3.12.
    python_requires='>=3.11,<3.14',
    zip_safe=True,
    maintainer='hvroc_ros developers',
    maintainer_email='hvroc@example.org',
    description='HVROC haptic study: LQS human model, HVROC synthesis, ROS 2 node graph.',
    license='Apache-2.0',
    classifiers=[
        'Development Status :: 3 - Alpha',
        'Intended Audience :: Science/Research',
        'Operating System :: POSIX :: Linux',
        'Programming Language :: Python :: 3',
        'Programming Language :: Python :: 3 :: Only',
        'Programming Language :: Python :: 3.11',
        'Programming Language :: Python :: 3.12',
        'Programming Language :: Python :: 3.13',
        'Topic :: Scientific/Engineering',
    ],
    entry_points={
        'console_scripts': [
            'hvroc = hvroc_ros.cli:main',
            'mass_damper_sim = hvroc_ros.sim.node:main',
            'hvroc_automation = hvroc_ros.automation.node:main',
            'task_scheduler = hvroc_ros.task.node:main',
            'sim_human = hvroc_ros.human.node:main',
            'recorder = hvroc_ros.recording.node:main',
            'iiwa_sim = hvroc_ros.robot.iiwa_sim_node:main',
            'driver_emulator = hvroc_ros.robot.emulator_node:main',
            'iiwa_admittance_bridge = hvroc_ros.robot.bridge_node:main',
            'hvroc_display = hvroc_ros.display.node:main',
            'hvroc_questionnaire = hvroc_ros.cli:questionnaire_main',
        ],
    },
)
