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
Helpers shared by launch/sim.launch.py and launch/rig.launch.py (no ROS imports at load).

They turn launch arguments into node parameters, read what the params file says where the
launch itself needs a value (which executables to start), and list the topics a bag records.
A launch argument left empty is not given: the params file's value applies. The two that build
launch actions (`launch_description`, `graph_actions`) import launch when a launch file calls
them, so the rest is tested without ROS.
"""

from __future__ import annotations

import atexit
import os
from pathlib import Path
import tempfile
from typing import Any, Callable, Mapping, Sequence

import yaml

from pneumatic_servo.graph.params_file import read_params_file
from pneumatic_servo.wire import interface as itf
from pneumatic_servo.wire.bag import bag_topic


def override_file(overrides: Mapping[str, Mapping[str, Any]]) -> str:
    """
    Write the given launch arguments as params file entries naming their nodes; return the path.

    rcl applies a node's own entries after the wildcard ones, so a dict given to launch_ros
    (written as `/**`) would lose against the params file's `node:` entry; a later entry with
    the node's name wins. Nodes without overrides get no entry.
    """
    doc = {f'/{node}': {'ros__parameters': dict(values)}
           for node, values in overrides.items() if values}
    return _launch_file('pneumatic_servo_launch_', doc)


def _launch_file(prefix: str, doc: Mapping[str, Any]) -> str:
    """
    Write doc to a temporary YAML file that lives as long as this process; return its path.

    The launch process outlives the nodes that read the file, so it is removed at its exit
    rather than left in the temporary directory by every launch.
    """
    fd, path = tempfile.mkstemp(prefix=prefix, suffix='.yaml')
    atexit.register(_remove, path)
    with open(fd, 'w') as f:
        yaml.safe_dump(dict(doc), f)
    return path


def _remove(path: str) -> None:
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


def given(arguments: Mapping[str, str], names: Mapping[str, Callable[[str], Any]]
          ) -> dict[str, Any]:
    """Return the launch arguments of `names` that are set (non-empty), converted."""
    out = {}
    for name, convert in names.items():
        text = arguments.get(name, '').strip()
        if text:
            try:
                out[name] = convert(text)
            except ValueError as exc:
                raise ValueError(f'launch argument {name}:={text!r}: {exc}') from None
    return out


def processes(hardware: str, distributed: bool) -> list[tuple[str, list[str], str | None]]:
    """
    Return the (executable, arguments, node name) of each process a launch starts.

    Distributed: one process per node, named after it. Otherwise the `realtime` host with its
    four nodes (no name: a remapped name would apply to every node of the process).
    """
    if distributed:
        return [(name, [], name) for name in (hardware, 'trajectory', 'controller', 'metrics')]
    return [('realtime', [hardware], None)]


def param_value(params_file: str | Path, node: str, name: str, default: Any) -> Any:
    """Return what the params file gives node `node` for `name` (default if it is silent)."""
    return read_params_file(params_file, node).get(name, default)


def parse_bool(text: str) -> bool:
    """Return a launch argument's 'true' or 'false' as a bool; anything else is refused."""
    value = text.strip().lower()
    if value not in ('true', 'false'):
        raise ValueError(f'expected true or false, got {text!r}')
    return value == 'true'


#: History depth of the recorder's subscriptions to the 1 kHz topics (1 s): rosbag2 would
#: subscribe with depth 10, and a recorder descheduled for 10 ms then loses samples.
RECORDER_DEPTH = 1000


def recorder_qos_file(simulated: bool) -> str:
    """Write `ros2 bag record --qos-profile-overrides-path` for the 1 kHz topics; its path."""
    recorded = set(bag_topics(simulated))
    doc = {bag_topic(t.name): {'history': 'keep_last', 'depth': RECORDER_DEPTH,
                               'reliability': 'reliable', 'durability': 'volatile'}
           for t in itf.TOPICS if bag_topic(t.name) in recorded
           and t.qos.reliable and not t.qos.transient_local}
    return _launch_file('pneumatic_servo_recorder_qos_', doc)


def record_command(bag: str, simulated: bool) -> list[str]:
    """Return the `ros2 bag record` command line of a launch's `bag:=`."""
    return ['ros2', 'bag', 'record', '-o', bag, '-s', 'sqlite3', '--qos-profile-overrides-path',
            recorder_qos_file(simulated), *bag_topics(simulated)]


def bag_topics(simulated: bool) -> list[str]:
    """Return the topics a launch records: the interface's, without truth and /clock on a rig."""
    rig_only = () if simulated else (itf.TOPIC_TRUTH, itf.TOPIC_CLOCK)
    return [bag_topic(t.name) for t in itf.TOPICS
            if t.name not in rig_only] + [itf.TOPIC_DIAGNOSTICS]


def launch_description(arguments: Sequence[tuple[str, str]],
                       graph: Callable[[Any], list[Any]]) -> Any:
    """Declare the (name, description) arguments, empty by default; build `graph` once known."""
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value='', description=text)
         for name, text in arguments]
        + [OpaqueFunction(function=graph)])


def graph_actions(hardware: str, distributed: bool, params_file: str,
                  overrides: Mapping[str, Mapping[str, Any]], bag: str) -> list[Any]:
    """
    Return the graph's processes (`processes`) with their parameters, and the bag recorder.

    Each node gets the params file, then the launch arguments' `overrides`; any process that
    exits shuts the launch down. `bag` (empty: none) records the interface topics.
    """
    from launch.actions import ExecuteProcess, Shutdown
    from launch_ros.actions import Node
    parameters = [params_file, override_file(overrides)]
    actions = [Node(package='pneumatic_servo', executable=exe, arguments=argv, output='screen',
                    emulate_tty=True, parameters=parameters,
                    on_exit=Shutdown(reason=f'{exe} exited'), **({'name': name} if name else {}))
               for exe, argv, name in processes(hardware, distributed)]
    if bag:
        actions.append(ExecuteProcess(cmd=record_command(bag, simulated=hardware == 'plant'),
                                      output='screen', name='bag_record'))
    return actions
