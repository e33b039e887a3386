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
(draining the loop's bounded queue into the metrics node's scorer and, through a pipe, into the
publishing process, `pneumatic_servo.nodes.publisher`, that publishes every period's topics in
an interpreter of its own), and the executor (parameters, services, timers). A parameter change
(`ros2 param set /controller controller smc7`) is built in the executor's thread and swapped in
at the next sample. Should the publishing process exit (seen within `WATCH_PERIOD`, or at the
next send), or a send to it stay blocked for `STALL_LIMIT` (it is then killed), the run ends:
the nodes are made safe and the process exits with 1 (a run that is no longer recorded is not
carried on).
"""

from __future__ import annotations

import sys
from typing import Sequence

from rclpy.clock import Clock, ClockType
from rclpy.utilities import remove_ros_args

from pneumatic_servo.loop.recording import Drain, Forwarder, QueueRecorder
from pneumatic_servo.loop.reference import TrajectoryPlayer
from pneumatic_servo.nodes.controller import ControllerNode
from pneumatic_servo.nodes.metrics import MetricsNode
from pneumatic_servo.nodes.publisher import END_TIMEOUT, PublisherProcess
from pneumatic_servo.nodes.runtime import run, SafeNode
from pneumatic_servo.nodes.trajectory import TrajectoryNode
from pneumatic_servo.wire import interface as itf

HARDWARE = ('daq', 'plant')
#: Periods the recording queue holds (2 s at 1 kHz) before the oldest are dropped.
QUEUE_CAPACITY = 2000
#: A send to the publishing process blocked this long means it hangs (s): the queue's 2 s.
STALL_LIMIT = 2.0
#: How often the executor checks the publishing process (s).
WATCH_PERIOD = 0.1


class _Host:
    """Builds the nodes, wires the loop to them, and stops the recording after the loop."""

    def __init__(self, hardware: str, args: Sequence[str]):
        """`args`: the command line; its ROS arguments also go to the publishing process."""
        self.hardware = hardware
        self.publisher = PublisherProcess(args)
        self.drain: Drain | None = None
        self.forwarder: Forwarder | None = None
        self.node: SafeNode | None = None
        self._stopping = False

    def build(self) -> Sequence[SafeNode]:
        self.publisher.start()   # before the nodes: a host that cannot publish never runs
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
        self.node = node
        self.forwarder = Forwarder(
            self.publisher.send, controller.core.controller_at,
            lambda ref: player.in_play(itf.to_nanoseconds(ref.t)),
            lambda exc: self._end_run(f'{type(exc).__name__}: {exc}'))
        log = node.get_logger()
        self.drain = Drain(queue, [metrics.consume, self.forwarder],
                           lambda exc: log.error(f'recording: {type(exc).__name__}: {exc}'))
        self.drain.start()
        node.create_timer(WATCH_PERIOD, self._watch_publisher,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        node.start_loop([self.drain])
        log.info(f'{self.hardware}, trajectory, controller and metrics in one process, the '
                 'control loop in its own thread; the topics are published by another process')
        return [node, trajectory, controller, metrics]

    def _watch_publisher(self) -> None:
        """Executor: end the run if the publishing process exited or hangs."""
        code = self.publisher.exitcode
        blocked = self.forwarder.blocked_for()
        if code is not None:
            self._end_run(f'it exited with code {code}')
        elif blocked > STALL_LIMIT:
            self._end_run(f'it took nothing for {blocked:.1f} s; killed')
            self.publisher.kill()   # the blocked send then fails

    def _end_run(self, why: str) -> None:
        """End the run, the publishing process being gone (runtime.run makes every node safe)."""
        node = self.node
        if self._stopping or node is None or node.done:
            return
        node.get_logger().error(f'the publishing process is gone ({why}): the run is no '
                                'longer recorded; ending it')
        node.exit_code, node.done = 1, True

    def stop_recording(self) -> None:
        """Forward what is still queued, end the recording thread, then the publishing process."""
        self._stopping = True
        drain, forwarder, node = self.drain, self.forwarder, self.node
        if drain is not None:
            drain.stop()
            if drain.alive and forwarder is not None and forwarder.blocked_for() > 0.0:
                self.publisher.kill()   # a send blocked on a hung process: make it fail
                drain.stop()
        if drain is not None and drain.alive:   # still busy: the pipe is not closed under it
            self.publisher.kill()
            complete = False
        else:
            complete = self.publisher.close()
        if node is None:
            return
        log = node.get_logger()
        if not complete:
            log.error(f'the publishing process was killed (not ended within {END_TIMEOUT:g} s, '
                      'or the recording thread still busy): its last periods may not have '
                      'been published')
        if forwarder is not None and forwarder.lost:
            log.error(f'{forwarder.lost} periods were not published (the publishing process '
                      'was gone)')
        if drain is not None and drain.queue.dropped:
            log.error(f'{drain.queue.dropped} periods were dropped from the full recording '
                      'queue (not published, not scored)')


def main(args=None) -> int:
    """Entry point of `ros2 run pneumatic_servo realtime {daq,plant}`."""
    argv = remove_ros_args(list(sys.argv if args is None else args))[1:]
    if len(argv) != 1 or argv[0] not in HARDWARE:
        print(f'usage: realtime {{{",".join(HARDWARE)}}} [--ros-args ...]: got {argv!r}',
              file=sys.stderr)
        return 2
    host = _Host(argv[0], sys.argv if args is None else args)
    return run(host.build, args, after_safe=host.stop_recording)
