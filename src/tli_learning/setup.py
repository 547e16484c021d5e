from glob import glob

from setuptools import find_packages, setup

package_name = 'tli_learning'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/tli_learning']),
        ('share/tli_learning', ['package.xml']),
        ('share/tli_learning/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='TLI developers',
    maintainer_email='dev@tli-robotics.org',
    description='Learning node: ConstructData and Learn with scikit-learn; recognition service.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'learning_node = tli_learning.learning_node:main',
            'recognition_node = tli_learning.recognition_node:main',
        ],
    },
)
