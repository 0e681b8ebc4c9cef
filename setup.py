"""ament_python package setup for rollsf_ros."""

from __future__ import annotations

import shutil
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup
from setuptools.command.build_py import build_py


PACKAGE = 'rollsf_ros'
NODES = ('imu_simulator', 'gimbal_simulator', 'sf_corrector', 'sins_integrator', 'recorder',
         'player', 'host_link')
TEST_REQUIRES = ['pytest>=7']
DASK = ['dask[distributed]>=2024.1']



class BuildWithConfig(build_py):
    """Also copy config/*.yaml into the built package as `rollsf_ros/data/`.

    The configurations live once, in config/ (where colcon installs them into
    share/rollsf_ros/config and `ros2 run` users look for them); a wheel has no share/
    that the package can find, so it carries a copy as package data, the embedded default
    `rollsf run` falls back to (rollsf_ros.run_config.default_config_path).
    """

    def run(self) -> None:
        super().run()
        if self.dry_run:
            return
        data = Path(self.build_lib) / PACKAGE / 'data'
        data.mkdir(parents=True, exist_ok=True)
        for path in sorted(glob('config/*.yaml')):
            shutil.copyfile(path, data / Path(path).name)


setup(
    name=PACKAGE,
    cmdclass={'build_py': BuildWithConfig},
    version='0.1.0',
    packages=find_packages(include=['rollsf_ros', 'rollsf_ros.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', glob('config/*.yaml')),
        (f'share/{PACKAGE}/launch', glob('launch/*.py')),
    ],
    package_data={PACKAGE: ['py.typed']},
    python_requires='>=3.10',
    install_requires=[
        'setuptools',
        'numpy>=1.26',
        'scipy>=1.11',
        'numba>=0.59',
        'matplotlib>=3.7',
        'PyYAML>=6',
        'rosbags>=0.11.9',
        'mcap>=1.1',
        'mcap-ros2-support>=0.5',
    ],
    extras_require={
        # The PyPI route to rclpy and the message packages; on a ROS 2 Jazzy install these
        # come from the distribution (package.xml) instead.
        'ros': ['ros-jazzy-rclpy[fastrtps]>=7.1', 'ros-jazzy-common-interfaces>=5.3'],
        # `rollsf montecarlo --dask / --scheduler`: the same flights on Dask distributed.
        'dask': DASK,
        # colcon from PyPI for the colcon build test; Dask for the local-cluster test.
        'test': [*TEST_REQUIRES, *DASK, 'colcon-common-extensions>=0.3', 'colcon-bash>=0.5',
                 'ros-jazzy-ament-package>=0.16', 'ruff>=0.6', 'mypy>=1.10'],
    },
    zip_safe=True,
    maintainer='rollsf_ros developers',
    maintainer_email='rollsf@example.com',
    description='In-flight roll-gyro scale-factor correction from a roll-isolated gimbal.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'rollsf = rollsf_ros.cli:main',
            *(f'{node} = {PACKAGE}.nodes.{node}:main' for node in NODES),
        ],
    },
)
