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

#: Executor slice (s): the longest a stop request waits to be noticed.
SPIN_SLICE = 0.1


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


class SafeNode(Node):
    """A node that can be asked to stop, and that makes its outputs safe before it goes."""

    def __init__(self, name: str, **kwargs: Any):
        super().__init__(name, **kwargs)
        self.done = False
        self.exit_code = 0

    def make_safe(self, why: str) -> None:
        """Put what the node drives in its safe state; the context is still valid here."""


def run(factory: Callable[[], SafeNode], args: Sequence[str] | None = None) -> int:
    """Initialise rclpy, spin the node until stopped, make it safe, shut down; exit code."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    reason = ['stopped']

    def on_signal(signum, _frame) -> None:
        reason[0] = signal.Signals(signum).name
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    node: SafeNode | None = None
    code = 0
    try:
        node = factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not stop.is_set() and not node.done:
            executor.spin_once(timeout_sec=SPIN_SLICE)
        code = node.exit_code
        if node.done:
            reason[0] = 'finished'
    except (KeyboardInterrupt, ExternalShutdownException):
        reason[0] = 'shutdown'
    except Exception as exc:  # noqa: BLE001 - any failure: outputs safe, then exit 1
        reason[0] = f'{type(exc).__name__}: {exc}'
        if node is not None:
            node.get_logger().error(f'{reason[0]}\n{traceback.format_exc()}')
        else:
            print(f'{exc}', file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            try:
                node.make_safe(reason[0])
            finally:
                node.destroy_node()
        rclpy.try_shutdown()
        # the work is done: a second Ctrl-C (a terminal signals the launch and every node)
        # must not kill the interpreter while it exits, after Python restored SIG_DFL
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    return code
