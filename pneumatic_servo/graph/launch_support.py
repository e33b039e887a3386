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

"""
Helpers shared by launch/sim.launch.py and launch/rig.launch.py (no ROS imports).

They turn launch arguments into node parameters and the list of topics a bag records.
"""

from __future__ import annotations

import tempfile

import yaml

from pneumatic_servo.wire import interface as itf
from pneumatic_servo.wire.bag import bag_topic


def override_file(node: str, values: dict) -> str:
    """
    Write the launch arguments as a params file entry naming the node; return its path.

    rcl applies a node's own entries after the wildcard ones, so a dict given to launch_ros
    (written as `/**`) would lose against the params file's `node:` entry; a later entry with
    the node's name wins.
    """
    fd, path = tempfile.mkstemp(prefix=f'pneumatic_servo_{node}_', suffix='.yaml')
    with open(fd, 'w') as f:
        yaml.safe_dump({f'/{node}': {'ros__parameters': values}}, f)
    return path


def parse_bool(text: str) -> bool:
    """Return a launch argument's 'true' or 'false' as a bool; anything else is refused."""
    value = text.strip().lower()
    if value not in ('true', 'false'):
        raise ValueError(f'expected true or false, got {text!r}')
    return value == 'true'


def bag_topics(simulated: bool) -> list[str]:
    """Return the topics a launch records: the interface's, without truth and /clock on a rig."""
    rig_only = () if simulated else (itf.TOPIC_TRUTH, itf.TOPIC_CLOCK)
    return [bag_topic(t.name) for t in itf.TOPICS
            if t.name not in rig_only] + [itf.TOPIC_DIAGNOSTICS]
