from glob import glob

from setuptools import find_packages, setup

package_name = 'tli_thinking'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/tli_thinking']),
        ('share/tli_thinking', ['package.xml']),
        ('share/tli_thinking/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='TLI developers',
    maintainer_email='dev@tli-robotics.org',
    description=(
        'Thinking node: Evaluate, IdentifyNeed, PlanEvidence, Verify, UpdateObject; owns O_t.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'thinking_node = tli_thinking.thinking_node:main',
        ],
    },
)
