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

A thin shell over `pneumatic_servo.graph.scorer.RunScorer`, fed with the trajectory's plays (the
latched `trajectory` topic) and the periods: hosted (`realtime` executable) straight from the
host's reader of the real-time process's ring, distributed from `sample`, `reference` and
`valve_command` paired by stamp. Publishes on `metrics` (latched DiagnosticArray) the running
RMSE and SPS every `report_every` samples and each step's SSE, ts and OS as soon as the step is
over; logs the thesis table when the play has ended. The numbers are those of `pneumatic-servo
evaluate` on a bag of the same run.
"""

from __future__ import annotations

import threading
from typing import Any

from pneumatic_servo.experiment.table import format_table
from pneumatic_servo.graph.lockstep import StampMatcher
from pneumatic_servo.graph.node_params import build_metrics_config, metrics_specs, MetricsConfig
from pneumatic_servo.graph.scorer import Report, RunScorer
from pneumatic_servo.loop.recording import Period
from pneumatic_servo.loop.reference import decode_status
from pneumatic_servo.nodes.messages import MESSAGES, QOS_DATA, QOS_LATCHED, stamp_ns
from pneumatic_servo.nodes.runtime import parameter_set, run, SafeNode
from pneumatic_servo.wire import interface as itf


class MetricsNode(SafeNode):
    """Thin shell over `RunScorer`; `hosted` takes the periods from the host's ring reader."""

    def __init__(self, hosted: bool = False, **kwargs: Any):
        super().__init__('metrics', **kwargs)
        self.params = parameter_set(self, metrics_specs(), build_metrics_config,
                                    self._on_accept)
        self.cfg: MetricsConfig = self.params.config
        # hosted: every period comes, in order, from the ring reader, which may lag the
        # trajectory's status; the play ends at its own last sample
        self.scorer = RunScorer(self.cfg.settle_band, self.cfg.report_every,
                                end_on_status=not hosted)
        self._lock = threading.Lock()   # hosted: periods and statuses come from two threads
        m = MESSAGES
        self.pub = self.create_publisher(m.DiagnosticArray, itf.TOPIC_METRICS, QOS_LATCHED)
        self.create_subscription(m.DiagnosticArray, itf.TOPIC_TRAJECTORY, self._on_status,
                                 QOS_LATCHED)
        if not hosted:
            self.matcher = StampMatcher(('sample', 'reference', 'command'))
            sub = self.create_subscription
            sub(m.DynamicJointState, itf.TOPIC_SAMPLE,
                lambda msg: self._put('sample', stamp_ns(msg), itf.decode_sample(msg)), QOS_DATA)
            sub(m.DynamicJointState, itf.TOPIC_REFERENCE,
                lambda msg: self._put('reference', stamp_ns(msg), itf.decode_reference(msg)),
                QOS_DATA)
            sub(m.DynamicJointState, itf.TOPIC_VALVE_COMMAND,
                lambda msg: self._put('command', stamp_ns(msg), itf.decode_command(msg)[1]),
                QOS_DATA)
        self.get_logger().info('waiting for the trajectory to start')

    def _on_accept(self, config: MetricsConfig) -> None:
        self.cfg = config
        self.scorer.settle_band = config.settle_band
        self.scorer.report_every = config.report_every

    def _on_status(self, msg) -> None:
        status = decode_status(msg)
        if status is not None:
            with self._lock:
                reports = self.scorer.on_status(status)
            self._publish(reports)

    def consume(self, periods: list[Period]) -> None:
        """Hosted: score a batch of the loop's periods (the host's ring reader)."""
        for sample, ref, u, *_ in periods:
            if ref is not None:
                with self._lock:
                    reports = self.scorer.add(itf.to_nanoseconds(sample.t), sample, ref, u)
                self._publish(reports)

    def _put(self, stream: str, ns: int, value) -> None:
        parts = self.matcher.put(stream, ns, value)
        if parts is not None:
            self._publish(self.scorer.add(ns, *parts))

    def _publish(self, reports: list[Report]) -> None:
        for r in reports:
            if r.error:
                self.get_logger().warning(f'trajectory {r.why} after {r.samples} samples: no '
                                          f'metrics ({r.error})')
                continue
            self.pub.publish(itf.encode_metrics(MESSAGES, r.t, r.values, message=r.message))
            if r.result is not None:
                self.get_logger().info(f'trajectory {r.why} after {r.samples} samples:\n'
                                       + format_table([(r.trajectory, r.result)]))


def main(args=None) -> int:
    """Entry point of `ros2 run pneumatic_servo metrics`."""
    return run(MetricsNode, args)
