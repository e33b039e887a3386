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
The `daq` node: the rig's hardware interface, with the same topics as the `plant` node.

A thin shell over `pneumatic_servo.hardware.rig.RigHardware` (backend, calibration and safety
supervisor). A dedicated thread runs the 1 kHz loop: `read()` blocks until the next sample is
due (hardware sample clock or steady-clock software timer), the sample is published, and the
supervisor's watchdog is fed once per period. Commands are applied from the subscription
callback as they arrive; one that answers an older sample than the last applied one is dropped.
Status goes to /diagnostics; `~/reset_safety` (std_srvs/Trigger) clears a latched trip and
`~/home` (std_srvs/Trigger) starts the homing routine (`safety.homing`). On
Ctrl-C, a launch shutdown or an exception, `RigHardware.shutdown()` writes the rig config's safe
state before the process exits.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any

from rclpy.clock import Clock, ClockType
from std_srvs.srv import Trigger

from pneumatic_servo.graph.params import build_daq_config, daq_specs, DaqConfig
from pneumatic_servo.hardware.config import load_rig
from pneumatic_servo.hardware.rig import hardware_status_to_fields, make_backend, RigHardware
from pneumatic_servo.nodes.messages import MESSAGES, QOS_DATA, QOS_LATCHED, stamp_ns
from pneumatic_servo.nodes.runtime import parameter_set, run, SafeNode
from pneumatic_servo.wire import interface as itf


class DaqNode(SafeNode):
    """Thin shell over `RigHardware`."""

    def __init__(self, **kwargs: Any):
        super().__init__('daq', **kwargs)
        self.params = parameter_set(self, daq_specs(), build_daq_config, self._on_accept)
        cfg: DaqConfig = self.params.config
        rig = load_rig(cfg.rig)
        self.loop = RigHardware(rig, make_backend(rig, cfg.backend or None))
        self.loop.start()   # raises HardwareUnavailable naming what is missing
        self._last_applied = -1
        self.stale = 0
        m = MESSAGES
        self.pub_sample = self.create_publisher(m.DynamicJointState, itf.TOPIC_SAMPLE, QOS_DATA)
        self.pub_status = self.create_publisher(m.DiagnosticArray, itf.TOPIC_DIAGNOSTICS,
                                                QOS_LATCHED)
        self.create_subscription(m.DynamicJointState, itf.TOPIC_VALVE_COMMAND, self._on_command,
                                 QOS_DATA)
        self.create_service(Trigger, '~/reset_safety', self._on_reset)
        self.create_service(Trigger, '~/home', self._on_home)
        self.status_timer = self.create_timer(cfg.status_period_ms * 1e-3, self._on_status,
                                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='daq_loop', daemon=True)
        self._thread.start()
        self.get_logger().info(
            f'{rig.name}: backend {self.loop.backend.name}, '
            f'{"hardware" if self.loop.hardware_timed else "software"} timing at '
            f'{rig.rate:g} Hz, safe state {rig.safety.safe_state_name}')

    def _on_accept(self, config: DaqConfig) -> None:
        self.status_timer.timer_period_ns = config.status_period_ms * 1_000_000

    def _run(self) -> None:
        m = MESSAGES
        while not self._stop.is_set():
            sample = self.loop.read()
            if not math.isnan(sample.y):
                self.pub_sample.publish(itf.encode_sample(m, sample))
            self.loop.apply(None)

    def _on_command(self, msg) -> None:
        ns = stamp_ns(msg)
        if ns <= self._last_applied:
            self.stale += 1
            return
        self._last_applied = ns
        _, u = itf.decode_command(msg)
        self.loop.apply(u)

    def _on_reset(self, _request, response):
        response.success, response.message = self.loop.reset_safety()
        self.get_logger().info(f'reset_safety: {response.message}')
        return response

    def _on_home(self, _request, response):
        response.success, response.message = self.loop.home()
        self.get_logger().info(f'home: {response.message}')
        return response

    def _on_status(self) -> None:
        fields = hardware_status_to_fields(self.loop.status())
        fields['values'].append(('stale_commands', str(self.stale)))
        self.pub_status.publish(itf.encode_diagnostics(MESSAGES, time.time(), [fields]))

    def make_safe(self, why: str) -> None:
        """Stop the loop thread and shut the loop down: it writes the safe state."""
        self._stop.set()
        self._thread.join(timeout=1.0)
        self.loop.shutdown()
        self.get_logger().info(f'{why}: valves in the safe state '
                               f'{self.loop.config.safety.safe_state_name} '
                               f'({"".join(str(int(x)) for x in self.loop.outputs)})')


def main(args=None) -> int:
    """Entry point of `ros2 run pneumatic_servo daq`."""
    return run(DaqNode, args)
