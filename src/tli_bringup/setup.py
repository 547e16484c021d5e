from glob import glob

from setuptools import find_packages, setup

package_name = 'tli_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/tli_bringup']),
        ('share/tli_bringup', ['package.xml']),
        ('share/tli_bringup/config', glob('config/*.yaml')),
        ('share/tli_bringup/launch', glob('launch/*.launch.py')),
        ('share/tli_bringup/foxglove', glob('foxglove/*.json')),
        ('share/tli_bringup/dds', glob('dds/*.xml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='TLI developers',
    maintainer_email='dev@tli-robotics.org',
    description=(
        'Runs the TLI graph (separate processes or composed), records the bag, demo and '
        'experiments.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'tli_graph = tli_bringup.graph:main',
            'recorder_node = tli_bringup.recorder_node:main',
            'replay = tli_bringup.replay:main',
            'tli_replay = tli_bringup.replay:main',
            'bag = tli_bringup.bag_tool:main',
            'tli_bag = tli_bringup.bag_tool:main',
            'health = tli_bringup.health:main',
            'tli_health = tli_bringup.health:main',
            'tli_demo = tli_bringup.demo:main',
            'tli_experiment = tli_bringup.experiments.runner:main',
            'live_view = tli_bringup.live_view:main',
        ],
    },
)
