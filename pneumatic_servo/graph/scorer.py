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
The metrics node's logic: cut the stream of periods into plays and score each while it runs.

Fed with the trajectory's `Status` (start, steps, duration) and with periods (stamp, sample,
reference, command) in stamp order, it yields reports: the running RMSE and SPS every
`report_every` samples, each step's SSE, ts and OS as soon as the step is over, and the final
report when the play has ended (or was restarted). The numbers are those of `pneumatic-servo
evaluate` on a bag of the same run: the same `MetricsTracker`. Periods may arrive before the
status that starts them (another topic): up to `EARLY` of them are kept.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Optional

from pneumatic_servo.experiment.metrics import MetricsTracker, RunMetrics, SETTLE_BAND
from pneumatic_servo.loop.reference import State, Status
from pneumatic_servo.signals import Reference, Sample, ValveCommand
from pneumatic_servo.wire import interface as itf

#: Periods kept while no play covers them (they may precede its status).
EARLY = 1000


@dataclass(frozen=True)
class Report:
    """One metrics message: its time (s), key/values (SI, None = N/A) and a message."""

    t: float
    values: dict[str, Optional[float]]
    message: str = ''
    #: The finished play's metrics (final reports only).
    result: Optional[RunMetrics] = None
    trajectory: str = ''
    samples: int = 0
    why: str = ''
    error: str = field(default='')


class RunScorer:
    """
    Scores the plays of a stream of periods, one MetricsTracker per play.

    A play ends at its last sample. `end_on_status` also ends it when the trajectory's status
    says so, for a stream that may never bring the last periods (the distributed form, whose
    last samples may go unanswered); a complete, ordered stream that lags the status (the
    hosted ring reader) must not, or its last periods would be left out.
    """

    def __init__(self, settle_band: float = SETTLE_BAND, report_every: int = 100,
                 end_on_status: bool = True):
        self.settle_band = settle_band
        self.report_every = report_every
        self.end_on_status = end_on_status
        self.status: Optional[Status] = None
        self.tracker: Optional[MetricsTracker] = None
        self._end_ns = 0
        self._last_ns = 0
        self._dt_ns = 0
        self._finished = False
        self._early: deque[tuple[int, Sample, Reference, ValveCommand]] = deque(maxlen=EARLY)

    def on_status(self, status: Status) -> list[Report]:
        """Take the trajectory's status; a new play (another start) begins scoring."""
        if status.state is State.WAITING:
            return []
        new = self.status is None or status.start_ns != self.status.start_ns or \
            status.generation != self.status.generation
        self.status = status
        if not new:
            # the play has ended (the trajectory node saw its last sample): whatever was paired
            # is the play, even if its last periods were never answered (distributed form)
            if status.state is State.ENDED and self.end_on_status and \
                    self.tracker is not None and not self._finished and self.tracker.n >= 2:
                return self._finish('ended')
            return []
        out = []
        if self.tracker is not None and not self._finished and self.tracker.n >= 2:
            out.extend(self._finish('restarted'))
        self.tracker = MetricsTracker(status.steps, settle_band=self.settle_band)
        self._end_ns = status.start_ns + itf.to_nanoseconds(status.duration)
        self._finished = False
        self._last_ns = self._dt_ns = 0
        early = [e for e in self._early if e[0] >= status.start_ns]
        self._early.clear()
        for ns, sample, ref, u in early:
            out.extend(self._add(ns, sample, ref, u))
        return out

    def add(self, ns: int, sample: Sample, ref: Reference, u: ValveCommand) -> list[Report]:
        """Take one period (stamp ns); return the reports it completes."""
        if self.tracker is None or self.status is None or ns < self.status.start_ns:
            self._early.append((ns, sample, ref, u))
            return []
        return self._add(ns, sample, ref, u)

    def _add(self, ns: int, sample: Sample, ref: Reference, u: ValveCommand) -> list[Report]:
        if self._finished or self.tracker is None:
            return []
        if self._last_ns:
            self._dt_ns = ns - self._last_ns
        self._last_ns = ns
        if ns >= self._end_ns:   # past the play (the trajectory holds its last position)
            return self._finish('ended')
        out = []
        try:
            steps = self.tracker.add(sample.t, sample.y, ref.y, u)
        except ValueError as exc:   # periods were lost (a recording queue overflowed, say)
            self._finished = True
            label = self.status.trajectory if self.status is not None else 'run'
            return [Report(sample.t, {}, trajectory=label, samples=self.tracker.n,
                           why='not scored', error=str(exc))]
        for step in steps:
            i = len(self.tracker.completed_steps) - 1
            out.append(Report(sample.t, itf.step_report(i, step)))
        if self.tracker.n % self.report_every == 0:
            out.append(Report(sample.t, {'rmse_m': self.tracker.rmse,
                                         'sps_hz': self.tracker.sps}))
        if self._dt_ns and ns + self._dt_ns >= self._end_ns:   # the play's last sample
            out.extend(self._finish('ended'))
        return out

    def _finish(self, why: str) -> list[Report]:
        self._finished = True
        assert self.tracker is not None
        label = self.status.trajectory if self.status is not None else 'run'
        n = self.tracker.n
        try:
            result: RunMetrics = self.tracker.finish()
        except ValueError as exc:
            return [Report(self._last_ns * 1e-9, {}, trajectory=label, samples=n, why=why,
                           error=str(exc))]
        return [Report(self._last_ns * 1e-9, itf.final_report(result),
                       message=f'final ({n} samples)', result=result, trajectory=label,
                       samples=n, why=why)]
