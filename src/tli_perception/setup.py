from glob import glob

from setuptools import find_packages, setup

package_name = 'tli_perception'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/tli_perception']),
        ('share/tli_perception', ['package.xml']),
        ('share/tli_perception/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='TLI developers',
    maintainer_email='dev@tli-robotics.org',
    description=(
        'Perception node: turns camera, depth and scale data into named candidate features.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'perception_node = tli_perception.perception_node:main',
            'display_node = tli_perception.display_node:main',
        ],
    },
)
