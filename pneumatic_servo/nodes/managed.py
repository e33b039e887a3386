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
The managed (lifecycle) shell shared by the hardware nodes: `daq` and `plant`, both forms.

One shape for what the distributed `daq` and `plant` nodes and the hosted ones
(`nodes.realtime.HostedHardware`) share: the parameters, the ROS 2 lifecycle (an
`rclpy.lifecycle.LifecycleNode`, so `ros2 lifecycle set /daq configure` and the
`~/change_state` / `~/get_state` services work), the start gate and the status on /diagnostics.
The logic is `graph.lifecycle.Lifecycle` (no ROS); a subclass gives the hardware's steps
(`configure`, `start`, `release`: the `graph.lifecycle.Hardware` protocol), its gate and its
status fields.

With `autostart` (default) the node configures and activates itself at start and the loop
starts once the graph is connected, as before; a failure then ends the node with exit code 1
(no operator is there to retry). Without it the node waits, unconfigured, for `ros2 lifecycle
set`; a failed transition leaves it unconfigured with the reason logged and on /diagnostics.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Optional, Sequence

from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn

from pneumatic_servo.graph.lifecycle import Lifecycle, Outcome, State
from pneumatic_servo.graph.lockstep import StartGate
from pneumatic_servo.graph.params import ParamSpec
from pneumatic_servo.nodes.messages import MESSAGES, QOS_LATCHED
from pneumatic_servo.nodes.runtime import parameter_set, Stoppable
from pneumatic_servo.wire import interface as itf

#: Period of the start check while active and waiting for the graph (s); cancelled otherwise:
#: its 200 Hz wake-ups would take the GIL from a running loop for nothing.
WATCH_PERIOD = 0.005


