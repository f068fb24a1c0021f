"""sled_ros: an ament_python package that also installs with plain pip.

Both routes give the layout `ros2 run` uses: the ament index marker, share/sled_ros/
{package.xml, config, launch} and the node executables in lib/sled_ros/. The executables
are small shell scripts installed as data files (pip would put console scripts in bin/),
each starting its node with the Python of the installation.

An install by `setup.py install` (colcon's route) ends by building the kernels ahead of
time into the installed package (sled_ros.warmup), where numba is importable, so that a
node's first start does not compile for a minute; pip's route builds a wheel instead, and
scripts/bootstrap builds it after. SLED_ROS_AOT_BUILD=0 skips it (`ros2 run sled_ros warmup`
builds it later).
"""

import os
import subprocess
import sys
from glob import glob

from setuptools import find_packages, setup
from setuptools.command.install import install

PACKAGE = 'sled_ros'
NODES = ['simulator', 'params', 'analyzer', 'recorder', 'foxglove', 'bringup', 'player', 'warmup']


class InstallAndBuild(install):
    """install, then the ahead-of-time build of the kernels (integrator, SRS) into the installed package."""

    def run(self):
        super().run()
        if os.environ.get('SLED_ROS_AOT_BUILD', '1') == '0' or self.root:  # a staged install (a wheel)
            return
        code = ('import sys; sys.path.insert(0, sys.argv[1]); import numba; '
                'from sled_ros.warmup import main; main()')
        try:
            subprocess.run([sys.executable, '-c', code, self.install_lib], check=True, timeout=900)
        except (OSError, subprocess.SubprocessError) as exc:  # numba missing: the first start compiles
            print(f'sled_ros: the integrator is not built ahead of time ({exc}); '
                  '`ros2 run sled_ros warmup` builds it', file=sys.stderr)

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
    extras_require={'test': ['pytest']},  # so that `colcon test` runs the suite with pytest
    tests_require=['pytest'],
    zip_safe=False,
    cmdclass={'install': InstallAndBuild},
    entry_points={'console_scripts': ['sled = sled_ros.cli:main'],
                  'pytest11': ['sled_ros = sled_ros.testing.plugin']},  # docs/testing.md
)
