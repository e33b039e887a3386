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

"""The node executables that pip puts on PATH, run without ROS 2."""

from importlib import metadata
import importlib.util

import pytest

pytestmark = pytest.mark.skipif(importlib.util.find_spec('rclpy') is not None,
                                reason='ROS 2 is sourced: the nodes would start')

NODES = ('controller', 'plant', 'trajectory', 'metrics', 'daq')


def test_every_node_executable_says_it_needs_ros_and_exits_2(capsys):
    scripts = {e.name: e for e in metadata.distribution('pneumatic_servo').entry_points
               if e.group == 'console_scripts'}
    for name in NODES:
        assert scripts[name].load()() == 2
        err = capsys.readouterr().err
        assert err.startswith(f'{name}: needs ROS 2 (rclpy)') and len(err.splitlines()) == 1
