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
The `controller` node: the swappable controller, its parameters, its signals.

Hosted (`realtime` executable, the rig and real-time simulation): the controller core runs in
the real-time process (`pneumatic_servo.rt.server`), in the loop; this node declares the
parameters, validates a change as the distributed form does, and forwards it (`forward`): the
real-time process builds the controller, swaps it in at a sample boundary and acknowledges, and
only then does the parameter change succeed (a refusal there is the change's refusal). The
host's publishing process publishes `valve_command` and `controller_state`.

Distributed (`ros2 run pneumatic_servo controller`, lockstep simulation, or a controller on
another machine): subscribes to `sample` keeping only the newest (a late sample is never
answered after a newer one; the skipped ones are counted), samples its own copy of the
trajectory (the `trajectory` topic's plays) and answers at once with `valve_command` stamped
with the sample, then `controller_state` and `reference`; a sample that no play covers yet (its
play still on the way at start) waits and is answered when the play arrives. Its compute time,
dropped and unplayed samples go to /diagnostics.

Either way the parameter `controller` (and every gain, `zoh_ms`, `model_mass_kg`,
`warmup_ms`) can be changed at runtime: the change applies at the next sample, as a whole and
bumplessly (see `pneumatic_servo.loop.switching`).
"""

from __future__ import annotations

import time
from typing import Any, Callable, Optional

from rclpy.clock import Clock, ClockType

from pneumatic_servo.experiment.trajectories import make_trajectory
from pneumatic_servo.graph.node_params import (
    build_controller,
    controller_builder,
    controller_specs,
    ControllerConfig,
    parse_trajectory_params,
    prebuild_others,
    warmup_samples,
)
from pneumatic_servo.hardware.config import SAFE_STATES
from pneumatic_servo.loop.recording import Histogram
from pneumatic_servo.loop.reference import decode_status, TrajectoryPlayer
from pneumatic_servo.loop.switching import ControllerCore
from pneumatic_servo.model.params import load_cylinder
from pneumatic_servo.nodes.messages import MESSAGES, QOS_DATA, QOS_LATCHED, QOS_LATEST, stamp_ns
from pneumatic_servo.nodes.runtime import declare, parameter_set, run, SafeNode
from pneumatic_servo.signals import Sample
from pneumatic_servo.wire import interface as itf

#: Diagnostic status name of the distributed controller.
STATUS_NAME = f'{itf.PREFIX}/controller'


class ControllerNode(SafeNode):
    """Thin shell over `ControllerCore`; `forward` given = hosted (the core is elsewhere)."""

    def __init__(self, forward: Optional[Callable[[ControllerConfig], str]] = None,
                 **kwargs: Any):
        """`forward(config)`: hosted, apply a change in the real-time process (ValueError: no)."""
        super().__init__('controller', **kwargs)
        self.forward = forward
        self.hosted = hosted = forward is not None
        # gain defaults may depend on the cylinder and the hold: declare those two first
        first = declare(self, [s for s in controller_specs() if s.name in ('cylinder', 'zoh_ms')])
        cylinder = first['cylinder']
        specs = controller_specs(cylinder, first['zoh_ms'])
        self.cylinder = load_cylinder(cylinder)
        self.params = parameter_set(self, specs, controller_builder(specs), self._on_accept)
        config: ControllerConfig = self.params.config
        self._switches = 0
        if hosted:
            mode = 'in the real-time process'
        else:
            mode = 'distributed'
            self.core = ControllerCore(config, build_controller,
                                       lambda c: warmup_samples(c, self.cylinder.dt))
            for name, why in prebuild_others(config).items():
                self.get_logger().info(f'{name} not buildable now: {why}')
            self._setup_distributed(config, Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f'{config.controller} on {cylinder}, zoh {config.zoh_ms} ms, model mass '
            f'{config.model_mass:g} kg, estimator {config.estimator}; {mode}')

    def _on_accept(self, config: ControllerConfig) -> None:
        if self.forward is not None:
            self.get_logger().info(self.forward(config))
        else:
            self.core.request(config)

    def _log_switch(self) -> None:
        if len(self.core.switches) != self._switches:
            self._switches = len(self.core.switches)
            sw = self.core.switches[-1]
            self.get_logger().info(
                f'now running {sw.new.controller} (zoh {sw.new.zoh_ms} ms) from the sample at '
                f't = {sw.t:.3f} s; it observed {sw.warmup_samples} samples before taking over')

    # -- distributed: answer each newest sample --------------------------------------------
    def _setup_distributed(self, config: ControllerConfig, steady: Clock) -> None:
        m = MESSAGES
        #: Messages refilled in place by the executor's thread.
        self.msgs = itf.Templates(m)
        self.pub_cmd = self.create_publisher(m.DynamicJointState, itf.TOPIC_VALVE_COMMAND,
                                             QOS_DATA)
        self.pub_state = self.create_publisher(m.DynamicJointState, itf.TOPIC_CONTROLLER_STATE,
                                               QOS_DATA)
        self.player = TrajectoryPlayer(self.cylinder.dt)
        self._truth = None
        self._last_sample: Optional[tuple[int, float]] = None
        #: The newest sample that no play covered yet: answered as soon as a play does.
        self._waiting: Optional[tuple[int, Sample]] = None
        self._answered = -1
        self.received = 0
        self.skipped = 0
        self.unplayed = 0
        self.compute = Histogram()
        self.pub_ref = self.create_publisher(m.DynamicJointState, itf.TOPIC_REFERENCE, QOS_DATA)
        self.pub_status = self.create_publisher(m.DiagnosticArray, itf.TOPIC_DIAGNOSTICS,
                                                QOS_LATCHED)
        self.create_subscription(m.DynamicJointState, itf.TOPIC_SAMPLE, self._on_sample,
                                 QOS_LATEST)
        self.create_subscription(m.DiagnosticArray, itf.TOPIC_TRAJECTORY, self._on_trajectory,
                                 QOS_LATCHED)
        if config.estimator == 'ideal':
            self.create_subscription(m.DynamicJointState, itf.TOPIC_TRUTH, self._on_truth,
                                     QOS_LATEST)
        self.create_timer(1.0, self._on_status, clock=steady)

    def _on_trajectory(self, msg) -> None:
        status = decode_status(msg)
        if status is None or not status.trajectory or status.generation == self.player.generation:
            return
        trajectory = make_trajectory(status.trajectory, self.cylinder,
                                     **parse_trajectory_params(status.params))
        self.player.schedule(trajectory, status.start_ns, status.params, status.generation)
        self.get_logger().info(f'playing {status.trajectory} (play {status.generation}) from '
                               f't = {status.start_ns * 1e-9:.3f} s')
        waiting = self._waiting
        if waiting is not None and waiting[0] > self._answered:
            # the play arrived after its first sample (a loaded start): answer it now, or the
            # lockstep plant waits for that sample's command in vain
            self._answer(*waiting, time.monotonic())

    def _on_truth(self, msg) -> None:
        self._truth = itf.decode_truth(msg)

    def _on_sample(self, msg) -> None:
        start = time.monotonic()
        ns = stamp_ns(msg)
        if ns <= self._answered:
            return
        sample = itf.decode_sample(msg)
        self.received += 1
        if self._last_sample is not None:
            dt_ns = int(round(self.cylinder.dt * 1e9))
            self.skipped += max(0, (ns - self._last_sample[0]) // dt_ns - 1)
        self._last_sample = (ns, sample.t)
        self._answer(ns, sample, start)

    def _answer(self, ns: int, sample: Sample, start: float) -> None:
        """Answer the sample stamped ns if a play covers it; else keep it for the next play."""
        ref = self.player.answer(ns, sample.t)
        if ref is None:
            if self._waiting is None or self._waiting[0] != ns:
                self.unplayed += 1
            self._waiting = (ns, sample)
            return
        if self._waiting is not None:
            if self._waiting[0] == ns:
                self.unplayed -= 1   # it waited, and is answered after all
            self._waiting = None
        truth = self._truth if self._truth is not None and \
            itf.to_nanoseconds(self._truth.t) == ns else None
        u = self.core.step(sample, ref, truth)
        self.pub_cmd.publish(self.msgs.encode_command(sample.t, u))
        self._answered = ns
        self.compute.add(time.monotonic() - start)
        self.pub_state.publish(self.msgs.encode_controller_state(
            sample.t, self.core.controller.name, self.core.internals()))
        if self.player.in_play(ns):   # the recorded run is the play's samples
            self.pub_ref.publish(self.msgs.encode_reference(ref))
        self._log_switch()

    def _on_status(self) -> None:
        values = {'samples_received': self.received, 'samples_skipped': self.skipped,
                  'samples_unplayed': self.unplayed,
                  **self.compute.summary('compute_ms', 1e3)}
        fields = {'level': 0, 'name': STATUS_NAME, 'hardware_id': '',
                  'message': f'{self.core.controller.name}: {self.received} samples answered',
                  'values': [(k, itf.diagnostic_value(v))
                             for k, v in values.items()]}
        self.pub_status.publish(itf.encode_diagnostics(MESSAGES, time.time(), [fields]))

    def make_safe(self, why: str) -> None:
        """
        Distributed: answer the newest unanswered sample with the safe state.

        The valves themselves belong to the hardware node, which applies its own safe state
        when it stops or when commands stop coming.
        """
        if self.hosted:
            return
        safe = SAFE_STATES[self.core.config.safe_state]
        if self._last_sample is not None and self._last_sample[0] > self._answered:
            self.pub_cmd.publish(itf.encode_command(MESSAGES, self._last_sample[1], safe))
            self.get_logger().info(f'{why}: answered the last sample with the safe state '
                                   f'{self.core.config.safe_state}')
        else:
            self.get_logger().info(f'{why}: every sample was answered; stopping')
        if self.skipped:
            self.get_logger().warning(f'{self.skipped} samples were superseded by newer ones '
                                      'before they could be answered')


def main(args=None) -> int:
    """Entry point of `ros2 run pneumatic_servo controller` (the distributed form)."""
    return run(ControllerNode, args)
