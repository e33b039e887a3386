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
The `controller` node: answers each sample with a valve command.

Subscribes to `sample` and `reference` (and `truth` with the ideal estimator), pairs them by
stamp, and publishes `valve_command` stamped with the sample it answers, plus
`controller_state`. The parameter `controller` (and every gain, `zoh_ms`, `model_mass_kg`,
`warmup_ms`) can be changed at runtime: the change applies at the next sample, as a whole and
bumplessly (see `pneumatic_servo.loop.switching`).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from pneumatic_servo.control.registry import make_controller
from pneumatic_servo.graph.lockstep import StampMatcher
from pneumatic_servo.graph.params import controller_builder, controller_specs, ControllerConfig
from pneumatic_servo.hardware.config import SAFE_STATES
from pneumatic_servo.loop.switching import ControllerCore
from pneumatic_servo.model.params import load_cylinder
from pneumatic_servo.nodes.messages import MESSAGES, QOS_DATA, stamp_ns
from pneumatic_servo.nodes.runtime import declare, parameter_set, run, SafeNode
from pneumatic_servo.wire import interface as itf


class ControllerNode(SafeNode):
    """Thin shell over `ControllerCore`."""

    def __init__(self, **kwargs: Any):
        super().__init__('controller', **kwargs)
        # gain defaults may depend on the cylinder and the hold: declare those two first
        first = declare(self, [s for s in controller_specs() if s.name in ('cylinder', 'zoh_ms')])
        cylinder = first['cylinder']
        specs = controller_specs(cylinder, first['zoh_ms'])
        self.cylinder = load_cylinder(cylinder)
        self.params = parameter_set(self, specs, controller_builder(specs), self._on_accept)
        config: ControllerConfig = self.params.config
        self.core = ControllerCore(config, self._build, self._warmup)
        self._prepare_others(config)
        streams = ('sample', 'reference') + (('truth',) if config.estimator == 'ideal' else ())
        self.matcher = StampMatcher(streams)
        self._last_sample: tuple[int, float] | None = None
        self._answered = -1
        self._switches = 0
        m = MESSAGES
        self.pub_cmd = self.create_publisher(m.DynamicJointState, itf.TOPIC_VALVE_COMMAND,
                                             QOS_DATA)
        self.pub_state = self.create_publisher(m.DynamicJointState, itf.TOPIC_CONTROLLER_STATE,
                                               QOS_DATA)
        self.create_subscription(m.DynamicJointState, itf.TOPIC_SAMPLE, self._on_sample,
                                 QOS_DATA)
        self.create_subscription(m.DynamicJointState, itf.TOPIC_REFERENCE, self._on_reference,
                                 QOS_DATA)
        if 'truth' in streams:
            self.create_subscription(m.DynamicJointState, itf.TOPIC_TRUTH, self._on_truth,
                                     QOS_DATA)
        self.get_logger().info(
            f'{config.controller} on {cylinder}, zoh {config.zoh_ms} ms, model mass '
            f'{config.model_mass:g} kg, estimator {config.estimator}; waiting for samples')

    def _prepare_others(self, config: ControllerConfig) -> None:
        """
        Build each other controller once now, so that a switch at runtime does not stall.

        DVMPC compiles (or loads from numba's cache) its search on its first build, about a
        second: inside a parameter callback that would hold up the samples. A controller that
        cannot be built with the current settings (no DVMPC table for this hold) is skipped;
        selecting it later is refused with the reason.
        """
        for name in self.params.specs['controller'].choices:
            if name != config.controller:
                try:
                    self._build(replace(config, controller=name))
                except ValueError as exc:
                    self.get_logger().info(f'{name} not buildable now: {exc}')

    def _build(self, config: ControllerConfig):
        return make_controller(config.controller, self.cylinder, hold_ms=config.zoh_ms,
                               model_mass=config.model_mass, estimator=config.estimator,
                               overrides=config.overrides())

    def _warmup(self, config: ControllerConfig) -> int:
        return int(round(config.warmup_ms * 1e-3 / self.cylinder.dt))

    def _on_accept(self, config: ControllerConfig) -> None:
        self.core.request(config)

    # -- subscriptions ----------------------------------------------------------------------
    def _on_sample(self, msg) -> None:
        ns = stamp_ns(msg)
        sample = itf.decode_sample(msg)
        self._last_sample = (ns, sample.t)
        self._offer('sample', ns, sample)

    def _on_reference(self, msg) -> None:
        self._offer('reference', stamp_ns(msg), itf.decode_reference(msg))

    def _on_truth(self, msg) -> None:
        self._offer('truth', stamp_ns(msg), itf.decode_truth(msg))

    def _offer(self, stream: str, ns: int, value) -> None:
        parts = self.matcher.put(stream, ns, value)
        if parts is None:
            return
        sample, ref = parts[0], parts[1]
        truth = parts[2] if len(parts) > 2 else None
        u = self.core.step(sample, ref, truth)
        self._answered = ns
        m = MESSAGES
        self.pub_cmd.publish(itf.encode_command(m, sample.t, u))
        self.pub_state.publish(itf.encode_controller_state(
            m, sample.t, self.core.controller.name, self.core.internals()))
        if len(self.core.switches) != self._switches:
            self._switches = len(self.core.switches)
            sw = self.core.switches[-1]
            self.get_logger().info(
                f'now running {sw.new.controller} (zoh {sw.new.zoh_ms} ms) from the sample at '
                f't = {sw.t:.3f} s; it observed {sw.warmup_samples} samples before taking over')

    def make_safe(self, why: str) -> None:
        """
        Answer the newest unanswered sample with the safe state, so the plant can apply it.

        The valves themselves belong to the plant/DAQ node, which applies its own safe state
        when it stops or when commands stop coming.
        """
        safe = SAFE_STATES[self.core.config.safe_state]
        if self._last_sample is not None and self._last_sample[0] > self._answered:
            self.pub_cmd.publish(itf.encode_command(MESSAGES, self._last_sample[1], safe))
            self.get_logger().info(f'{why}: answered the last sample with the safe state '
                                   f'{self.core.config.safe_state}')
        else:
            self.get_logger().info(f'{why}: every sample was answered; stopping')
        if self.matcher.dropped:
            self.get_logger().warning(f'{self.matcher.dropped} samples found no matching '
                                      'reference and went unanswered')


def main(args=None) -> int:
    """Entry point of `ros2 run pneumatic_servo controller`."""
    return run(ControllerNode, args)
