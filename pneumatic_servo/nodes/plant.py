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
The `plant` node: the simulated rig, in lockstep with the graph or in real time.

Publishes `sample`, `truth` and `/clock` (plant time), subscribes to `valve_command`. The plant
and its initial position are built by the headless runner's own `build()`, and stepped by the
same `Plant.step`, so a lockstep graph reproduces a runner's run sample for sample.

Both modes wait until the graph is connected (`expected_subscribers` on `sample`, a
`valve_command` publisher, then `start_delay_ms`) before the first sample.

- lockstep (default): publishes sample k and integrates as soon as the command stamped t_k
  arrives, or after `command_timeout_ms` (steady clock) with the last command held, counted
  and logged as missed. Ends after the trajectory's samples (the runner's length) and keeps
  the valves in the safe state.
- real time: a 1 kHz steady-clock timer; each tick integrates with the newest command received
  since the last tick (it may answer an earlier sample), else the held one (a miss), and
  publishes the next sample. Warns when the timer cannot keep the rate. Runs until stopped.
"""

from __future__ import annotations

import time
from typing import Any

from rclpy.clock import Clock, ClockType

from pneumatic_servo.experiment.runner import build
from pneumatic_servo.graph.lockstep import CommandGate, LatestCommand, Offer, PlantLoop, StartGate
from pneumatic_servo.graph.params import build_plant_config, plant_specs, PlantConfig
from pneumatic_servo.hardware.config import SAFE_STATES
from pneumatic_servo.nodes.messages import MESSAGES, QOS_CLOCK, QOS_DATA, stamp_ns
from pneumatic_servo.nodes.runtime import parameter_set, run, SafeNode
from pneumatic_servo.wire import interface as itf

#: Lockstep watchdog period (s): resolution of the start gate and of the command deadline.
WATCHDOG_PERIOD = 0.005
#: At most one missed-command warning per this many seconds (the count is always kept).
WARN_EVERY = 1.0
#: Real time: the achieved tick rate is checked over windows of this many seconds.
RATE_WINDOW = 5.0


class PlantNode(SafeNode):
    """Thin shell over `PlantLoop` + `CommandGate`."""

    def __init__(self, **kwargs: Any):
        super().__init__('plant', **kwargs)
        self.params = parameter_set(self, plant_specs(), build_plant_config, self._on_accept)
        cfg: PlantConfig = self.params.config
        self.cfg = cfg
        cylinder, plant, trajectory, _ = build(cfg.run)
        self.dt = cylinder.dt
        n = len(trajectory.sample_arrays(cylinder.dt)[0]) if cfg.lockstep else 0
        gate = (CommandGate(timeout=cfg.command_timeout_ms * 1e-3) if cfg.lockstep
                else LatestCommand())
        self.loop = PlantLoop(plant, trajectory.initial_position, gate, n_samples=n)
        self.start_gate = StartGate(cfg.expected_subscribers, cfg.start_delay_ms * 1e-3)
        m = MESSAGES
        self.pub_sample = self.create_publisher(m.DynamicJointState, itf.TOPIC_SAMPLE, QOS_DATA)
        self.pub_truth = self.create_publisher(m.DynamicJointState, itf.TOPIC_TRUTH, QOS_DATA)
        self.pub_clock = self.create_publisher(m.Clock, itf.TOPIC_CLOCK, QOS_CLOCK)
        self.create_subscription(m.DynamicJointState, itf.TOPIC_VALVE_COMMAND, self._on_command,
                                 QOS_DATA)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        period = WATCHDOG_PERIOD if cfg.lockstep else self.dt
        self.timer = self.create_timer(period, self._on_timer, clock=steady)
        self._last_warn = -float('inf')
        self._rate_since: tuple[float, int] | None = None
        self._finished_logged = False
        mode = (f'lockstep, {n} samples, command timeout {cfg.command_timeout_ms} ms'
                if cfg.lockstep else f'real time at {1.0 / self.dt:g} Hz')
        self.get_logger().info(
            f'{cfg.run.cylinder} with {cfg.run.mass:g} kg, seed {cfg.run.seed}, start at '
            f'{trajectory.initial_position * 1e3:.1f} mm ({cfg.run.trajectory}); {mode}; '
            f'waiting for {cfg.expected_subscribers} sample subscriber(s)')

    def _on_accept(self, config: PlantConfig) -> None:
        self.loop.gate.timeout = config.command_timeout_ms * 1e-3
        self.cfg = config

    @staticmethod
    def _now() -> float:
        return time.monotonic()

    # -- publishing --------------------------------------------------------------------------
    def _publish(self, sample) -> None:
        m = MESSAGES
        self.pub_clock.publish(itf.encode_clock(m, sample.t))
        self.pub_sample.publish(itf.encode_sample(m, sample))
        self.pub_truth.publish(itf.encode_truth(m, self.loop.plant.truth))

    def _advance(self, now: float) -> None:
        timeout = None if self.cfg.lockstep else self.dt
        release, sample = self.loop.advance(now, timeout)
        if release.missed and self.cfg.lockstep:
            self._warn_missed(release.stamp_ns)
        if sample is not None:
            self._publish(sample)
        elif not self._finished_logged:
            self._finished_logged = True
            g = self.loop.gate
            self.get_logger().info(
                f'run complete: {self.loop.k} samples, {g.missed} missed command(s), '
                f'{g.stale} late; holding the safe state {self.cfg.safe_state}')
            self.loop.gate.force(SAFE_STATES[self.cfg.safe_state])

    def _warn_missed(self, stamp: int) -> None:
        now = self._now()
        if now - self._last_warn >= WARN_EVERY:
            self._last_warn = now
            g = self.loop.gate
            self.get_logger().warning(
                f'no command for the sample at t = {stamp * 1e-9:.3f} s: holding '
                f'{"".join(str(int(x)) for x in g.held)} ({g.missed} missed so far, '
                f'{g.consecutive_missed} in a row)')

    # -- callbacks ---------------------------------------------------------------------------
    def _on_command(self, msg) -> None:
        ns = stamp_ns(msg)
        _, u = itf.decode_command(msg)
        if self.loop.finished or self.loop.k < 0:
            return
        offer = self.loop.gate.offer(ns, u)
        if offer is Offer.ACCEPTED and self.cfg.lockstep:
            self._advance(self._now())

    def _on_timer(self) -> None:
        now = self._now()
        if self.loop.k < 0:
            n_sub = self.count_subscribers(itf.TOPIC_SAMPLE)
            n_pub = self.count_publishers(itf.TOPIC_VALVE_COMMAND)
            if self.start_gate.update(n_sub, n_pub, now):
                self.get_logger().info(f'starting: {n_sub} sample subscriber(s), {n_pub} '
                                       'command publisher(s)')
                timeout = None if self.cfg.lockstep else self.dt
                self._publish(self.loop.start(now, timeout))
            return
        if self.loop.finished:
            return
        if not self.cfg.lockstep:
            self._advance(now)
            self._check_rate(now)
        elif self.loop.gate.expired(now):
            self._advance(now)

    def _check_rate(self, now: float) -> None:
        """Real time: warn when the timer falls behind the wall clock (rclpy overhead)."""
        if self._rate_since is None:
            self._rate_since = (now, self.loop.k)
            return
        t0, k0 = self._rate_since
        if now - t0 >= RATE_WINDOW:
            rate = (self.loop.k - k0) / (now - t0)
            self._rate_since = (now, self.loop.k)
            if rate < 0.95 / self.dt:
                g = self.loop.gate
                self.get_logger().warning(
                    f'real time not kept: {rate:.0f} Hz of {1.0 / self.dt:g} Hz over the last '
                    f'{now - t0:.1f} s (simulated time runs slower than the wall); '
                    f'{g.received} commands applied, {g.missed} ticks without a new one, '
                    f'command lag up to {g.max_lag} samples')

    def make_safe(self, why: str) -> None:
        """Hold the configured safe state from now on (the simulated valves close or vent)."""
        self.loop.gate.force(SAFE_STATES[self.cfg.safe_state])
        g = self.loop.gate
        self.get_logger().info(
            f'{why}: valves to the safe state {self.cfg.safe_state} after {max(self.loop.k, 0)} '
            f'samples ({g.received} commands, {g.missed} missed, {g.stale} late)')


def main(args=None) -> int:
    """Entry point of `ros2 run pneumatic_servo plant`."""
    return run(PlantNode, args)
