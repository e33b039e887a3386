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
The record of one run in memory: what a loop produced, or what a bag holds.

Kept apart from the bag writer so that the runner, the metrics and the plots import without
rosbags; `pneumatic_servo.wire.bag` reads and writes it. A loop hands every sample to its
`Recorder`s: `Run` keeps it in memory (short runs, plots), `wire.bag.BagRecorder` writes it as it
comes, `experiment.evaluation.StreamingScorer` scores it on the way.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Optional, Protocol

import numpy as np

from pneumatic_servo.signals import Reference, Sample, Truth, ValveCommand
from pneumatic_servo.wire import interface as itf


class Recorder(Protocol):
    """What a closed loop hands each sample k to, and closes at the end of the run."""

    def record(self, sample: Sample, reference: Optional[Reference], command: ValveCommand,
               internals: Mapping[str, float], truth: Truth | None) -> None:
        """Take sample k, its reference (None while nothing plays), its command, the state."""

    def close(self) -> None:
        """End the run: everything recorded is complete."""


class RunError(ValueError):
    """A run that cannot be scored as it is (non-finite positions, say); says why."""


@dataclass
class Run:
    """One run in memory: what the runner produced, or what a bag holds."""

    samples: list[Sample] = field(default_factory=list)
    commands: list[ValveCommand] = field(default_factory=list)
    references: list[Reference] = field(default_factory=list)
    truths: list[Truth] = field(default_factory=list)
    controller: str = ''
    internals: list[dict[str, float]] = field(default_factory=list)
    metadata: dict[str, str] = field(default_factory=dict)
    #: The run's metrics (a RunMetrics), written as the `metrics` topic's final report.
    metrics: Any = None

    def record(self, sample: Sample, reference: Optional[Reference], command: ValveCommand,
               internals: Mapping[str, float], truth: Optional[Truth]) -> None:
        """Keep sample k and what came with it (a `Recorder`); not a period without reference."""
        if reference is None:
            return
        self.samples.append(sample)
        self.references.append(reference)
        self.commands.append(command)
        if truth is not None:
            self.truths.append(truth)
        self.internals.append(dict(internals))

    def close(self) -> None:
        """Do nothing: the run is complete in memory as soon as the last sample is recorded."""


def run_arrays(run: Run) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return (t, y, y_ref, valve commands n x 4) of a run, for the metrics."""
    # On the stamps' nanosecond grid, so a run in memory and the same run read from a bag agree.
    t = np.fromiter((itf.canonical_time(s.t) for s in run.samples), float, len(run.samples))
    y = np.fromiter((s.y for s in run.samples), float, len(run.samples))
    yr = np.fromiter((r.y for r in run.references), float, len(run.references))
    u = np.array(run.commands, dtype=bool).reshape(-1, 4)
    check_finite(y, yr)
    return t, y, yr, u


def check_finite(y: np.ndarray, y_ref: np.ndarray) -> None:
    """Raise RunError unless every position and reference is finite (a run that can be scored)."""
    if not (np.all(np.isfinite(y)) and np.all(np.isfinite(y_ref))):
        raise RunError('run holds non-finite positions')
