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
The `realtime` executable: the rig's (or real-time simulation's) nodes in one process.

    ros2 run pneumatic_servo realtime daq   --ros-args --params-file config/rig_params.yaml
    ros2 run pneumatic_servo realtime plant --ros-args --params-file config/sim_params.yaml

One process hosts four separate nodes with their own names, parameters and services
(`daq` or `plant`, `trajectory`, `controller`, `metrics`), as rclcpp composes nodes, and three
threads: the control loop (the hardware node's `ControlLoop`: read -> the trajectory node's
player -> the controller node's core -> write, never leaving the thread), the recording thread
(draining the loop's bounded queue into every topic and the metrics node's scorer), and the
executor (parameters, services, timers). A parameter change (`ros2 param set /controller
controller smc7`) is built in the executor's thread and swapped in at the next sample.
"""

from __future__ import annotations

import sys
from typing import Sequence

from rclpy.utilities import remove_ros_args

from pneumatic_servo.loop.recording import Drain, QueueRecorder
from pneumatic_servo.loop.reference import TrajectoryPlayer
from pneumatic_servo.nodes.controller import ControllerNode
from pneumatic_servo.nodes.metrics import MetricsNode
from pneumatic_servo.nodes.runtime import run, SafeNode
from pneumatic_servo.nodes.trajectory import TrajectoryNode

HARDWARE = ('daq', 'plant')
#: Periods the recording queue holds (2 s at 1 kHz) before the oldest are dropped.
QUEUE_CAPACITY = 2000


class _Host:
    """Builds the nodes, wires the loop to them, and stops the recording after the loop."""

    def __init__(self, hardware: str):
        self.hardware = hardware
        self.drain: Drain | None = None

    def build(self) -> Sequence[SafeNode]:
        controller = ControllerNode(hosted=True)
        player = TrajectoryPlayer(controller.cylinder.dt)
        trajectory = TrajectoryNode(player=player)
        metrics = MetricsNode(hosted=True)
        queue = QueueRecorder(QUEUE_CAPACITY)
        hosted = {'controller': controller.core, 'player': player, 'recorders': [queue]}
        if self.hardware == 'daq':
            from pneumatic_servo.nodes.daq import DaqNode
            node = DaqNode(hosted=hosted)
        else:
            from pneumatic_servo.nodes.plant import PlantNode
            node = PlantNode(hosted=hosted)
        consumers = [node.publish_period, trajectory.publish_period, controller.publish_period,
                     metrics.consume]
        self.drain = Drain(queue, consumers, lambda exc: node.get_logger().error(
            f'recording: {type(exc).__name__}: {exc}'))
        self.drain.start()
        node.start_loop([self.drain])
        node.get_logger().info(f'{self.hardware}, trajectory, controller and metrics in one '
                               'process; the control loop runs in its own thread')
        return [node, trajectory, controller, metrics]

    def stop_recording(self) -> None:
        """Publish what is still queued, then end the recording thread (the loop has stopped)."""
        if self.drain is not None:
            self.drain.stop()


def main(args=None) -> int:
    """Entry point of `ros2 run pneumatic_servo realtime {daq,plant}`."""
    argv = remove_ros_args(list(sys.argv if args is None else args))[1:]
    if len(argv) != 1 or argv[0] not in HARDWARE:
        print(f'usage: realtime {{{",".join(HARDWARE)}}} [--ros-args ...]: got {argv!r}',
              file=sys.stderr)
        return 2
    host = _Host(argv[0])
    return run(host.build, args, after_safe=host.stop_recording)
