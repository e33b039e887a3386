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
Progress bars for the commands that run longer than a few seconds (tqdm).

A bar is drawn on stderr only when stderr is a terminal (tqdm's `disable=None`), so logs, pipes
and CI stay quiet, and only once the work has lasted `DELAY_S`, so short runs print nothing.
`RunProgress` is a `Recorder`: a simulated run advances its bar by simulated seconds.
"""

from __future__ import annotations

import sys
from typing import Mapping, Optional, TextIO

from tqdm import tqdm

from pneumatic_servo.signals import Reference, Sample, Truth, ValveCommand

#: [s] of work before a bar appears: the commands that finish sooner show none.
DELAY_S = 2.0
#: [s] between redraws at the most.
REDRAW_S = 0.1


class Progress:
    """A counted bar (runs, trials, fits) with the number that failed beside it."""

    def __init__(self, total: float, label: str, stream: TextIO | None = None,
                 unit: str = '') -> None:
        self.failed = 0
        self._bar = tqdm(total=total, desc=label, unit=unit or ' ' + label,
                         file=sys.stderr if stream is None else stream, disable=None,
                         delay=DELAY_S, mininterval=REDRAW_S, dynamic_ncols=True,
                         leave=False)

    def update(self, n: float = 1, failed: bool = False) -> None:
        """Count `n` more done (one failed if `failed`)."""
        if failed:
            self.failed += 1
            self._bar.set_postfix(failed=self.failed, refresh=False)
        self._bar.update(n)

    def close(self) -> None:
        """Remove the bar (the command prints its own summary)."""
        self._bar.close()


class RunProgress:
    """A `Recorder` that advances a bar by each simulated second of a run of known length."""

    def __init__(self, duration_s: float, samples_per_s: int, label: str = 'simulated',
                 stream: TextIO | None = None) -> None:
        self._bar = Progress(duration_s, label, stream, unit='s')
        self._per_s = max(1, samples_per_s)
        self._k = 0

    def record(self, sample: Sample, reference: Optional[Reference], command: ValveCommand,
               internals: Mapping[str, float], truth: Truth | None) -> None:
        """Count sample k; every simulated second moves the bar."""
        self._k += 1
        if self._k % self._per_s == 0:
            self._bar.update(1)

    def close(self) -> None:
        """End the run: the bar goes."""
        self._bar.close()
