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

import numpy as np

from pneumatic_servo.experiment.metrics import compute_metrics, RunMetrics
from pneumatic_servo.record import Run, run_arrays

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


def score_run(run: Run) -> RunMetrics:
    """Return the thesis metrics (5.2.3) of a run, steps found in its reference."""
    t, y, y_ref, u = run_arrays(run)
    return compute_metrics(t, y, y_ref, u, steps_from_reference(t, y, y_ref))
