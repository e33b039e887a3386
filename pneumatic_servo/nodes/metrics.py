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
The `metrics` node: the thesis metrics (5.2.3) of the run, while it runs.

Follows `sample`, `reference` and `valve_command` (paired by stamp) and the trajectory node's
status on /diagnostics (start, steps, end). Publishes on `metrics` (latched DiagnosticArray)
the running RMSE and SPS every `report_every` samples and each step's SSE, ts and OS as soon as
the step is over; logs the thesis table when the trajectory has ended. The numbers are those of
`pneumatic-servo evaluate` on a bag of the same run (the same MetricsTracker code).
"""

from __future__ import annotations

from collections import deque
from typing import Any

from pneumatic_servo.experiment.cli import format_table
from pneumatic_servo.experiment.metrics import MetricsTracker, RunMetrics
from pneumatic_servo.graph.lockstep import StampMatcher
from pneumatic_servo.graph.params import build_metrics_config, metrics_specs, MetricsConfig
from pneumatic_servo.loop.reference import decode_status, State, Status
from pneumatic_servo.nodes.messages import MESSAGES, QOS_DATA, QOS_LATCHED, stamp_ns
from pneumatic_servo.nodes.runtime import parameter_set, run, SafeNode
from pneumatic_servo.wire import interface as itf

#: Paired samples kept while no trajectory start is known (they may precede its status).
EARLY = 1000


class MetricsNode(SafeNode):
    """Thin shell over `MetricsTracker`."""

    def __init__(self, **kwargs: Any):
        super().__init__('metrics', **kwargs)
        self.params = parameter_set(self, metrics_specs(), build_metrics_config,
                                    self._on_accept)
        self.cfg: MetricsConfig = self.params.config
        self.matcher = StampMatcher(('sample', 'reference', 'command'))
        self.status: Status | None = None
        self.tracker: MetricsTracker | None = None
        self._end_ns = 0
        self._last_ns = 0
        self._dt_ns = 0
        self._finished = False
        self._early: deque[tuple[int, tuple]] = deque(maxlen=EARLY)
        m = MESSAGES
        self.pub = self.create_publisher(m.DiagnosticArray, itf.TOPIC_METRICS, QOS_LATCHED)
        self.create_subscription(m.DynamicJointState, itf.TOPIC_SAMPLE, self._on_sample,
                                 QOS_DATA)
        self.create_subscription(m.DynamicJointState, itf.TOPIC_REFERENCE, self._on_reference,
                                 QOS_DATA)
        self.create_subscription(m.DynamicJointState, itf.TOPIC_VALVE_COMMAND,
                                 self._on_command, QOS_DATA)
        self.create_subscription(m.DiagnosticArray, itf.TOPIC_DIAGNOSTICS, self._on_status,
                                 QOS_LATCHED)
        self.get_logger().info('waiting for the trajectory to start')

    def _on_accept(self, config: MetricsConfig) -> None:
        self.cfg = config

    # -- the trajectory's start and end -----------------------------------------------------
    def _on_status(self, msg) -> None:
        status = decode_status(msg)
        if status is None or status.state is State.WAITING:
            return
        new = self.status is None or status.start_ns != self.status.start_ns
        self.status = status
        if new:
            self._begin(status)

    def _begin(self, status: Status) -> None:
        if self.tracker is not None and not self._finished and self.tracker.n >= 2:
            self._finish('restarted')
        self.tracker = MetricsTracker(status.steps, settle_band=self.cfg.settle_band)
        self._end_ns = status.start_ns + itf.to_nanoseconds(status.duration)
        self._finished = False
        self._last_ns = self._dt_ns = 0
        self.get_logger().info(f'{status.trajectory} started at t = {status.start_ns * 1e-9:.3f}'
                               f' s: {len(status.steps)} step(s) over {status.duration:g} s')
        # the first samples may have been paired before the status arrived (another topic)
        early = [e for e in self._early if e[0] >= status.start_ns]
        self._early.clear()
        for ns, parts in early:
            self._add(ns, parts)

    # -- the signals -------------------------------------------------------------------------
    def _on_sample(self, msg) -> None:
        self._put('sample', stamp_ns(msg), itf.decode_sample(msg))

    def _on_reference(self, msg) -> None:
        self._put('reference', stamp_ns(msg), itf.decode_reference(msg))

    def _on_command(self, msg) -> None:
        _, u = itf.decode_command(msg)
        self._put('command', stamp_ns(msg), u)

    def _put(self, stream: str, ns: int, value) -> None:
        parts = self.matcher.put(stream, ns, value)
        if parts is None:
            return
        if self.tracker is None or ns < self.status.start_ns:
            self._early.append((ns, parts))
            return
        self._add(ns, parts)

    def _add(self, ns: int, parts: tuple) -> None:
        if self._finished:
            return
        sample, ref, u = parts
        if self._last_ns:
            self._dt_ns = ns - self._last_ns
        self._last_ns = ns
        if ns >= self._end_ns:   # past the run (the trajectory holds its last position)
            self._finish('ended')
            return
        for step in self.tracker.add(sample.t, sample.y, ref.y, u):
            i = len(self.tracker.completed_steps) - 1
            self._publish(sample.t, itf.step_report(i, step))
        if self.tracker.n % self.cfg.report_every == 0:
            self._publish(sample.t, {'rmse_m': self.tracker.rmse, 'sps_hz': self.tracker.sps})
        if self._dt_ns and ns + self._dt_ns >= self._end_ns:   # the run's last sample
            self._finish('ended')

    def _publish(self, t: float, values: dict[str, float | None], message: str = '') -> None:
        self.pub.publish(itf.encode_metrics(MESSAGES, t, values, message=message))

    def _finish(self, why: str) -> None:
        self._finished = True
        try:
            result: RunMetrics = self.tracker.finish()
        except ValueError as exc:
            self.get_logger().warning(f'trajectory {why} after {self.tracker.n} samples: no '
                                      f'metrics ({exc})')
            return
        self._publish(self._last_ns * 1e-9, itf.final_report(result),
                      message=f'final ({self.tracker.n} samples)')
        label = self.status.trajectory if self.status is not None else 'run'
        self.get_logger().info(f'trajectory {why} after {self.tracker.n} samples:\n'
                               + format_table([(label, result)]))


def main(args=None) -> int:
    """Entry point of `ros2 run pneumatic_servo metrics`."""
    return run(MetricsNode, args)
