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
Recording off the critical path: what a period is, how it is forwarded, how timing is kept.

The real-time process writes each period into a shared-memory ring (`pneumatic_servo.rt`);
the host reads them in batches and hands each batch to the metrics scorer and to a `Forwarder`
that sends it to the process that publishes the topics (publishing in rclpy holds the
interpreter's lock through serialisation and the DDS write). Histogram keeps whole-run
percentiles of a timing signal in constant memory and O(1) per value.
"""

from __future__ import annotations

import math
import time
from typing import Callable, Mapping, Optional

from pneumatic_servo.signals import Reference, Sample, Truth, ValveCommand

#: One period as recorded: sample, reference (None while nothing plays), command, internals,
#: truth (None on a rig).
Period = tuple[Sample, Optional[Reference], ValveCommand, Mapping[str, float], Optional[Truth]]
#: A period as forwarded: the period, the name of the controller that answered it, and whether
#: its reference belongs to the play being recorded.
Forwarded = tuple[Sample, Optional[Reference], ValveCommand, Mapping[str, float],
                  Optional[Truth], str, bool]


class Forwarder:
    """
    Sends each batch of periods to another process, one message a batch (the host's reader).

    Each period comes with the name of the controller that answered it and whether its
    reference belongs to the play being recorded (`Forwarded`, as `rt.periods` reads them).
    `send` may block while the other process is slow (the reader waits, the loop does not: its
    ring keeps taking periods and the oldest are lost, counted). The first failure to send (the
    other process is gone) is reported once through `on_fail`; nothing is sent after it, and
    the periods not sent are counted in `lost`.
    """

    def __init__(self, send: Callable[[list[Forwarded]], None],
                 on_fail: Callable[[BaseException], None],
                 clock: Callable[[], float] = time.monotonic):
        self._send = send
        self._on_fail = on_fail
        self._clock = clock
        self._sending_since = math.nan
        self.sent = 0
        self.lost = 0
        self.failed: Optional[BaseException] = None

    def __call__(self, periods: list[Forwarded]) -> None:
        """Send one batch (the reader's thread)."""
        if self.failed is None:
            self._sending_since = self._clock()
            try:
                self._send(periods)
            except (OSError, EOFError, ValueError) as exc:   # a closed or broken connection
                self.failed = exc
                self._on_fail(exc)
            except Exception:   # a batch that cannot be sent (pickled): lost, the reader logs it
                self.lost += len(periods)
                raise
            else:
                self.sent += len(periods)
                return
            finally:
                self._sending_since = math.nan
        self.lost += len(periods)

    def blocked_for(self) -> float:
        """Return how long the send under way has waited (s; 0 when none is): a hung reader."""
        since = self._sending_since
        return 0.0 if math.isnan(since) else max(0.0, self._clock() - since)


class Histogram:
    """
    Whole-run percentiles of a non-negative signal (s) in fixed bins of `resolution`.

    Values above `limit` fall in one overflow bin; the maximum is kept exactly.
    """

    def __init__(self, resolution: float = 1e-5, limit: float = 0.1):
        self.resolution = float(resolution)
        self._bins = [0] * (int(math.ceil(limit / resolution)) + 1)
        self.count = 0
        self.max = math.nan

    def add(self, value: float) -> None:
        """Count one value."""
        if not math.isfinite(value):
            return
        i = min(int(max(value, 0.0) / self.resolution), len(self._bins) - 1)
        self._bins[i] += 1
        self.count += 1
        if not value <= self.max:
            self.max = value

    def percentile(self, q: float) -> float:
        """Return the upper edge of the bin holding the q-th percentile q (NaN if empty)."""
        if self.count == 0:
            return math.nan
        rank = max(1, math.ceil(q / 100.0 * self.count))
        seen = 0
        for i, n in enumerate(self._bins):
            seen += n
            if seen >= rank:
                return min((i + 1) * self.resolution, self.max)
        return self.max

    def summary(self, prefix: str, scale: float = 1.0) -> dict[str, float]:
        """Return {prefix_p50, prefix_p99, prefix_max} scaled (1e3 for ms)."""
        return {f'{prefix}_p50': self.percentile(50.0) * scale,
                f'{prefix}_p99': self.percentile(99.0) * scale,
                f'{prefix}_max': self.max * scale}
