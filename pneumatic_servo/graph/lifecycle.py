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
The managed (lifecycle) hardware node's states and transitions, without ROS.

The `daq` and `plant` nodes, distributed or hosted by the `realtime` executable, are ROS 2
managed nodes. This is their logic; the rclpy shell (`pneumatic_servo.nodes.managed`) maps it
onto `rclpy.lifecycle.LifecycleNode` and the `~/change_state` service. The steps:

- configure (unconfigured -> inactive): `Hardware.configure()` opens and checks the hardware
  (the rig's card, or the simulated plant), its outputs in the safe state;
- activate (inactive -> active): the loop starts once the `StartGate` opens (at once if the
  graph is connected already); until then the outputs stay safe;
- deactivate (active -> inactive): `release()` (loop stopped, outputs safe, hardware released)
  and `configure()` again, so that a later activate starts a fresh run;
- cleanup (inactive -> unconfigured) and shutdown (any -> finalized): `release()`.

A step that raises ends in the safe state: `release()`, state unconfigured, the reason kept for
the status and the log. The shell answers FAILURE when that is the state the transition began
in (configure) and ERROR otherwise (rcl's error processing then ends in unconfigured too).
Only the active state with the loop running drives the outputs.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
from typing import Optional, Protocol

from pneumatic_servo.errors import one_line
from pneumatic_servo.graph.lockstep import StartGate


class State(str, enum.Enum):
    """The primary states of a ROS 2 managed node (labels as `ros2 lifecycle get` prints)."""

    UNCONFIGURED = 'unconfigured'
    INACTIVE = 'inactive'
    ACTIVE = 'active'
    FINALIZED = 'finalized'


#: transition label -> {state it starts from: state it ends in}, as the ROS 2 lifecycle
#: (rcl_lifecycle's default state machine) defines them; any other request is refused.
TRANSITIONS: dict[str, dict[State, State]] = {
    'configure': {State.UNCONFIGURED: State.INACTIVE},
    'cleanup': {State.INACTIVE: State.UNCONFIGURED},
    'activate': {State.INACTIVE: State.ACTIVE},
    'deactivate': {State.ACTIVE: State.INACTIVE},
    'shutdown': {State.UNCONFIGURED: State.FINALIZED, State.INACTIVE: State.FINALIZED,
                 State.ACTIVE: State.FINALIZED},
}


class Hardware(Protocol):
    """What a managed hardware node drives; `configure` and `start` raise with the reason."""

    def configure(self) -> str:
        """Open and check the hardware, outputs safe; return a one-line summary."""

    def start(self) -> str:
        """Start the loop; return a one-line summary."""

    def release(self, why: str) -> None:
        """Stop the loop, outputs to the safe state, release the hardware; never raises."""


@dataclass(frozen=True)
class Outcome:
    """What a transition (or a deferred start) did: success, the state after, and why."""

    ok: bool
    state: State
    reason: str
    #: 'success', 'failure' (back where it began) or 'error' (rcl's TransitionCallbackReturn).
    result: str


def _why(exc: BaseException) -> str:
    """Return an exception's message on one line; the type too where it is not a refusal."""
    if isinstance(exc, (RuntimeError, ValueError)):
        return one_line(exc)
    return one_line(f'{type(exc).__name__}: {exc}')


def allowed(transition: str, state: State) -> bool:
    """Return True if `transition` may be requested in `state`."""
    return state in TRANSITIONS.get(transition, {})


class Lifecycle:
    """The state of one managed hardware node, its transitions and its deferred start."""

    def __init__(self, hardware: Hardware, gate: StartGate):
        self.hardware = hardware
        self.gate = gate
        self.state = State.UNCONFIGURED
        #: True while the loop runs (active, gate open, started).
        self.running = False
        #: A start that failed in the active state (the shell then deactivates or ends).
        self.failed = False
        #: The last failed step's reason ('' after a success), the last successful summary.
        self.error = ''
        self.note = ''

    @property
    def outputs_live(self) -> bool:
        """Return True if the loop drives the outputs (only then are they not held safe)."""
        return self.state is State.ACTIVE and self.running

    def request(self, transition: str,
                graph: Optional[tuple[int, int, float]] = None) -> Outcome:
        """
        Run a transition; `graph` = (sample subscribers, command publishers, steady time).

        With `graph`, an activate whose gate is open starts the loop within the transition
        (a start that fails fails the activate).
        """
        began = self.state
        if not allowed(transition, began):
            return Outcome(False, began, f'{transition} is not allowed in the {began.value} '
                           'state', 'failure')
        goal = TRANSITIONS[transition][began]
        try:
            note = self._step(transition, graph)
        except Exception as exc:  # noqa: BLE001 - every failure ends in the safe state
            return self._fail(began, f'{transition} failed: {_why(exc)}')
        self.state, self.error = goal, ''
        self.note = note
        if goal is not State.ACTIVE:
            self.failed = False
        return Outcome(True, goal, note, 'success')

    def _step(self, transition: str, graph: Optional[tuple[int, int, float]]) -> str:
        hw = self.hardware
        if transition == 'configure':
            return hw.configure()
        if transition == 'activate':
            self.gate.reset()
            self.failed = False
            self.state = State.ACTIVE
            try:
                started = self._poll(graph) if graph is not None else None
            except BaseException:
                self.state = State.INACTIVE
                raise
            return started or f'active; {self.waiting()}'
        hw.release(transition)
        self.running = False
        if transition == 'deactivate':
            return f'loop stopped, outputs safe; configured afresh: {hw.configure()}'
        return 'outputs safe, hardware released'

    def _fail(self, began: State, reason: str) -> Outcome:
        self.release(reason)
        self.state, self.error = State.UNCONFIGURED, reason
        return Outcome(False, State.UNCONFIGURED, reason,
                       'failure' if began is State.UNCONFIGURED else 'error')

    def _poll(self, graph: tuple[int, int, float]) -> Optional[str]:
        if self.state is not State.ACTIVE or self.running or self.failed:
            return None
        if not self.gate.update(*graph):
            return None
        note = self.hardware.start()
        self.running = True
        return note

    def poll(self, n_subscribers: int, n_command_publishers: int, now: float
             ) -> Optional[Outcome]:
        """
        Start the loop if active and the graph is connected; the outcome of a start, or None.

        A start that fails releases the hardware (safe state) and stays `failed` in the active
        state: the shell deactivates (configure again) or ends the node.
        """
        try:
            note = self._poll((n_subscribers, n_command_publishers, now))
        except Exception as exc:  # noqa: BLE001 - the start failed: safe state, say why
            reason = f'the loop did not start: {_why(exc)}'
            self.release(reason)
            self.failed, self.error = True, reason
            return Outcome(False, self.state, reason, 'error')
        return None if note is None else Outcome(True, self.state, note, 'success')

    def release(self, why: str) -> None:
        """Stop the loop and release the hardware, outputs safe (the node's make_safe)."""
        self.running = False
        self.hardware.release(why)

    def waiting(self) -> str:
        """Return what the loop waits for before its first sample."""
        return f'the loop starts with {self.gate.describe()}'

    def describe(self) -> str:
        """Return the state as the status reports it: 'active, running', or what is missing."""
        if self.state is State.ACTIVE:
            if self.running:
                return 'active, running'
            return 'active, start failed' if self.failed else f'active, {self.waiting()}'
        return self.state.value


__all__ = ['allowed', 'Hardware', 'Lifecycle', 'Outcome', 'State', 'TRANSITIONS']
