"""ament_python package sct_learner: SAC learner, operator, experiments and bags."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'sct_learner'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/launch', glob('launch/*.launch.py')),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='RL-SCT maintainers',
    maintainer_email='maintainers@rl-sct.org',
    description='SAC learner over the RL-SCT graph, operator UI, experiments and bags.',
    license='BSD-3-Clause',
    entry_points={
        'console_scripts': [
            'train = sct_learner.train_node:main',
            'bringup = sct_learner.bringup:main',
            'experiment = sct_learner.experiment:main',
            'record = sct_learner.bags.record_node:main',
            'replay = sct_learner.bags.replay_node:main',
            'analyze = sct_learner.bags.analyze:console_main',
            'operator = sct_learner.operator_node:main',
            'teleop = sct_learner.teleop_node:main',
            'scripted_person = sct_learner.scripted_person_node:main',
            'render = sct_learner.render_run:main',
        ],
    },
)
