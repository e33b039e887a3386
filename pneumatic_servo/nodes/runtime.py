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
What every node shell shares: parameter declaration from specs, and a safe main loop.

Parameters: each `ParamSpec` becomes a declared parameter whose descriptor carries the
description, unit, range and read-only flag; then the values (defaults, overridden by a params
file or `-p`) are validated as a whole by the node's `ParamSet`. Changes at runtime go through
one `add_on_set_parameters_callback` (the only hook Humble has; Jazzy's pre/post-set callbacks
are not used): rclpy checks type, range and read-only first, then `ParamSet.propose` checks the
whole candidate configuration, so a set of parameters given together (the
`set_parameters_atomically` service, `ros2 param load`) applies together or not at all.

Shutdown: rclpy is initialised with `SignalHandlerOptions.NO` and SIGINT/SIGTERM only set a
flag, so the context is still valid when the node puts its valves in the safe state (rclpy's
own handler, since Humble, shuts the context down before any `except` runs). The executor is
spun in slices of 0.1 s so that the flag is seen promptly even when no message arrives.
"""

from __future__ import annotations

import gc
import signal
import sys
import threading
import traceback
from typing import Any, Callable, Sequence

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from pneumatic_servo.graph.params import ParamSet, ParamSpec
from pneumatic_servo.rt.scheduling import pin_cpu, set_realtime_priority

#: Executor slice (s): the longest a stop request waits to be noticed.
SPIN_SLICE = 0.1
#: sys.setswitchinterval while a control loop runs (s): its longest wait for the GIL.
SWITCH_INTERVAL = 1e-4


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """Return the rclpy descriptor of a spec: description with unit and range, read-only, range."""
    d = ParameterDescriptor(description=spec.descriptor_text(), read_only=spec.read_only)
    if spec.choices:
        d.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    if spec.kind is int and spec.low is not None and spec.high is not None:
        d.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high),
                                        step=1)]
    elif spec.kind is float and spec.low is not None and spec.high is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                     to_value=float(spec.high), step=0.0)]
    elif spec.range_note:
        d.additional_constraints = spec.range_note
    return d


def declare(node: Node, specs: Sequence[ParamSpec]) -> dict[str, Any]:
    """Declare the specs' parameters (those not declared yet); return their values."""
    values = {}
    for spec in specs:
        if node.has_parameter(spec.name):
            values[spec.name] = node.get_parameter(spec.name).value
        else:
            values[spec.name] = node.declare_parameter(spec.name, spec.default,
                                                       descriptor(spec)).value
    return values


def parameter_set(node: Node, specs: Sequence[ParamSpec], build: Callable[[dict], Any],
                  on_accept: Callable[[Any], None]) -> ParamSet:
    """
    Declare, validate the start values as a whole, and route runtime changes.

    `on_accept(config)` runs inside the parameter callback once a change is accepted (and may
    itself refuse by raising ValueError); a refusal returns the reason to the caller and
    leaves the running configuration as it was. Raises ValueError at start for a bad
    configuration (the node then exits with that message).
    """
    values = declare(node, specs)
    params = ParamSet(specs, build, values)

    def on_set(parameters) -> SetParametersResult:
        changes = {p.name: p.value for p in parameters if p.name in params.specs}
        if not changes:   # e.g. use_sim_time: not ours to judge
            return SetParametersResult(successful=True)
        proposal = params.propose(changes)
        if proposal.ok:
            try:
                on_accept(proposal.config)
            except ValueError as exc:
                reason = ' '.join(str(exc).split())
                node.get_logger().warning(f'refused {changes}: {reason}')
                return SetParametersResult(successful=False, reason=reason)
            params.commit(proposal)
            node.get_logger().info(f'accepted {changes}')
        else:
            node.get_logger().warning(f'refused {changes}: {proposal.reason}')
        return SetParametersResult(successful=proposal.ok, reason=proposal.reason)

    node.add_on_set_parameters_callback(on_set)
    return params


class Stoppable:
    """
    What `run` asks of a node: whether it is done, its exit code, and its safe state.

    A mixin (no constructor), so that a plain node (`SafeNode`) and a managed one
    (`nodes.managed.ManagedHardwareNode`, whose rclpy base initialises `Node` itself) share it.
    """

    #: Set to end the process (runtime.run's loop); `exit_code` is then its exit status.
    done = False
    exit_code = 0

    def make_safe(self, why: str) -> None:
        """Put what the node drives in its safe state; the context is still valid here."""


class SafeNode(Stoppable, Node):
    """A node that can be asked to stop, and that makes its outputs safe before it goes."""


