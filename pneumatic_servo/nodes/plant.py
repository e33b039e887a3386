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
The `plant` node: the simulated rig (mock hardware) running the control loop.

The plant and its initial position are built by the headless runner's own `build_plant()`
and stepped by the same `ControlLoop`, so a lockstep graph reproduces a runner's run sample for
sample. Two distributed forms (real-time simulation's default, `realtime plant`, runs the same
plant and loop in a process of their own with the controller in the loop:
`pneumatic_servo.rt.server`; its node is `nodes.realtime`'s):

- lockstep (default, distributed): the plant owns /clock; the loop publishes sample k (and its
  truth and clock) and waits for the command stamped t_k, or `command_timeout_ms`, then holds
  the last command (a miss). Ends after the trajectory's samples (the runner's length) and
  keeps the valves in the safe state.
- real time, distributed (`lockstep: false`): the loop is paced at 1 kHz and
  waits up to `REALTIME_WAIT` of the period for the command of each sample, else applies the
  newest one not older than `max_command_age_ms`, else holds (a miss).

Both wait until the graph is connected (`expected_subscribers` on `sample`: the distributed
nodes and a bag recorder; a `valve_command` publisher; then `start_delay_ms`) before the first
sample.

A managed node like the daq (`nodes.managed`), so that simulation and rig are driven alike:
configure builds the plant at its initial position (valves in the safe state), activate starts
the run once the graph is connected, deactivate stops it in the safe state and builds the plant
afresh (a later activate starts a new run), cleanup and shutdown release it.
"""

from __future__ import annotations

from typing import Any, Optional

from pneumatic_servo.experiment.runner import build_plant
from pneumatic_servo.graph.lockstep import StartGate
from pneumatic_servo.graph.node_params import build_plant_config, plant_specs, PlantConfig
from pneumatic_servo.hardware.config import SAFE_STATES
from pneumatic_servo.hardware.mock import PlantHardware
from pneumatic_servo.loop.control_loop import ArrayReference, ControlLoop, Pacer
from pneumatic_servo.loop.remote import FreeRunning, RemoteController
from pneumatic_servo.nodes.managed import ManagedHardwareNode
from pneumatic_servo.nodes.messages import MESSAGES, QOS_CLOCK, QOS_DATA, QOS_LATEST, stamp_ns
from pneumatic_servo.nodes.runtime import LoopThread, run
from pneumatic_servo.wire import interface as itf

#: Share of the period a distributed real-time loop waits for the command of its sample.
REALTIME_WAIT = 0.5
#: Period of the status on /diagnostics (s).
STATUS_PERIOD = 1.0
#: Diagnostic status name of the plant's loop.
STATUS_NAME = f'{itf.PREFIX}/plant'


class PlantNode(ManagedHardwareNode):
    """Thin shell over `ControlLoop` with the plant as its hardware, built at each configure."""

    STATUS_NAME = STATUS_NAME

    def __init__(self, **kwargs: Any):
        super().__init__('plant', plant_specs(), build_plant_config, **kwargs)
        self.cfg: PlantConfig = self.params.config
        m = MESSAGES
        #: Messages refilled in place by the loop's thread.
        self.msgs = itf.Templates(m)
        self.pub_sample = self.create_publisher(m.DynamicJointState, itf.TOPIC_SAMPLE, QOS_DATA)
        self.pub_truth = self.create_publisher(m.DynamicJointState, itf.TOPIC_TRUTH, QOS_DATA)
        self.pub_clock = self.create_publisher(m.Clock, itf.TOPIC_CLOCK, QOS_CLOCK)
        self.hardware: Optional[PlantHardware] = None
        self.remote: Optional[RemoteController] = None
        self.loop: Optional[ControlLoop] = None
        self.thread: Optional[LoopThread] = None
        self._live = False
        self.create_subscription(m.DynamicJointState, itf.TOPIC_VALVE_COMMAND,
                                 self._on_command, QOS_LATEST)
        self.autostart()

    def make_gate(self, config: PlantConfig) -> StartGate:
        """Wait for the sample subscribers and a command publisher, then `start_delay_ms`."""
        return StartGate(config.expected_subscribers, config.start_delay_ms * 1e-3)

    def status_period(self, config: PlantConfig) -> float:
        """Return `STATUS_PERIOD`."""
        return STATUS_PERIOD

    def on_accept(self, config: PlantConfig) -> None:
        """Apply a new `command_timeout_ms` (lockstep) to the loop."""
        if config.lockstep and self.remote is not None:
            self.remote.wait = config.command_timeout_ms * 1e-3
        self.cfg = config

    @property
    def hardware_id(self) -> str:
        """Return `plant:<cylinder>`."""
        return f'plant:{self.cfg.run.cylinder}'

    @property
    def finished(self) -> bool:
        """Return True once a finite (lockstep) run has ended."""
        return self.thread is not None and self.thread.finished

    # -- the lifecycle's steps -------------------------------------------------------------------
    def configure(self) -> str:
        """Build the plant at its initial position, valves safe, and the loop around it."""
        cfg = self.cfg
        cylinder, plant, trajectory = build_plant(cfg.run)
        dt = cylinder.dt
        wait = cfg.command_timeout_ms * 1e-3 if cfg.lockstep else REALTIME_WAIT * dt
        remote = RemoteController(self._send, wait=wait,
                                  max_age=0.0 if cfg.lockstep else cfg.max_command_age_ms * 1e-3)
        hardware = PlantHardware(plant, trajectory.initial_position)
        hardware.lines = SAFE_STATES[cfg.safe_state]   # until the first command (no step yet)
        n = None
        if cfg.lockstep:
            reference = ArrayReference(trajectory.sample_arrays(dt))
            n = len(reference)
            loop = ControlLoop(hardware, reference, remote, dt=dt)
            mode = f'lockstep, {n} samples, command timeout {cfg.command_timeout_ms} ms'
        else:
            loop = ControlLoop(hardware, FreeRunning(), remote, dt=dt, pacer=Pacer(dt))
            mode = f'real time at {1.0 / dt:g} Hz, distributed'
        self.hardware, self.remote, self.loop = hardware, remote, loop
        # lockstep has no deadline: its loop and executor keep normal priority
        self.thread = LoopThread(loop, self._on_loop_error, self._on_loop_end, n,
                                 priority=0 if cfg.lockstep else cfg.loop_priority,
                                 cpu=cfg.loop_cpu)
        self._live = True
        return (f'{cfg.run.cylinder} with {cfg.run.mass:g} kg, seed {cfg.run.seed}, start at '
                f'{trajectory.initial_position * 1e3:.1f} mm ({cfg.run.trajectory}); {mode}; '
                f'valves in the safe state {cfg.safe_state} until active')

    def start(self) -> str:
        """Start the run."""
        self.thread.start()
        return 'the run starts'

    def release(self, why: str) -> None:
        """Stop the loop and hold the configured safe state (the simulated valves)."""
        if not self._live:
            return
        self._live = False
        self.thread.stop()
        self.remote.force(SAFE_STATES[self.cfg.safe_state])
        self.hardware.hold(SAFE_STATES[self.cfg.safe_state])
        self.get_logger().info(f'{why}: valves to the safe state {self.cfg.safe_state} after '
                               f'{self.loop.k} samples ({self._counts()})')

    # -- the loop's thread -----------------------------------------------------------------------
    def _send(self, sample, truth) -> None:
        """Publish a sample for the remote controller (the loop's thread)."""
        m = MESSAGES
        self.pub_clock.publish(itf.encode_clock(m, sample.t))
        self.pub_truth.publish(self.msgs.encode_truth(self.hardware.truth))
        self.pub_sample.publish(self.msgs.encode_sample(sample))

    def _on_command(self, msg) -> None:
        remote = self.remote
        if remote is not None:
            remote.offer(stamp_ns(msg), itf.decode_command(msg)[1])

    def _on_loop_end(self) -> None:
        self.hardware.hold(SAFE_STATES[self.cfg.safe_state])
        self.get_logger().info(f'run complete: {self.loop.k} samples; {self._counts()}; '
                               f'holding the safe state {self.cfg.safe_state}')

    def _on_loop_error(self, exc: BaseException) -> None:
        self.hardware.hold(SAFE_STATES[self.cfg.safe_state])
        self.get_logger().error(f'control loop failed: {type(exc).__name__}: {exc}; valves in '
                                f'the safe state {self.cfg.safe_state}')
        self.exit_code = 1
        self.done = True

    def _counts(self) -> str:
        r = self.remote
        return f'{r.answered_in_time} answered in time, {r.missed} missed, {r.stale} stale'

    def status_fields(self) -> Optional[dict]:
        """Return the plant loop's status: its timing and the remote controller's counts."""
        if self.loop is None:
            return None
        values = {'scheduling': self.thread.scheduling or 'normal', **self.loop.report(),
                  **self.remote.report()}
        return {'level': 0, 'name': STATUS_NAME, 'hardware_id': self.hardware_id,
                'message': self._counts(),
                'values': [(k, itf.diagnostic_value(v)) for k, v in values.items()]}


def main(args=None) -> int:
    """Entry point of `ros2 run pneumatic_servo plant` (the distributed forms)."""
    return run(PlantNode, args)
