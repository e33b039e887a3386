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
The `daq` node: the rig's hardware interface, running the control loop.

A thin shell over `ControlLoop` with `RigHardware` (backend, calibration and the safety
supervisor) as its hardware, in the loop's own thread: `read()` blocks until the next sample
(hardware sample clock, or the loop's steady-clock pacer), the command is written before the
next read, and every period feeds the supervisor's watchdog.

This is the distributed form (`ros2 run pneumatic_servo daq`): the loop publishes each sample
and waits up to `REALTIME_WAIT` of the period for the command answering it, else applies the
newest command not older than `max_command_age_ms`, else holds it (a miss); the supervisor's
watchdog trips when no fresh command comes for its timeout. The rig's default form, `realtime
daq`, runs the same `RigHardware` and `ControlLoop` in a process of their own, with the
controller in the loop (`pneumatic_servo.rt.server`; the node is `nodes.realtime`'s).

Status (the supervisor's, the loop's timing, the remote controller's counts) goes to
/diagnostics; `~/reset_safety` (std_srvs/Trigger) clears a latched trip and `~/home`
(std_srvs/Trigger) starts the homing routine (`safety.homing`). On Ctrl-C, a launch
shutdown or an exception, `RigHardware.shutdown()` writes the rig config's safe state before the
process exits.
"""

from __future__ import annotations

import time
from typing import Any

from rclpy.clock import Clock, ClockType
from std_srvs.srv import Trigger

from pneumatic_servo.graph.node_params import build_daq_config, daq_specs, DaqConfig
from pneumatic_servo.hardware.config import load_rig
from pneumatic_servo.hardware.rig import (
    hardware_status_to_fields,
    HardwareUnavailable,
    make_backend,
    RigHardware,
)
from pneumatic_servo.loop.control_loop import ControlLoop, Pacer
from pneumatic_servo.loop.remote import FreeRunning, RemoteController
from pneumatic_servo.nodes.messages import MESSAGES, QOS_DATA, QOS_LATCHED, QOS_LATEST, stamp_ns
from pneumatic_servo.nodes.runtime import LoopThread, parameter_set, run, SafeNode
from pneumatic_servo.wire import interface as itf

#: Share of the period a distributed loop waits for the command of its sample.
REALTIME_WAIT = 0.5
#: Period of the start check (s).
WATCH_PERIOD = 0.005


class DaqNode(SafeNode):
    """Thin shell over `ControlLoop` with `RigHardware`."""

    def __init__(self, **kwargs: Any):
        super().__init__('daq', **kwargs)
        self.params = parameter_set(self, daq_specs(), build_daq_config, self._on_accept)
        cfg: DaqConfig = self.params.config
        rig = load_rig(cfg.rig)
        self.rig = RigHardware(rig, make_backend(rig, cfg.backend or None))
        dt = rig.dt
        m = MESSAGES
        self.pub_status = self.create_publisher(m.DiagnosticArray, itf.TOPIC_DIAGNOSTICS,
                                                QOS_LATCHED)
        #: Messages refilled in place by the loop's thread.
        self.msgs = itf.Templates(m)
        self.pub_sample = self.create_publisher(m.DynamicJointState, itf.TOPIC_SAMPLE, QOS_DATA)
        self.remote = RemoteController(self._send, wait=REALTIME_WAIT * dt,
                                       max_age=cfg.max_command_age_ms * 1e-3,
                                       initial=rig.safety.safe_state)
        self.loop = ControlLoop(self.rig, FreeRunning(), self.remote, dt=dt)
        self.create_subscription(m.DynamicJointState, itf.TOPIC_VALVE_COMMAND,
                                 self._on_command, QOS_LATEST)
        self.thread = LoopThread(self.loop, self._on_loop_error, priority=cfg.loop_priority,
                                 cpu=cfg.loop_cpu)
        #: The start check, cancelled once the loop runs (its 200 Hz wake-ups would take the
        #: GIL from the loop for nothing).
        self.watch_timer = self.create_timer(WATCH_PERIOD, self._on_watch,
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.create_service(Trigger, '~/reset_safety', self._on_reset)
        self.create_service(Trigger, '~/home', self._on_home)
        self.status_timer = self.create_timer(cfg.status_period_ms * 1e-3, self._on_status,
                                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f'{rig.name}: backend {self.rig.backend.name} at {rig.rate:g} Hz, safe state '
            f'{rig.safety.safe_state_name}, distributed; the rig starts with the loop once '
            f'{cfg.expected_subscribers} sample subscriber(s) are there')

    def _on_accept(self, config: DaqConfig) -> None:
        self.status_timer.timer_period_ns = config.status_period_ms * 1_000_000
        self.remote.max_age_ns = config.max_command_age_ms * 1_000_000

    def _on_watch(self) -> None:
        """
        Start the rig and its loop once `expected_subscribers` follow the samples.

        The rig starts here, not at construction, because starting it arms the card's
        watchdog, which only the running loop feeds. A rig that cannot start ends the node
        with the reason (HardwareUnavailable names what is missing).
        """
        wanted = self.params.config.expected_subscribers
        if self.thread.started or self.done or \
                self.count_subscribers(itf.TOPIC_SAMPLE) < wanted:
            return
        self.watch_timer.cancel()
        try:
            self.thread.start(before=self._start_rig)
        except HardwareUnavailable as exc:
            self.get_logger().error(str(exc))
            self.exit_code = 1
            self.done = True
            return
        self.get_logger().info(f'{"hardware" if self.rig.hardware_timed else "software"} '
                               'timing; the loop runs')

    def _start_rig(self) -> None:
        self.rig.start()
        # after start(): an 'auto' backend knows only now whether it has a sample clock
        self.loop.pacer = None if self.rig.hardware_timed else Pacer(self.rig.config.dt)

    def _send(self, sample, _truth) -> None:
        if sample.y == sample.y:   # a failed read (NaN) is not published
            self.pub_sample.publish(self.msgs.encode_sample(sample))

    def _on_command(self, msg) -> None:
        self.remote.offer(stamp_ns(msg), itf.decode_command(msg)[1])

    def _on_loop_error(self, exc: BaseException) -> None:
        self.rig.report_exception(exc, 'control loop')
        self.get_logger().error(f'control loop failed: {type(exc).__name__}: {exc}; outputs '
                                'in the safe state')

    def _on_reset(self, _request, response):
        response.success, response.message = self.rig.reset_safety()
        self.get_logger().info(f'reset_safety: {response.message}')
        return response

    def _on_home(self, _request, response):
        response.success, response.message = self.rig.home()
        self.get_logger().info(f'home: {response.message}')
        return response

    def _on_status(self) -> None:
        fields = hardware_status_to_fields(self.rig.status())
        values = {'scheduling': self.thread.scheduling or 'normal', **self.loop.report(),
                  **self.remote.report()}
        fields['values'].extend((k, itf.diagnostic_value(v))
                                for k, v in values.items())
        self.pub_status.publish(itf.encode_diagnostics(MESSAGES, time.time(), [fields]))

    def make_safe(self, why: str) -> None:
        """Stop the loop thread and shut the rig down: it writes the safe state."""
        self.thread.stop()
        self.rig.shutdown()
        self._on_status()
        self.get_logger().info(f'{why}: valves in the safe state '
                               f'{self.rig.config.safety.safe_state_name} '
                               f'({"".join(str(int(x)) for x in self.rig.outputs)})')


def main(args=None) -> int:
    """Entry point of `ros2 run pneumatic_servo daq` (the distributed form)."""
    return run(DaqNode, args)
