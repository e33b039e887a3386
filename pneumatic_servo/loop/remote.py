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
The controller slot of the hardware's loop when the controller runs in another process.

The distributed form (`ros2 run pneumatic_servo controller` elsewhere) and lockstep simulation
run the same `ControlLoop` on the hardware side, with `RemoteController` as its controller: its
`step` sends the sample (the node publishes it), waits up to `wait` s for the command stamped
with that very sample, and returns it. If none came in time:

- lockstep (`max_age` 0): the last command is held and the sample counts as missed;
- real time: the newest command received is used if it answers a sample at most `max_age` s
  old (it is the controller's latest decision); an older one is stale, dropped and counted,
  and the last command is held, a miss. The rig's watchdog stays the last line of defence.

Commands arrive from another thread (`offer`, the subscription callback); stamps are integer
nanoseconds of the sample answered. Latency is the time from `step` sending a sample to the
arrival of its command, on the loop's clock.
"""

from __future__ import annotations

import collections
import enum
import math
import threading
import time
from typing import Callable, Optional, Sequence

from pneumatic_servo.loop.recording import Histogram
from pneumatic_servo.signals import ALL_CLOSED, Reference, Sample, Truth, ValveCommand
from pneumatic_servo.wire.interface import to_nanoseconds

#: Samples whose send time is kept for the latency of late answers.
LATENCY_MEMORY = 1000


class Offer(enum.Enum):
    """What became of a command received."""

    ACCEPTED = 'accepted'       # the newest command so far
    STALE = 'stale'             # answers an older sample than one already received
    UNEXPECTED = 'unexpected'   # answers no sample sent (another hardware node on the topic?)


class FreeRunning:
    """The reference source of the hardware side: the remote controller samples its own."""

    def reference(self, sample: Sample) -> Reference:
        """Return a placeholder: the remote controller ignores it."""
        return Reference(sample.t, math.nan)


class RemoteController:
    """Send each sample, return the command answering it (or the newest fresh one, or hold)."""

    def __init__(self, send: Callable[[Sample, Optional[Truth]], None], *, wait: float,
                 max_age: float, initial: ValveCommand = ALL_CLOSED,
                 clock: Callable[[], float] = time.monotonic):
        if not (math.isfinite(wait) and wait >= 0.0):
            raise ValueError(f'command wait = {wait!r} s must be finite and >= 0')
        if not (math.isfinite(max_age) and max_age >= 0.0):
            raise ValueError(f'command max age = {max_age!r} s must be finite and >= 0')
        self._send = send
        self.wait = float(wait)
        self.max_age_ns = to_nanoseconds(max_age)
        self.held: ValveCommand = tuple(initial)  # type: ignore[assignment]
        self._clock = clock
        self._cond = threading.Condition()
        self._newest: Optional[tuple[int, ValveCommand]] = None
        self._applied_ns = -1
        self._sent_ns = -1
        self._sent_at: collections.OrderedDict[int, float] = collections.OrderedDict()
        self.sent = 0
        self.answered_in_time = 0
        self.late_used = 0
        self.missed = 0
        self.consecutive_missed = 0
        self.stale = 0
        self.unexpected = 0
        self.latency = Histogram()

    # -- the subscription's side ------------------------------------------------------------

    def offer(self, stamp_ns: int, command: Sequence[bool]) -> Offer:
        """Take a command received for the sample stamped stamp_ns."""
        now = self._clock()
        with self._cond:
            if stamp_ns > self._sent_ns:
                self.unexpected += 1
                return Offer.UNEXPECTED
            newest = self._newest[0] if self._newest is not None else self._applied_ns
            if stamp_ns <= newest:
                self.stale += 1
                return Offer.STALE
            sent_at = self._sent_at.get(stamp_ns)
            if sent_at is not None:
                self.latency.add(now - sent_at)
            self._newest = (int(stamp_ns), tuple(bool(x) for x in command))  # type: ignore
            self._cond.notify_all()
            return Offer.ACCEPTED

    # -- the loop's side ----------------------------------------------------------------------

    def step(self, sample: Sample, ref: Reference, truth: Optional[Truth] = None
             ) -> ValveCommand:
        """Send the sample and return the command for this period (see the module)."""
        stamp = to_nanoseconds(sample.t)
        with self._cond:
            self._sent_ns = stamp
            self._sent_at[stamp] = self._clock()
            while len(self._sent_at) > LATENCY_MEMORY:
                self._sent_at.popitem(last=False)
        self._send(sample, truth)
        self.sent += 1
        with self._cond:
            self._cond.wait_for(lambda: self._newest is not None and self._newest[0] >= stamp,
                                self.wait)
            newest, self._newest = self._newest, None
        if newest is not None and newest[0] == stamp:
            self.answered_in_time += 1
        elif newest is not None and stamp - newest[0] <= self.max_age_ns:
            self.late_used += 1
        else:
            if newest is not None:
                self.stale += 1
            self.missed += 1
            self.consecutive_missed += 1
            return self.held
        self.consecutive_missed = 0
        self._applied_ns = newest[0]
        self.held = newest[1]
        return self.held

    def internals(self) -> dict[str, float]:
        """Return nothing: the remote controller publishes its own internals."""
        return {}

    def force(self, command: Sequence[bool]) -> None:
        """Hold `command` from now on (the safe state at shutdown), whatever arrives."""
        with self._cond:
            self.held = tuple(bool(x) for x in command)  # type: ignore[assignment]
            self._newest = None
            self._sent_ns = 2 ** 63 - 1
            self._applied_ns = self._sent_ns

    def report(self) -> dict[str, float | int]:
        """Return the counts and the sample-to-command latency (ms) as status values."""
        return {'samples_sent': self.sent, 'answered_in_period': self.answered_in_time,
                'late_commands_used': self.late_used, 'missed': self.missed,
                'stale_commands': self.stale, 'unexpected_commands': self.unexpected,
                **self.latency.summary('latency_ms', 1e3)}
