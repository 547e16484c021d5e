from glob import glob

from setuptools import find_packages, setup

package_name = 'tli_common'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/tli_common']),
        ('share/tli_common', ['package.xml']),
        ('share/tli_common/dds', glob('dds/*.xml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='TLI developers',
    maintainer_email='dev@tli-robotics.org',
    description=package_name + ': see package.xml',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [

        ],
    },
)
