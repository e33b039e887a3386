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
The `trajectory` node: the source of references, off the per-sample path.

It owns the `TrajectoryPlayer` that the loop samples: hosted (`realtime` executable) the
hardware node's loop thread calls it directly; distributed, every controller keeps a copy fed
by this node's `trajectory` topic (latched: kind, parameters, play number, start stamp, steps),
and this node watches the samples (newest only) to know the time. Hosted, the host's
publishing process publishes the `reference` of every period of a play.

Parameters `trajectory` and `trajectory_params` can be changed at runtime; the change is
validated at once and played from the next (re)start: the service `~/restart`
(std_srvs/Trigger) schedules a play `start_lead_ms` after the newest sample. With `auto_start`
the first play starts with the first sample, or, when samples are already flowing (a rig),
`start_lead_ms` after a controller appears. With `exit_on_end` the node exits once the
trajectory has ended, which ends a launch.
"""

from __future__ import annotations

import time
from typing import Any, Optional

from rclpy.clock import Clock, ClockType
from std_srvs.srv import Trigger

from pneumatic_servo.graph.node_params import (
    build_trajectory,
    build_trajectory_config,
    format_trajectory_params,
    trajectory_specs,
    TrajectoryConfig,
)
from pneumatic_servo.loop.reference import State, TrajectoryPlayer
from pneumatic_servo.model.params import load_cylinder
from pneumatic_servo.nodes.messages import MESSAGES, QOS_LATCHED, QOS_LATEST, stamp_ns
from pneumatic_servo.nodes.runtime import parameter_set, run, SafeNode
from pneumatic_servo.wire import interface as itf

#: Seconds the node stays up after the end with exit_on_end (the last messages go out).
EXIT_LINGER = 0.5
#: Period of the status check (s): a state change is announced within it.
WATCH_PERIOD = 0.02


class TrajectoryNode(SafeNode):
    """Thin shell over `TrajectoryPlayer`; `player` given = hosted with the loop."""

    def __init__(self, player: Optional[TrajectoryPlayer] = None, **kwargs: Any):
        super().__init__('trajectory', **kwargs)
        self.params = parameter_set(self, trajectory_specs(), build_trajectory_config,
                                    self._on_accept)
        cfg: TrajectoryConfig = self.params.config
        self.cfg = cfg
        self.hosted = player is not None
        self.dt = load_cylinder(cfg.run.cylinder).dt
        self.player = player if player is not None else TrajectoryPlayer(self.dt)
        self._staged: Optional[TrajectoryConfig] = None
        self._pending_start = cfg.auto_start
        self._announced: Optional[tuple[State, int]] = None
        self._ended_at: Optional[float] = None
        m = MESSAGES
        self.pub_status = self.create_publisher(m.DiagnosticArray, itf.TOPIC_TRAJECTORY,
                                                QOS_LATCHED)
        if self.hosted:
            self._start(0)
        else:
            self.create_subscription(m.DynamicJointState, itf.TOPIC_SAMPLE, self._on_sample,
                                     QOS_LATEST)
        self.create_service(Trigger, '~/restart', self._on_restart)
        # steady: under use_sim_time a ROS-clock timer stops with /clock (the plant's end)
        self.create_timer(WATCH_PERIOD, self._on_tick,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._announce()
        self.get_logger().info(
            f'{cfg.run.trajectory} for {cfg.run.cylinder}, '
            f'{"starts with the first sample" if cfg.auto_start else "waiting for ~/restart"}'
            f'{" (hosted)" if self.hosted else ""}')

    def _on_accept(self, config: TrajectoryConfig) -> None:
        self._staged = config
        self.cfg = config

    def _start(self, start_ns: int) -> None:
        """Schedule a play of the staged (or current) trajectory from the sample start_ns."""
        cfg = self._staged if self._staged is not None else self.cfg
        self._staged = None
        self._pending_start = False
        self._ended_at = None
        self.player.schedule(build_trajectory(cfg.run), start_ns,
                             format_trajectory_params(cfg.run.trajectory_params))
        self._announce()
        self.get_logger().info(f'{cfg.run.trajectory} (play {self.player.generation}) from '
                               f't = {start_ns * 1e-9:.3f} s, {self.player.n_samples} samples')

    def _next_start(self) -> int:
        last = self.player.last_stamp
        return 0 if last < 0 else last + self.cfg.start_lead_ms * 1_000_000

    def _on_restart(self, _request, response):
        self._start(self._next_start())
        response.success = True
        response.message = (f'{self.player.trajectory.name} plays from t = '
                            f'{self.player.status().start_ns * 1e-9:.3f} s '
                            f'({self.player.n_samples} samples)')
        return response

    def _announce(self) -> None:
        status = self.player.status()
        self._announced = (status.state, status.generation)
        self.pub_status.publish(itf.encode_trajectory(MESSAGES, time.time(), status))

    def _on_sample(self, msg) -> None:
        self.player.answer(stamp_ns(msg), 0.0)

    def _on_tick(self) -> None:
        if self._pending_start and self.count_publishers(itf.TOPIC_VALVE_COMMAND) > 0:
            self._start(self._next_start())   # distributed: once a controller is there
        status = self.player.status()
        if (status.state, status.generation) != self._announced:
            self._announce()
            self.get_logger().info(f'{status.trajectory} {status.state.value}')
            if status.state is State.ENDED and self.cfg.exit_on_end:
                self._ended_at = time.monotonic()
        if self._ended_at is not None and time.monotonic() - self._ended_at >= EXIT_LINGER:
            self.done = True


def main(args=None) -> int:
    """Entry point of `ros2 run pneumatic_servo trajectory`."""
    return run(TrajectoryNode, args)
