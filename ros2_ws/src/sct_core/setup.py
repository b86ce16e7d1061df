"""ament_python package sct_core: the SCT engine library and the sct_engine node."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'sct_core'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml')),
    ],
    package_data={PACKAGE: ['config/*.yaml']},
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='RL-SCT maintainers',
    maintainer_email='maintainers@rl-sct.org',
    description='Shared Control Template engine library and node.',
    license='BSD-3-Clause',
    entry_points={
        'console_scripts': [
            'sct_engine = sct_core.engine_node:main',
        ],
    },
)
