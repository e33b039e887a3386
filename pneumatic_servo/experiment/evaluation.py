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
Scoring a recorded run: the thesis metrics from the signals alone, bag or memory alike.

The steps are found in the recorded reference, not taken from a trajectory object, so that a
bag recorded from the node graph is scored exactly like the runner's own run.
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from pneumatic_servo.experiment.metrics import compute_metrics, MetricsTracker, RunMetrics
from pneumatic_servo.record import Run, run_arrays, RunError
from pneumatic_servo.signals import Reference, Sample, Truth, ValveCommand
from pneumatic_servo.wire import interface as itf

#: A reference that moves by at least this much between two samples (1 mm in 1 ms, i.e. 1 m/s,
#: beyond any smooth reference the rig can follow) is a setpoint step.
MIN_STEP = 1e-3


def steps_from_reference(t: np.ndarray, y: np.ndarray, y_ref: np.ndarray,
                         min_step: float = MIN_STEP) -> tuple[tuple[float, float], ...]:
    """
    Return the (t_step, target) of every setpoint step in a recorded run.

    A step is a jump of the reference by >= `min_step` between consecutive samples; the start of
    the run is a step too when the piston starts >= `min_step` away from the first reference
    (the thesis multistep starts at rest at 222 mm with the reference at 422 mm).
    """
    jumps = np.flatnonzero(np.abs(np.diff(y_ref)) >= min_step) + 1
    steps = [(float(t[k]), float(y_ref[k])) for k in jumps]
    if len(t) and abs(float(y_ref[0]) - float(y[0])) >= min_step:
        steps.insert(0, (float(t[0]), float(y_ref[0])))
    return tuple(steps)


def score_arrays(t: np.ndarray, y: np.ndarray, y_ref: np.ndarray,
                 u: np.ndarray) -> RunMetrics:
    """Return the thesis metrics (5.2.3) of a run's arrays, steps found in its reference."""
    return compute_metrics(t, y, y_ref, u, steps_from_reference(t, y, y_ref))


def score_run(run: Run) -> RunMetrics:
    """Return the thesis metrics (5.2.3) of a run, steps found in its reference."""
    return score_arrays(*run_arrays(run))


class StreamingScorer:
    """
    A `Recorder` that scores a run as it comes: the same metrics as `score_run`, flat memory.

    Steps are found in the reference as `steps_from_reference` finds them, one sample at a
    time. A run that cannot be scored (non-finite positions, say) is not an error while
    recording, so that the rest of the run is still recorded; `metrics` then raises RunError.
    """

    def __init__(self, min_step: float = MIN_STEP) -> None:
        self._min_step = min_step
        self._tracker = MetricsTracker()
        self._previous: float | None = None
        self._error = ''
        self._metrics: RunMetrics | None = None

    def record(self, sample: Sample, reference: Reference, command: ValveCommand,
               internals: Mapping[str, float], truth: Truth | None) -> None:
        """Score sample k against its reference (a `Recorder`)."""
        if self._error:
            return
        t, y, y_ref = itf.canonical_time(sample.t), sample.y, reference.y
        if not (math.isfinite(y) and math.isfinite(y_ref)):
            self._error = 'run holds non-finite positions'
            return
        jump = abs(y_ref - (y if self._previous is None else self._previous))
        self._previous = y_ref
        try:
            if jump >= self._min_step:
                self._tracker.add_step(t, y_ref)
            self._tracker.add(t, y, y_ref, command)
        except ValueError as exc:
            self._error = str(exc)

    def close(self) -> None:
        """Compute the final metrics (or keep why they cannot be)."""
        if self._metrics is None and not self._error:
            try:
                self._metrics = self._tracker.finish()
            except ValueError as exc:
                self._error = str(exc)

    @property
    def metrics(self) -> RunMetrics:
        """Return the run's metrics; raise RunError saying why a run cannot be scored."""
        self.close()
        if self._metrics is None:
            raise RunError(self._error)
        return self._metrics
