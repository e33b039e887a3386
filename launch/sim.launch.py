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
The simulated graph: plant, trajectory, controller, metrics (and optionally a bag).

    ros2 launch pneumatic_servo sim.launch.py controller:=smc7 zoh_ms:=5 bag:=/tmp/run1 \
        end_with_trajectory:=true

Arguments override `params_file` (default config/sim_params.yaml). `bag` records every topic
of the interface with `ros2 bag record` (sqlite3, readable by `pneumatic-servo evaluate`). With
`end_with_trajectory:=true` the trajectory node exits after the run and the launch shuts down;
any node that exits (an error included) shuts the launch down, so the plant never runs without
its controller.
"""

from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction, Shutdown
from launch_ros.actions import Node

from pneumatic_servo.graph.launch_support import bag_topics, override_file, parse_bool

ARGS = (
    ('cylinder', 'hfc', 'cylinder preset (hfc or lfc) or the path of a cylinder file'),
    ('controller', 'smc3', 'smc3, smc7, smci3, smci7 or dvmpc (switchable at runtime)'),
    ('zoh_ms', '0', 'zero-order hold of the controller in ms, 0 = none'),
    ('mass_kg', '0', "simulated payload mass in kg; 0 = the cylinder file's mass"),
    ('seed', '0', 'seed of the simulated sensor noise'),
    ('trajectory', 'multistep', 'multistep, sine, square, multisine or scurve'),
    ('lockstep', 'true', 'true: the plant owns /clock and waits for each command; '
                         'false: real time at 1 kHz'),
    ('bag', '', 'record the interface topics to this new bag directory; empty = no bag'),
    ('end_with_trajectory', 'false', 'shut the launch down when the trajectory has ended'),
    ('use_sim_time', 'false', 'let the trajectory, controller and metrics nodes follow /clock '
                              '(their logic uses sample stamps only; off saves CPU)'),
    ('params_file', '', 'ROS 2 params file; empty = config/sim_params.yaml of this package'),
)


def _graph(context):
    from pneumatic_servo.resources import config_path
    c = context.launch_configurations
    params_file = c['params_file'] or str(config_path('sim_params'))
    lockstep = parse_bool(c['lockstep'])
    sim_time = parse_bool(c['use_sim_time'])
    end = parse_bool(c['end_with_trajectory'])
    bag = c['bag'].strip()
    if bag and Path(bag).exists():
        raise RuntimeError(f'bag {bag} exists; choose a new path (nothing was started)')
    common = {'cylinder': c['cylinder'], 'trajectory': c['trajectory']}
    consumers = 3 + (1 if bag else 0)   # trajectory, controller, metrics (+ the recorder)

    def node(executable, overrides, use_sim_time):
        return Node(package='pneumatic_servo', executable=executable, name=executable,
                    output='screen', emulate_tty=True,
                    parameters=[params_file, override_file(executable, {
                        **common, **overrides, 'use_sim_time': use_sim_time})],
                    on_exit=Shutdown(reason=f'{executable} exited'))

    actions = [
        node('plant', {'mass_kg': float(c['mass_kg']), 'seed': int(c['seed']),
                       'lockstep': lockstep, 'expected_subscribers': consumers}, False),
        node('trajectory', {'exit_on_end': end}, sim_time),
        node('controller', {'controller': c['controller'], 'zoh_ms': int(c['zoh_ms'])},
             sim_time),
        node('metrics', {}, sim_time),
    ]
    if bag:
        actions.append(ExecuteProcess(
            cmd=['ros2', 'bag', 'record', '-o', bag, '-s', 'sqlite3', *bag_topics(simulated=True)],
            output='screen', name='bag_record'))
    return actions


def generate_launch_description():
    """Declare the arguments; the nodes are built once they are known."""
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, default, text in ARGS]
        + [OpaqueFunction(function=_graph)])
