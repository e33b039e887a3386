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
Recording off the critical path: the loop enqueues, a thread drains, a process publishes.

`QueueRecorder.record` is what the control loop calls each period: it appends one tuple to a
bounded deque (no lock: deque.append is atomic) and returns. A drain thread (`Drain`) takes the
periods out in batches and hands each batch to the consumers (the metrics scorer, and a
`Forwarder` that sends it to the process that publishes the topics: publishing in rclpy holds
the interpreter's lock through serialisation and the DDS write, which here cost the loop a
tenth of its periods). A consumer that falls behind makes the queue overflow: the oldest
periods are dropped and counted, the loop never waits. Histogram keeps whole-run percentiles
of a timing signal in constant memory and O(1) per value.
"""

from __future__ import annotations

import collections
import math
import os
import threading
import time
from typing import Callable, Iterable, Mapping, Optional

from pneumatic_servo.signals import Reference, Sample, Truth, ValveCommand

#: One period as recorded: sample, reference (None while nothing plays), command, internals,
#: truth (None on a rig).
Period = tuple[Sample, Optional[Reference], ValveCommand, Mapping[str, float], Optional[Truth]]
#: A period as forwarded: the period, the name of the controller that answered it, and whether
#: its reference belongs to the play being recorded.
Forwarded = tuple[Sample, Optional[Reference], ValveCommand, Mapping[str, float],
                  Optional[Truth], str, bool]


class QueueRecorder:
    """A bounded queue of periods; the oldest is dropped (and counted) when it is full."""

    def __init__(self, capacity: int = 2000):
        if capacity < 1:
            raise ValueError(f'queue capacity = {capacity} must be >= 1')
        self.capacity = int(capacity)
        self._queue: collections.deque[Period] = collections.deque()
        self._wake = threading.Event()
        self.recorded = 0
        self.dropped = 0

    def record(self, sample: Sample, reference: Optional[Reference], command: ValveCommand,
               internals: Mapping[str, float], truth: Optional[Truth]) -> None:
        """Enqueue one period (the loop's thread); never blocks."""
        queue = self._queue
        if len(queue) >= self.capacity:
            queue.popleft()
            self.dropped += 1
        queue.append((sample, reference, command, dict(internals), truth))
        self.recorded += 1
        self._wake.set()

    def close(self) -> None:
        """Do nothing: the drain hands on what is queued when it stops."""

    def take(self, timeout: float) -> list[Period]:
        """Return the queued periods in order (waiting up to timeout s for the first)."""
        if not self._queue:
            self._wake.wait(timeout)
        self._wake.clear()
        out = []
        queue = self._queue
        while queue:
            out.append(queue.popleft())
        return out

    def wake(self) -> None:
        """Wake a waiting `take` (to stop a drain)."""
        self._wake.set()

    def __len__(self) -> int:
        """Return the periods waiting to be drained."""
        return len(self._queue)


class Drain:
    """A daemon thread that hands every queued period to each consumer, in order, in batches."""

    def __init__(self, queue: QueueRecorder,
                 consumers: Iterable[Callable[[list[Period]], None]],
                 on_error: Callable[[BaseException], None], name: str = 'recording'):
        self.queue = queue
        self.consumers = list(consumers)
        self._on_error = on_error
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._priority = 0

    def start(self) -> None:
        """Start draining."""
        self._thread.start()

    def set_priority(self, priority: int) -> None:
        """Run the thread at SCHED_FIFO `priority` from its next batch on (Linux; best effort)."""
        self._priority = priority

    def stop(self, timeout: float = 2.0) -> None:
        """Drain what is queued, then end the thread (waiting up to `timeout` s)."""
        self._stop.set()
        self.queue.wake()
        if self._thread.is_alive():
            self._thread.join(timeout)

    @property
    def alive(self) -> bool:
        """Return True while the thread runs (after stop: a consumer is still blocked)."""
        return self._thread.is_alive()

    def _run(self) -> None:
        applied = 0
        while True:
            if self._priority != applied:
                applied = self._priority
                try:
                    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(applied))
                except (AttributeError, OSError):
                    pass   # the loop's status reports whether real-time scheduling was had
            stopping = self._stop.is_set()
            periods = self.queue.take(0.05)
            if periods:
                for consume in self.consumers:
                    try:
                        consume(periods)
                    except Exception as exc:  # noqa: BLE001 - a bad consumer must not stop others
                        self._on_error(exc)
            if stopping:
                return


class Forwarder:
    """
    A drain consumer that sends each batch of periods to another process, one message a batch.

    Each period goes with what only this process knows: `controller_at(t)`, the name of the
    controller that answered the sample taken at t, and `in_play(ref)`, whether its reference
    belongs to the play being recorded. `send` may block while the other process is slow (the
    drain waits, the loop does not: its queue keeps taking periods and drops the oldest). The
    first failure to send (the other process is gone) is reported once through `on_fail`;
    nothing is sent after it, and the periods not sent are counted in `lost`.
    """

    def __init__(self, send: Callable[[list[Forwarded]], None],
                 controller_at: Callable[[float], str],
                 in_play: Callable[[Reference], bool],
                 on_fail: Callable[[BaseException], None],
                 clock: Callable[[], float] = time.monotonic):
        self._send = send
        self._controller_at = controller_at
        self._in_play = in_play
        self._on_fail = on_fail
        self._clock = clock
        self._sending_since = math.nan
        self.sent = 0
        self.lost = 0
        self.failed: Optional[BaseException] = None

    def __call__(self, periods: list[Period]) -> None:
        """Send one batch (the drain's thread)."""
        if self.failed is None:
            at, in_play = self._controller_at, self._in_play
            batch = [(*p, at(p[0].t), p[1] is not None and in_play(p[1])) for p in periods]
            self._sending_since = self._clock()
            try:
                self._send(batch)
            except (OSError, EOFError, ValueError) as exc:   # a closed or broken connection
                self.failed = exc
                self._on_fail(exc)
            except Exception:   # a batch that cannot be sent (pickled): lost, the drain logs it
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
