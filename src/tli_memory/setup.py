from glob import glob

from setuptools import find_packages, setup

package_name = 'tli_memory'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/tli_memory']),
        ('share/tli_memory', ['package.xml']),
        ('share/tli_memory/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='TLI developers',
    maintainer_email='dev@tli-robotics.org',
    description=(
        'Memory node: the knowledge K_t (observations, evidence, results, verifications) '
        'and recall.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'memory_node = tli_memory.memory_node:main',
        ],
    },
)
