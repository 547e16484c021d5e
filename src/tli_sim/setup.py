from glob import glob

from setuptools import find_packages, setup

package_name = 'tli_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/tli_sim']),
        ('share/tli_sim', ['package.xml']),
        ('share/tli_sim/config', glob('config/*.yaml')),
        ('share/tli_sim/scenarios', glob('scenarios/*.yaml')),
        ('share/tli_sim/devices', glob('devices/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='TLI developers',
    maintainer_email='dev@tli-robotics.org',
    description=(
        'pybullet-backed simulated robot world for TLI: table, scale, arm, camera, '
        'scenario objects; a device world (washing machine) for action routines.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sim_node = tli_sim.sim_node:main',
            'device_sim_node = tli_sim.device_sim_node:main',
        ],
    },
)
