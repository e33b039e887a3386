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
The `trajectory` node: answers each sample with the reference at its time.

Subscribes to `sample`, publishes `reference` stamped like the sample, and its state (waiting,
running, ended, with the steps) on /diagnostics for the metrics node. Parameters `trajectory`
and `trajectory_params` can be changed at runtime; the change is validated at once and played
from the next (re)start: the service `~/restart` (std_srvs/Trigger) starts it at the next
sample. A start waits for a controller (a `valve_command` publisher): a rig samples from the
moment it is up. With `exit_on_end` the node exits once the trajectory has ended, which ends a
launch.
"""

from __future__ import annotations

import time
from typing import Any

from rclpy.clock import Clock, ClockType
from std_srvs.srv import Trigger

from pneumatic_servo.graph.params import (
    build_trajectory,
    build_trajectory_config,
    trajectory_specs,
    TrajectoryConfig,
)
from pneumatic_servo.loop.reference import encode_status, State, TrajectoryPlayer
from pneumatic_servo.model.params import load_cylinder
from pneumatic_servo.nodes.messages import MESSAGES, QOS_DATA, QOS_LATCHED, stamp_ns
from pneumatic_servo.nodes.runtime import parameter_set, run, SafeNode
from pneumatic_servo.wire import interface as itf

#: With exit_on_end: steady-clock seconds between the end and the exit, so that the last
#: messages reach their subscribers before the publishers go.
EXIT_LINGER = 0.5


class TrajectoryNode(SafeNode):
    """Thin shell over `TrajectoryPlayer`."""

    def __init__(self, **kwargs: Any):
        super().__init__('trajectory', **kwargs)
        self.params = parameter_set(self, trajectory_specs(), build_trajectory_config,
                                    self._on_accept)
        cfg: TrajectoryConfig = self.params.config
        self.cfg = cfg
        self.dt = load_cylinder(cfg.run.cylinder).dt
        self.player = TrajectoryPlayer(build_trajectory(cfg.run), self.dt, cfg.auto_start)
        self._staged: TrajectoryConfig | None = None
        self._ended_at: float | None = None
        m = MESSAGES
        self.pub_ref = self.create_publisher(m.DynamicJointState, itf.TOPIC_REFERENCE, QOS_DATA)
        self.pub_status = self.create_publisher(m.DiagnosticArray, itf.TOPIC_DIAGNOSTICS,
                                                QOS_LATCHED)
        self.create_subscription(m.DynamicJointState, itf.TOPIC_SAMPLE, self._on_sample,
                                 QOS_DATA)
        self.create_service(Trigger, '~/restart', self._on_restart)
        # steady: under use_sim_time a ROS-clock timer stops with /clock (the plant's end)
        self.create_timer(0.1, self._on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._announce(0.0)
        self.get_logger().info(
            f'{cfg.run.trajectory} for {cfg.run.cylinder}: {self.player.n_samples} samples, '
            f'{"starts with the first sample" if cfg.auto_start else "waiting for ~/restart"}')

    def _on_accept(self, config: TrajectoryConfig) -> None:
        self._staged = config
        self.cfg = config

    def _on_restart(self, _request, response):
        if self._staged is not None:
            self.player.restart(build_trajectory(self._staged.run))
            self._staged = None
        else:
            self.player.restart()
        self._ended_at = None
        response.success = True
        response.message = (f'{self.player.trajectory.name} starts with the next sample '
                            f'({self.player.n_samples} samples)')
        self.get_logger().info(response.message)
        return response

    def _announce(self, t: float) -> None:
        self.pub_status.publish(encode_status(MESSAGES, t, self.player.status()))

    def _on_sample(self, msg) -> None:
        if self.player.state is State.WAITING and \
                self.count_publishers(itf.TOPIC_VALVE_COMMAND) == 0:
            return   # no controller yet (a rig samples from the start): do not start without it
        ns = stamp_ns(msg)
        t = itf.stamp_seconds(msg.header.stamp)
        ref, changed = self.player.answer(ns, t)
        if ref is not None:
            self.pub_ref.publish(itf.encode_reference(MESSAGES, ref))
        if changed:
            self._announce(t)
            state = self.player.state
            self.get_logger().info(f'{self.player.trajectory.name} {state.value} at t = {t:.3f} s')
            if state is State.ENDED and self.cfg.exit_on_end:
                self._ended_at = time.monotonic()

    def _on_tick(self) -> None:
        if self._ended_at is not None and time.monotonic() - self._ended_at >= EXIT_LINGER:
            self.done = True


def main(args=None) -> int:
    """Entry point of `ros2 run pneumatic_servo trajectory`."""
    return run(TrajectoryNode, args)
