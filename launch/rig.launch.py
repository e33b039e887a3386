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
The rig's graph: daq, trajectory, controller and metrics (and optionally a bag).

    ros2 launch pneumatic_servo rig.launch.py rig:=rig_ni_pcie6365 controller:=smci3

By default the four nodes run in one ROS host process (the `realtime` executable), and the rig,
trajectory player, controller and control loop in a real-time process of their own that never
imports rclpy (no sample leaves it before its command is written). `distributed:=true` starts
the nodes as separate processes instead (the controller answering over DDS; the daq's watchdog
stays the last line of defence).

`autostart:=false` leaves the daq node unconfigured, outputs safe, for `ros2 lifecycle set /daq
configure` and `activate` (docs/rig.md). Each argument left empty keeps the params file's value
(default config/rig_params.yaml); the cylinder is the rig config's. If any process exits the
launch shuts down; the daq node writes the rig config's safe state before it goes, and its
watchdog does the same when commands stop.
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
    ('rig', 'rig config: rig_sim (simulated DAQ), rig_ni_pcie6365, or a path'),
    ('controller', 'smc3, smc7, smci3, smci7, dvmpc (switchable at runtime), or an '
                   'experiment: excite_random, excite_push, excite_endstop'),
    ('zoh_ms', 'zero-order hold of the controller in ms, 0 = none'),
    ('trajectory', 'multistep, sine, square, multisine or scurve'),
    ('trajectory_params', "the trajectory's parameters as a YAML mapping (SI units)"),
    ('bag', 'record the interface topics to this new bag directory; empty = no bag'),
    ('end_with_trajectory', 'true: shut the launch down when the trajectory has ended'),
    ('distributed', 'true: one process per node; default false: the ROS host and the real-time '
                    'process of the loop'),
    ('autostart', 'true (default): the daq node configures and activates itself; false: it '
                  'waits unconfigured for `ros2 lifecycle set /daq configure`'),
    ('params_file', 'ROS 2 params file; empty = config/rig_params.yaml of this package'),
)


def _graph(context):
    from pneumatic_servo.hardware.config import load_rig
    from pneumatic_servo.resources import config_path
    c = context.launch_configurations
    params_file = c['params_file'] or str(config_path('rig_params'))
    args = given(c, {'rig': str, 'controller': str, 'zoh_ms': int, 'trajectory': str,
                     'trajectory_params': str, 'end_with_trajectory': parse_bool,
                     'distributed': parse_bool, 'autostart': parse_bool})
    rig = load_rig(args.get('rig') or param_value(params_file, 'daq', 'rig', 'rig_sim'))
    bag = c['bag'].strip()
    if bag and Path(bag).exists():
        raise RuntimeError(f'bag {bag} exists; choose a new path (nothing was started)')
    common = {'cylinder': rig.cylinder_ref}
    common.update({k: args[k] for k in ('trajectory', 'trajectory_params') if k in args})
    distributed = args.get('distributed', False)
    watchers = (3 if distributed else 0) + (1 if bag else 0)   # trajectory, controller, metrics
    overrides = {
        'daq': {'expected_subscribers': watchers,
                **{k: args[k] for k in ('rig', 'autostart') if k in args}},
        'trajectory': {**common, **({'exit_on_end': args['end_with_trajectory']}
                                    if 'end_with_trajectory' in args else {})},
        'controller': {**common, **{k: args[k] for k in ('controller', 'zoh_ms') if k in args}},
        'metrics': {},
    }
    return graph_actions('daq', distributed, params_file, overrides, bag)


def generate_launch_description():
    """Declare the arguments (empty = the params file's value); build the graph once known."""
    return launch_description(ARGS, _graph)