def run(factory: Callable[[], Stoppable | Sequence[Stoppable]],
        args: Sequence[str] | None = None,
        after_safe: Callable[[], None] = lambda: None) -> int:
    """
    Initialise rclpy, spin the node(s) until stopped, make them safe, shut down; exit code.

    A factory may return several nodes (one process hosting the real-time graph): they share
    one executor; each is made safe in the order given (the hardware first) and the process
    ends when any of them is done. `after_safe` runs once every node is safe.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    reason = ['stopped']

    def on_signal(signum, _frame) -> None:
        reason[0] = signal.Signals(signum).name
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    nodes: list[Any] = []
    code = 0
    try:
        made = factory()
        nodes = [made] if isinstance(made, Stoppable) else list(made)
        executor = SingleThreadedExecutor()
        for node in nodes:
            executor.add_node(node)
        while rclpy.ok() and not stop.is_set() and not any(n.done for n in nodes):
            executor.spin_once(timeout_sec=SPIN_SLICE)
        code = max((n.exit_code for n in nodes), default=0)
        if any(n.done for n in nodes):
            reason[0] = 'finished'
    except (KeyboardInterrupt, ExternalShutdownException):
        reason[0] = 'shutdown'
    except Exception as exc:  # noqa: BLE001 - any failure: outputs safe, then exit 1
        reason[0] = f'{type(exc).__name__}: {exc}'
        if nodes:
            nodes[0].get_logger().error(f'{reason[0]}\n{traceback.format_exc()}')
        else:
            print(f'{exc}', file=sys.stderr)
        code = 1
    finally:
        for node in nodes:
            try:
                node.make_safe(reason[0])
            except Exception as exc:  # noqa: BLE001 - the others must still be made safe
                print(f'{node.get_name()}: make_safe failed: {exc}', file=sys.stderr)
                code = 1
        after_safe()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
        # the work is done: a second Ctrl-C (a terminal signals the launch and every node)
        # must not kill the interpreter while it exits, after Python restored SIG_DFL
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    return code


class LoopThread:
    """
    The control loop's own thread: `ControlLoop.run` until stopped, errors made safe.

    `on_error(exc)` runs in the loop's thread when the loop raises (the hardware node writes
    its safe state there); `on_end()` when it returns (a finite lockstep run). The interpreter's
    switch interval is lowered so that the loop waits at most that long for the GIL while the
    executor holds it (Python's default, 5 ms, is five periods), and
    the start-up heap (numba, scipy, rclpy: a full collection of it held the GIL for 200 ms
    here) is collected once and frozen out of the collector's reach before the loop starts.
    """

    def __init__(self, loop: Any, on_error: Callable[[BaseException], None],
                 on_end: Callable[[], None] = lambda: None, n: int | None = None,
                 priority: int = 0, cpu: int = -1):
        self.loop = loop
        self.priority = priority
        self.cpu = cpu
        #: What became of the priority request: '' (none asked), 'SCHED_FIFO 80', or why not;
        #: and of the CPU pinning ('any': none asked).
        self.scheduling = ''
        self.pinned = 'any'
        self._on_error = on_error
        self._on_end = on_end
        self._n = n
        self._stop = threading.Event()
        self.error: BaseException | None = None
        self.finished = False
        self._thread = threading.Thread(target=self._run, name='control_loop', daemon=True)

    def start(self, before: Callable[[], None] = lambda: None) -> None:
        """
        Start the loop; the calling thread (the executor's) runs just below its priority.

        `before` runs after the collection and right before the thread starts (the rig's
        start, which arms the card's watchdog that only the loop feeds); it may raise.
        """
        sys.setswitchinterval(SWITCH_INTERVAL)
        gc.collect()
        gc.freeze()
        if self.priority > 1:
            set_realtime_priority(self.priority - 1)
        before()
        self._thread.start()

    @property
    def started(self) -> bool:
        """Return True once start() was called."""
        return self._thread.ident is not None

    def stop(self, timeout: float = 1.0) -> None:
        """Ask the loop to stop after its current period and wait for it."""
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout)

    def _run(self) -> None:
        self.pinned = pin_cpu(self.cpu)
        if self.priority > 0:
            self.scheduling = set_realtime_priority(self.priority)
        try:
            self.loop.run(self._n, self._stop.is_set)
        except BaseException as exc:  # noqa: BLE001 - the loop's failure ends in the safe state
            self.error = exc
            self._on_error(exc)
            return
        self.finished = True
        self._on_end()
