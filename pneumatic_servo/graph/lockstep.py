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
Graph-side helpers of the distributed form, without ROS.

`StartGate` holds a distributed hardware node's first sample until the graph is connected, so
that no subscriber loses the beginning of a run; `StampMatcher` pairs the streams of several
topics by stamp (the distributed metrics node pairs sample, reference and command). The
hardware side's handshake is `pneumatic_servo.loop.remote.RemoteController`.
"""

from __future__ import annotations

import math
from typing import Any, Hashable, Sequence


class StartGate:
    """
    Holds the first sample until the graph is connected and has had `delay` s to settle.

    Connected means at least `subscribers` subscriptions on the sample topic and at least
    `publishers` publishers on the command topic (the daq waits for its recorders only: 0);
    `delay` covers the other links (trajectory -> controller) that the plant cannot see. The
    settle delay restarts whenever the condition drops; `reset()` closes the gate again (a
    managed node's next activation).
    """

    def __init__(self, subscribers: int, delay: float, publishers: int = 1):
        if subscribers < 0:
            raise ValueError(f'subscribers = {subscribers} must be >= 0')
        if publishers < 0:
            raise ValueError(f'publishers = {publishers} must be >= 0')
        if not (math.isfinite(delay) and delay >= 0.0):
            raise ValueError(f'start delay = {delay!r} s must be finite and >= 0')
        self.subscribers = int(subscribers)
        self.publishers = int(publishers)
        self.delay = float(delay)
        self._since: float | None = None
        self.open = False

    def reset(self) -> None:
        """Close the gate: the next start waits for the graph (and the delay) again."""
        self._since = None
        self.open = False

    def describe(self) -> str:
        """Return what the gate waits for, in words."""
        wants = [f'{self.subscribers} sample subscriber(s)']
        if self.publishers:
            wants.append(f'{self.publishers} command publisher(s)')
        return ' and '.join(wants) + (f', then {self.delay:g} s' if self.delay else '')

    def update(self, n_subscribers: int, n_command_publishers: int, now: float) -> bool:
        """Update with the current graph counts at steady time now; return True once open."""
        if self.open:
            return True
        if n_subscribers >= self.subscribers and n_command_publishers >= self.publishers:
            if self._since is None:
                self._since = now
            self.open = now - self._since >= self.delay
        else:
            self._since = None
        return self.open


class StampMatcher:
    """
    Pairs values of several streams that carry the same stamp (integer ns).

    `put` returns the complete tuple (in `streams` order) the moment the last part of a stamp
    arrives. Incomplete stamps older than a completed one can no longer be used (the controller
    has moved on) and are dropped and counted; at most `capacity` incomplete stamps are kept.
    """

    def __init__(self, streams: Sequence[Hashable], capacity: int = 256):
        if not streams:
            raise ValueError('StampMatcher needs at least one stream')
        if capacity < 1:
            raise ValueError(f'capacity = {capacity} must be >= 1')
        self.streams = tuple(streams)
        self._index = {s: i for i, s in enumerate(self.streams)}
        self.capacity = int(capacity)
        self._pending: dict[int, list[Any]] = {}
        self._last_completed: int | None = None
        self.dropped = 0
        self.late = 0

    def put(self, stream: Hashable, stamp_ns: int, value: Any) -> tuple[Any, ...] | None:
        """Add one value; return the full tuple for stamp_ns if it is now complete."""
        i = self._index[stream]
        if self._last_completed is not None and stamp_ns <= self._last_completed:
            self.late += 1
            return None
        parts = self._pending.get(stamp_ns)
        if parts is None:
            if len(self._pending) >= self.capacity:
                del self._pending[min(self._pending)]
                self.dropped += 1
            parts = self._pending[stamp_ns] = [_MISSING] * len(self.streams)
        parts[i] = value
        if any(p is _MISSING for p in parts):
            return None
        del self._pending[stamp_ns]
        older = [s for s in self._pending if s < stamp_ns]
        for s in older:
            del self._pending[s]
        self.dropped += len(older)
        self._last_completed = stamp_ns
        return tuple(parts)

    def clear(self) -> None:
        """Forget every incomplete stamp and the last completed one (a new run begins)."""
        self._pending.clear()
        self._last_completed = None


_MISSING = object()
