"""sled_ros: an ament_python package that also installs with plain pip.

Both routes give the layout `ros2 run` uses: the ament index marker, share/sled_ros/
{package.xml, config, launch} and the node executables in lib/sled_ros/. The executables
are small shell scripts installed as data files (pip would put console scripts in bin/),
each starting its node with the Python of the installation.
"""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'sled_ros'
NODES = ['simulator', 'params', 'analyzer', 'recorder', 'foxglove', 'bringup', 'player']

setup(
    name=PACKAGE,
    version='0.4.0',
    description='Rocket-sled telemetry emulation for ROS 2',
    license='Apache-2.0',
    packages=find_packages(include=[PACKAGE, f'{PACKAGE}.*']),
    package_data={PACKAGE: ['dds/*.xml']},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', sorted(glob('config/*.yaml')) + ['config/foxglove_layout.json']),
        (f'share/{PACKAGE}/launch', sorted(glob('launch/*.py'))),
        (f'lib/{PACKAGE}', [f'scripts/nodes/{name}' for name in NODES]),
    ],
    install_requires=['setuptools'],  # the pinned dependencies are in requirements.txt
    zip_safe=False,
    entry_points={'console_scripts': ['sled = sled_ros.cli:main'],
                  'pytest11': ['sled_ros = sled_ros.testing.plugin']},  # docs/testing.md
)
