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
The simulated graph: plant, trajectory, controller and metrics (and optionally a bag).

    ros2 launch pneumatic_servo sim.launch.py controller:=smc7 zoh_ms:=5 bag:=/tmp/run1 \
        end_with_trajectory:=true

Lockstep (the params file's default): one process per node, the plant owning /clock and
waiting for each command, so the run equals the headless runner's. `lockstep:=false`: real time
at 1 kHz with the four nodes in one ROS host process (the `realtime` executable), the plant,
player, controller and control loop in a real-time process of their own (no rclpy there);
`distributed:=true` with it starts one process per node instead.

`autostart:=false` leaves the plant node unconfigured for `ros2 lifecycle set /plant configure`
and `activate`. Each argument left empty keeps the params file's value (default
config/sim_params.yaml). `bag` records every topic of the interface with `ros2 bag record`
(sqlite3, readable by `pneumatic-servo evaluate`). With `end_with_trajectory:=true` the
trajectory node exits after the run and the launch shuts down; any process that exits (an error
included) shuts the launch down, so the plant never runs without its controller.
"""

from pathlib import Path

from pneumatic_servo.graph.launch_support import (
    given,
    graph_actions,
    launch_description,
    param_value,
    parse_bool,
)

ARGS = (
    ('cylinder', 'cylinder preset (hfc or lfc) or the path of a cylinder file'),
    ('controller', 'smc3, smc7, smci3, smci7 or dvmpc (switchable at runtime)'),
    ('zoh_ms', 'zero-order hold of the controller in ms, 0 = none'),
    ('mass_kg', "simulated payload mass in kg; 0 = the cylinder file's mass"),
    ('seed', 'seed of the simulated sensor noise'),
    ('trajectory', 'multistep, sine, square, multisine or scurve'),
    ('trajectory_params', "the trajectory's parameters as a YAML mapping (SI units)"),
    ('lockstep', 'true: the plant owns /clock and waits for each command; '
                 'false: real time at 1 kHz'),
    ('distributed', 'real time only: true = one process per node (default false: the host '
                    'and the real-time process)'),
    ('bag', 'record the interface topics to this new bag directory; empty = no bag'),
    ('end_with_trajectory', 'true: shut the launch down when the trajectory has ended'),
    ('use_sim_time', 'true: the trajectory, controller and metrics nodes follow /clock '
                     '(their logic uses sample stamps only; off saves CPU)'),
    ('autostart', 'true (default): the plant node configures and activates itself; false: it '
                  'waits unconfigured for `ros2 lifecycle set /plant configure`'),
    ('params_file', 'ROS 2 params file; empty = config/sim_params.yaml of this package'),
)


def _graph(context):
    from pneumatic_servo.resources import config_path
    c = context.launch_configurations
    params_file = c['params_file'] or str(config_path('sim_params'))
    args = given(c, {'cylinder': str, 'controller': str, 'zoh_ms': int, 'mass_kg': float,
                     'seed': int, 'trajectory': str, 'trajectory_params': str,
                     'lockstep': parse_bool, 'distributed': parse_bool,
                     'end_with_trajectory': parse_bool, 'use_sim_time': parse_bool,
                     'autostart': parse_bool})
    lockstep = args.get('lockstep', param_value(params_file, 'plant', 'lockstep', True))
    bag = c['bag'].strip()
    if bag and Path(bag).exists():
        raise RuntimeError(f'bag {bag} exists; choose a new path (nothing was started)')
    common = {k: args[k] for k in ('cylinder', 'trajectory', 'trajectory_params') if k in args}
    sim_time = {'use_sim_time': args['use_sim_time']} if 'use_sim_time' in args else {}
    plant = {**common, 'lockstep': lockstep,
             **{k: args[k] for k in ('mass_kg', 'seed', 'autostart') if k in args}}
    distributed = lockstep or args.get('distributed', False)
    if not distributed:   # hosted: only a recorder subscribes to the samples
        plant['expected_subscribers'] = 1 if bag else 0
    elif bag:   # the recorder is one more subscriber of the samples to wait for
        plant['expected_subscribers'] = 1 + param_value(params_file, 'plant',
                                                        'expected_subscribers', 3)
    overrides = {
        'plant': plant,
        'trajectory': {**common, **sim_time, **({'exit_on_end': args['end_with_trajectory']}
                                                if 'end_with_trajectory' in args else {})},
        'controller': {**common, **sim_time,
                       **{k: args[k] for k in ('controller', 'zoh_ms') if k in args}},
        'metrics': dict(sim_time),
    }
    return graph_actions('plant', distributed, params_file, overrides, bag)


def generate_launch_description():
    """Declare the arguments (empty = the params file's value); build the graph once known."""
    return launch_description(ARGS, _graph)