class ManagedHardwareNode(Stoppable, LifecycleNode):
    """The lifecycle, start gate and status of a hardware node; the steps are the subclass's."""

    #: Diagnostic status name of the node's hardware (the subclass's).
    STATUS_NAME = ''

    def __init__(self, name: str, specs: Sequence[ParamSpec], build: Callable[[dict], Any],
                 **kwargs: Any):
        super().__init__(name, **kwargs)
        self.params = parameter_set(self, specs, build, self._accept)
        cfg = self.params.config
        self.lifecycle = Lifecycle(self, self.make_gate(cfg))
        self.pub_status = self.create_publisher(MESSAGES.DiagnosticArray, itf.TOPIC_DIAGNOSTICS,
                                                QOS_LATCHED)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.watch_timer = self.create_timer(WATCH_PERIOD, self._on_watch, clock=steady)
        self.watch_timer.cancel()   # runs only while active and waiting for the graph
        self.status_timer = self.create_timer(self.status_period(cfg), self._on_status,
                                              clock=steady)

    # -- the subclass's part ---------------------------------------------------------------------
    def make_gate(self, config: Any) -> StartGate:
        """Return the start gate of this node's configuration."""
        raise NotImplementedError

    def status_period(self, config: Any) -> float:
        """Return the period of the status on /diagnostics (s)."""
        raise NotImplementedError

    def on_accept(self, config: Any) -> None:
        """Apply an accepted parameter change (may refuse with ValueError)."""

    def status_fields(self) -> Optional[dict]:
        """Return the hardware's diagnostic status fields, None while none is built."""
        raise NotImplementedError

    @property
    def hardware_id(self) -> str:
        """Return the hardware id the status names while no hardware is built."""
        return self.get_name()

    # -- lifecycle -------------------------------------------------------------------------------
    def autostart(self) -> None:
        """Configure and activate now if the `autostart` parameter says so (the default)."""
        if not self.params.config.autostart:
            self.get_logger().info(
                f'autostart false: unconfigured, outputs safe; start with `ros2 lifecycle set '
                f'{self.get_fully_qualified_name()} configure` then `activate`')
            self._on_status()
            return
        for trigger in (self.trigger_configure, self.trigger_activate):
            if trigger() != TransitionCallbackReturn.SUCCESS:
                self.exit_code, self.done = 1, True
                return

    def on_configure(self, state) -> TransitionCallbackReturn:
        """Open and check the hardware, outputs safe (unconfigured -> inactive)."""
        return self._transition('configure')

    def on_activate(self, state) -> TransitionCallbackReturn:
        """Let the loop start once the graph is connected (inactive -> active)."""
        return self._transition('activate')

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        """Stop the loop in the safe state and configure afresh (active -> inactive)."""
        return self._transition('deactivate')

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        """Release the hardware, outputs safe (inactive -> unconfigured)."""
        return self._transition('cleanup')

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        """Release the hardware, outputs safe, and end the node (-> finalized)."""
        result = self._transition('shutdown')
        self.done = True
        return result

    def on_error(self, state) -> TransitionCallbackReturn:
        """After a failed transition: the hardware is already released; go unconfigured."""
        self.lifecycle.release('error processing')
        return TransitionCallbackReturn.SUCCESS

    def _transition(self, name: str) -> TransitionCallbackReturn:
        outcome = self.lifecycle.request(name, self._graph() if name == 'activate' else None)
        self._report(name, outcome)
        return getattr(TransitionCallbackReturn, outcome.result.upper())

    def _graph(self) -> tuple[int, int, float]:
        return (self.count_subscribers(itf.TOPIC_SAMPLE),
                self.count_publishers(itf.TOPIC_VALVE_COMMAND), time.monotonic())

    def _report(self, name: str, outcome: Outcome) -> None:
        lc = self.lifecycle
        if lc.state is State.ACTIVE and not lc.running and not lc.failed:
            self.watch_timer.reset()
        else:
            self.watch_timer.cancel()
        log = self.get_logger()
        if outcome.ok:
            log.info(f'{name}: {outcome.reason}')
        else:
            log.error(f'{outcome.reason}; now {lc.describe()}, outputs in the safe state')
        self._on_status()

    def _on_watch(self) -> None:
        """Start the loop once the graph is connected; a start that fails is made safe."""
        if self.done:
            return
        graph = self._graph()
        outcome = self.lifecycle.poll(*graph)
        if outcome is None:
            return
        if outcome.ok:
            outcome = Outcome(True, outcome.state, f'{outcome.reason} ({graph[0]} sample '
                              f'subscriber(s), {graph[1]} command publisher(s))', 'success')
        self._report('start', outcome)
        if not outcome.ok:
            if self.params.config.autostart:
                self.exit_code, self.done = 1, True
            else:   # back to inactive, configured afresh: a later activate may succeed
                self.trigger_deactivate()

    def _accept(self, config: Any) -> None:
        self.on_accept(config)
        self.status_timer.timer_period_ns = round(self.status_period(config) * 1e9)

    # -- status ----------------------------------------------------------------------------------
    def status(self) -> dict:
        """Return the diagnostic status fields: the hardware's, with the lifecycle state."""
        lc = self.lifecycle
        fields = self.status_fields()
        if fields is None:
            fields = {'level': 0, 'name': self.STATUS_NAME, 'hardware_id': self.hardware_id,
                      'message': f'{lc.state.value}: outputs in the safe state', 'values': []}
        values = [('lifecycle', lc.describe()), *fields['values']]
        if lc.error:
            fields['level'] = max(int(fields['level']), 2)
            fields['message'] = f'{lc.error}; {fields["message"]}'
            values.insert(1, ('lifecycle_error', lc.error))
        fields['values'] = values
        return fields

    def _on_status(self) -> None:
        self.pub_status.publish(itf.encode_diagnostics(MESSAGES, time.time(), [self.status()]))

    def make_safe(self, why: str) -> None:
        """Stop the loop and release the hardware in the safe state; publish the last status."""
        self.watch_timer.cancel()
        self.lifecycle.release(why)
        self._on_status()
