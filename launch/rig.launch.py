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
The rig's graph: daq, trajectory, controller, metrics (and optionally a bag), in real time.

    ros2 launch pneumatic_servo rig.launch.py rig:=rig_ni_pcie6365 controller:=smci3

The cylinder is the rig config's. Arguments override `params_file` (default
config/rig_params.yaml). If any node exits the launch shuts down; the daq node writes the rig
config's safe state before it goes, and its watchdog does the same when commands stop.
"""

from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction, Shutdown
from launch_ros.actions import Node

from pneumatic_servo.graph.launch_support import bag_topics, override_file, parse_bool

ARGS = (
    ('rig', 'rig_sim', 'rig config: rig_sim (simulated DAQ), rig_ni_pcie6365, or a path'),
    ('controller', 'smc3', 'smc3, smc7, smci3, smci7, dvmpc (switchable at runtime), or an '
                           'experiment: excite_random, excite_push, excite_endstop'),
    ('zoh_ms', '0', 'zero-order hold of the controller in ms, 0 = none'),
    ('trajectory', 'multistep', 'multistep, sine, square, multisine or scurve'),
    ('bag', '', 'record the interface topics to this new bag directory; empty = no bag'),
    ('end_with_trajectory', 'false', 'shut the launch down when the trajectory has ended'),
    ('params_file', '', 'ROS 2 params file; empty = config/rig_params.yaml of this package'),
)


def _graph(context):
    from pneumatic_servo.hardware.config import load_rig
    from pneumatic_servo.resources import config_path
    c = context.launch_configurations
    params_file = c['params_file'] or str(config_path('rig_params'))
    rig = load_rig(c['rig'])
    end = parse_bool(c['end_with_trajectory'])
    bag = c['bag'].strip()
    if bag and Path(bag).exists():
        raise RuntimeError(f'bag {bag} exists; choose a new path (nothing was started)')
    common = {'cylinder': rig.cylinder_ref, 'trajectory': c['trajectory']}

    def node(executable, overrides):
        return Node(package='pneumatic_servo', executable=executable, name=executable,
                    output='screen', emulate_tty=True,
                    parameters=[params_file,
                                override_file(executable, {**common, **overrides})],
                    on_exit=Shutdown(reason=f'{executable} exited'))

    actions = [
        node('daq', {'rig': c['rig']}),
        node('trajectory', {'exit_on_end': end}),
        node('controller', {'controller': c['controller'], 'zoh_ms': int(c['zoh_ms'])}),
        node('metrics', {}),
    ]
    if bag:
        actions.append(ExecuteProcess(
            cmd=['ros2', 'bag', 'record', '-o', bag, '-s', 'sqlite3',
                 *bag_topics(simulated=False)],
            output='screen', name='bag_record'))
    return actions


def generate_launch_description():
    """Declare the arguments; the nodes are built once they are known."""
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, default, text in ARGS]
        + [OpaqueFunction(function=_graph)])
