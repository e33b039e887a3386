# Copyright 2026 pneumatic_servo maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""Packaging for colcon (ament_python) and for plain pip installs."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'pneumatic_servo'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/config/studies', glob('config/studies/*.yaml')),
        ('share/' + package_name + '/config/tuned', glob('config/tuned/*.yaml')),
        ('share/' + package_name + '/config/views', glob('config/views/*')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    python_requires='>=3.10',
    install_requires=[
        'setuptools',
        # numba 0.59 is the oldest release that imports with numpy 1.22-1.26 on Python
        # 3.10-3.12 (0.58.0 accepts numpy 1.21 in its metadata but refuses it at import)
        'numpy>=1.22',
        'scipy>=1.8',
        'pyyaml>=5.4',
        'rosbags>=0.11,<0.12',
        'matplotlib>=3.5',
        'numba>=0.59',
        # the progress bars of study, tune, compare and long simulate runs (tqdm's delay)
        'tqdm>=4.60',
    ],
    extras_require={
        # pytest-timeout: a test that hangs (a wedged child process, a lost message) fails
        # with its traceback after `timeout` in setup.cfg instead of eating CI's whole budget;
        # the linters mirror ament_flake8 (with its plugins) and ament_pep257, for CI without ROS
        'test': ['pytest>=7', 'pytest-timeout>=2.1', 'hypothesis>=6', 'catkin_pkg>=0.5',
                 'flake8>=5', 'flake8-builtins', 'flake8-comprehensions', 'flake8-docstrings',
                 'flake8-import-order', 'flake8-quotes',
                 # as ament_pep257 on Jazzy (6.2.3); 6.3 exempts properties from D401
                 'pydocstyle>=6.1,<6.3',
                 # an independent reader of the mcap bags (not rosbags), for their test
                 'mcap>=1.1', 'mcap-ros2-support>=0.5',
                 # the studies extra, so that CI runs the study and tuning tests
                 'dask[distributed]>=2024.1', 'optuna>=3.6', 'cmaes>=0.10'],
        # studies, Monte Carlo and tuning on a workstation or a cluster; the rig PC needs none
        'studies': ['dask[distributed]>=2024.1', 'optuna>=3.6', 'cmaes>=0.10'],
        'nomad': ['PyNomadBBO>=4.4'],
        'nidaqmx': ['nidaqmx>=0.9'],
    },
    zip_safe=True,
    maintainer='pneumatic_servo maintainers',
    maintainer_email='maintainers@users.noreply.pneumaticservo.example',
    description='Position control of on/off-valve pneumatic cylinders: SMC and DVMPC.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'pneumatic-servo = pneumatic_servo.experiment.cli:main',
            'controller = pneumatic_servo.ros_entry:controller',
            'plant = pneumatic_servo.ros_entry:plant',
            'trajectory = pneumatic_servo.ros_entry:trajectory',
            'metrics = pneumatic_servo.ros_entry:metrics',
            'daq = pneumatic_servo.ros_entry:daq',
            'realtime = pneumatic_servo.ros_entry:realtime',
            'evaluate = pneumatic_servo.experiment.cli:evaluate_main',
        ],
    },
)
