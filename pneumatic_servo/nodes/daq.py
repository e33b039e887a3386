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
The `daq` node: the rig's hardware interface, running the control loop; a managed node.

A thin shell over `ControlLoop` with `RigHardware` (backend, calibration and the safety
supervisor) as its hardware, in the loop's own thread: `read()` blocks until the next sample
(hardware sample clock, or the loop's steady-clock pacer), the command is written before the
next read, and every period feeds the supervisor's watchdog.

It follows the ROS 2 lifecycle (`nodes.managed`): configure opens the card, writes the safe
state and checks one reading (`RigHardware.configure`); activate starts the loop (and arms the
card's watchdog) once `expected_subscribers` follow the samples; deactivate stops it in the safe
state and opens the card afresh; cleanup and shutdown release the card. `autostart` (default) does
configure and activate at start.

This is the distributed form (`ros2 run pneumatic_servo daq`): the loop publishes each sample
and waits up to `REALTIME_WAIT` of the period for the command answering it, else applies the
newest command not older than `max_command_age_ms`, else holds it (a miss); the supervisor's
watchdog trips when no fresh command comes for its timeout. The rig's default form, `realtime
daq`, runs the same `RigHardware` and `ControlLoop` in a process of their own, with the
controller in the loop (`pneumatic_servo.rt.server`; the node is `nodes.realtime`'s).

Status (the lifecycle state, the supervisor's, the loop's timing, the remote controller's
counts) goes to /diagnostics; `~/reset_safety` (std_srvs/Trigger) clears a latched trip and
`~/home` (std_srvs/Trigger) starts the homing routine (`safety.homing`). On Ctrl-C, a launch
shutdown or an exception, `RigHardware.shutdown()` writes the rig config's safe state before the
process exits.
"""

from __future__ import annotations

from typing import Any, Optional

from std_srvs.srv import Trigger

from pneumatic_servo.graph.lockstep import StartGate
from pneumatic_servo.graph.node_params import build_daq_config, daq_specs, DaqConfig
from pneumatic_servo.hardware.config import load_rig
from pneumatic_servo.hardware.rig import (
    hardware_status_to_fields,
    make_backend,
    RigHardware,
    STATUS_NAME,
)
from pneumatic_servo.loop.control_loop import ControlLoop, Pacer
from pneumatic_servo.loop.remote import FreeRunning, RemoteController
from pneumatic_servo.nodes.managed import ManagedHardwareNode
from pneumatic_servo.nodes.messages import MESSAGES, QOS_DATA, QOS_LATEST, stamp_ns
from pneumatic_servo.nodes.runtime import LoopThread, run
from pneumatic_servo.wire import interface as itf

#: Share of the period a distributed loop waits for the command of its sample.
REALTIME_WAIT = 0.5


class DaqNode(ManagedHardwareNode):
    """Thin shell over `ControlLoop` with `RigHardware`, built at each configure."""

    STATUS_NAME = STATUS_NAME

    def __init__(self, **kwargs: Any):
        super().__init__('daq', daq_specs(), build_daq_config, **kwargs)
        cfg: DaqConfig = self.params.config
        m = MESSAGES
        #: Messages refilled in place by the loop's thread.
        self.msgs = itf.Templates(m)
        self.pub_sample = self.create_publisher(m.DynamicJointState, itf.TOPIC_SAMPLE, QOS_DATA)
        self.rig: Optional[RigHardware] = None
        self.remote: Optional[RemoteController] = None
        self.loop: Optional[ControlLoop] = None
        self.thread: Optional[LoopThread] = None
        self._live = False
        self.create_subscription(m.DynamicJointState, itf.TOPIC_VALVE_COMMAND,
                                 self._on_command, QOS_LATEST)
        self.create_service(Trigger, '~/reset_safety', self._on_reset)
        self.create_service(Trigger, '~/home', self._on_home)
        self.get_logger().info(
            f'rig {cfg.rig}, distributed; once active the loop starts with '
            f'{self.lifecycle.gate.describe()}')
        self.autostart()

    def make_gate(self, config: DaqConfig) -> StartGate:
        """Wait for the sample subscribers (a bag recorder), not for a command publisher."""
        return StartGate(config.expected_subscribers, 0.0, publishers=0)

    def status_period(self, config: DaqConfig) -> float:
        """Return `status_period_ms` in s."""
        return config.status_period_ms * 1e-3

    def on_accept(self, config: DaqConfig) -> None:
        """Apply a new `max_command_age_ms` to the running loop."""
        if self.remote is not None:
            self.remote.max_age_ns = config.max_command_age_ms * 1_000_000

    # -- the lifecycle's steps -------------------------------------------------------------------
    def configure(self) -> str:
        """Open the card, safe state, check a reading; build the loop around it."""
        cfg: DaqConfig = self.params.config
        rig = load_rig(cfg.rig)
        hardware = RigHardware(rig, make_backend(rig, cfg.backend or None))
        note = hardware.configure()
        self.rig, self._live = hardware, True
        self.remote = RemoteController(self._send, wait=REALTIME_WAIT * rig.dt,
                                       max_age=cfg.max_command_age_ms * 1e-3,
                                       initial=rig.safety.safe_state)
        self.loop = ControlLoop(hardware, FreeRunning(), self.remote, dt=rig.dt)
        self.thread = LoopThread(self.loop, self._on_loop_error, priority=cfg.loop_priority,
                                 cpu=cfg.loop_cpu)
        return f'{rig.name}: backend {hardware.backend.name} at {rig.rate:g} Hz; {note}'

    def start(self) -> str:
        """Start the rig (arming the card's watchdog, which only the loop feeds) and the loop."""
        self.thread.start(before=self._start_rig)
        return f'{"hardware" if self.rig.hardware_timed else "software"} timing; the loop runs'

    def _start_rig(self) -> None:
        self.rig.start()
        # after start(): an 'auto' backend knows only now whether it has a sample clock
        self.loop.pacer = None if self.rig.hardware_timed else Pacer(self.rig.config.dt)

    def release(self, why: str) -> None:
        """Stop the loop thread and shut the rig down: safe state written, card closed."""
        if not self._live:
            return
        self._live = False
        self.thread.stop()
        self.rig.shutdown()
        lines = ''.join(str(int(x)) for x in self.rig.outputs)
        self.get_logger().info(f'{why}: valves in the safe state '
                               f'{self.rig.config.safety.safe_state_name} ({lines}); card '
                               'released')

    # -- the loop's thread and the services ------------------------------------------------------
    def _send(self, sample, _truth) -> None:
        if sample.y == sample.y:   # a failed read (NaN) is not published
            self.pub_sample.publish(self.msgs.encode_sample(sample))

    def _on_command(self, msg) -> None:
        remote = self.remote
        if remote is not None:
            remote.offer(stamp_ns(msg), itf.decode_command(msg)[1])

    def _on_loop_error(self, exc: BaseException) -> None:
        self.rig.report_exception(exc, 'control loop')
        self.get_logger().error(f'control loop failed: {type(exc).__name__}: {exc}; outputs '
                                'in the safe state')

    def _service(self, name: str, response):
        if self.rig is None or not self._live:
            response.success = False
            response.message = f'the daq is {self.lifecycle.state.value}'
        else:
            call = self.rig.reset_safety if name == 'reset_safety' else self.rig.home
            response.success, response.message = call()
        self.get_logger().info(f'{name}: {response.message}')
        return response

    def _on_reset(self, _request, response):
        return self._service('reset_safety', response)

    def _on_home(self, _request, response):
        return self._service('home', response)

    def status_fields(self) -> Optional[dict]:
        """Return the rig's status with the loop's timing and the remote controller's counts."""
        if self.rig is None:
            return None
        fields = hardware_status_to_fields(self.rig.status())
        values = {'scheduling': self.thread.scheduling or 'normal', **self.loop.report(),
                  **self.remote.report()}
        fields['values'].extend((k, itf.diagnostic_value(v)) for k, v in values.items())
        return fields


def main(args=None) -> int:
    """Entry point of `ros2 run pneumatic_servo daq` (the distributed form)."""
    return run(DaqNode, args)
