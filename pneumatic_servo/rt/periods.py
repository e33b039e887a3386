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
One period as a fixed-size ring record, and back: what the loop hands the host.

A record holds the sample, the reference (if one played), the command the hardware holds, the
controller's internals (values only: their names, and the controller's name, are interned as
small numbers and announced once through `announce`), the simulated truth (if any) and
whether the reference belongs to the play being recorded. At most `MAX_INTERNALS` internals
are carried; a controller with more has the rest cut (counted).

The loop never announces: names are interned (`RingRecorder.intern`, which announces) where a
controller is built, outside the loop; a name the loop meets first (an internals set no build
foresaw) gets its number at once and waits in `unannounced` for another thread to announce it
(`announce_pending`), and the host's reader waits for it (`PeriodReader`).
"""

from __future__ import annotations

import itertools
import math
import queue
import struct
import time
from typing import Any, Callable, Hashable, Mapping, Optional

from pneumatic_servo.loop.recording import Forwarded
from pneumatic_servo.rt.ring import Ring
from pneumatic_servo.signals import Reference, Sample, Truth, ValveCommand
from pneumatic_servo.wire.interface import to_nanoseconds

#: Internals carried per period (the controllers here have at most 12).
MAX_INTERNALS = 24
#: sample (5), flags, reference (4), command mask, internals' names id, controller name id,
#: truth (10), internals values.
PERIOD = struct.Struct(f'<5dB4dBHH10d{MAX_INTERNALS}d')
_REF, _TRUTH, _PLAY = 1, 2, 4
_NO_TRUTH = (math.nan,) * 10
_PADS = [(0.0,) * (MAX_INTERNALS - n) for n in range(MAX_INTERNALS + 1)]


def _mask(u: ValveCommand) -> int:
    return u[0] | u[1] << 1 | u[2] << 2 | u[3] << 3


class RingRecorder:
    """
    The loop's recorder in the real-time process: one ring record per period, never waiting.

    `controller_name()` names the controller that answered (the loop calls the recorder right
    after the update, so the active one), `in_play(stamp_ns)` says whether a reference belongs
    to the recorded play, `announce(id, value)` tells the reader a new interned name.
    """

    def __init__(self, ring: Ring, controller_name: Callable[[], str],
                 in_play: Callable[[int], bool],
                 announce: Callable[[int, Hashable], None]):
        self.ring = ring
        self._name = controller_name
        self._in_play = in_play
        self._announce = announce
        self._ids: dict[Hashable, int] = {}
        self._numbers = itertools.count()   # next() is atomic: two threads never share one
        #: (number, name) met first in the loop, for `announce_pending` (another thread).
        self.unannounced: queue.SimpleQueue = queue.SimpleQueue()
        self.recorded = 0
        self.truncated = 0
        #: True while the last period's reference played (the controller was called).
        self.answering = False

    def intern(self, value: Hashable) -> int:
        """Give `value` a number and announce it now (outside the loop: at a build)."""
        i = self._ids.get(value)
        if i is None:
            i = next(self._numbers)
            self._announce(i, value)
            self._ids[value] = i   # only once announced: the loop then never queues it
        return i

    def intern_controller(self, controller: Any) -> None:
        """Intern a controller's name and internals' names before the loop meets them."""
        self.intern(controller.name)
        self.intern(tuple(controller.internal_names)[:MAX_INTERNALS])

    def announce_pending(self, timeout: Optional[float] = None) -> bool:
        """Announce one name the loop met first (waiting up to `timeout`); False if none."""
        try:
            i, value = self.unannounced.get(timeout=timeout)
        except queue.Empty:
            return False
        self._announce(i, value)
        return True

    def _id(self, value: Hashable) -> int:
        """Return the number of `value` (the loop: a look-up, or a new one queued, no I/O)."""
        i = self._ids.get(value)
        if i is None:
            i = self._ids[value] = next(self._numbers)
            self.unannounced.put((i, value))
        return i

    def record(self, sample: Sample, ref: Optional[Reference], command: ValveCommand,
               internals: Mapping[str, float], truth: Optional[Truth]) -> None:
        """Write one period (the loop's thread)."""
        flags = 0
        if ref is None:
            rv = (math.nan, math.nan, 0.0, 0.0)
            self.answering = False
        else:
            rv = (ref.t, ref.y, ref.v, ref.a)
            flags = _REF | (_PLAY if self._in_play(to_nanoseconds(sample.t)) else 0)
            self.answering = True
        if truth is None:
            tv = _NO_TRUTH
        else:
            flags |= _TRUTH
            tv = (truth.t, truth.y, truth.v, truth.a, truth.pa, truth.pb, *truth.valve_state)
        values = tuple(internals.values())
        if len(values) > MAX_INTERNALS:
            values = values[:MAX_INTERNALS]
            self.truncated += 1
        keys = self._id(tuple(internals)[:MAX_INTERNALS])
        self.ring.write((sample.t, sample.y, sample.pa, sample.pb, sample.ps, flags, *rv,
                         _mask(command), keys, self._id(self._name()), *tv, *values,
                         *_PADS[len(values)]))
        self.recorded += 1

    def close(self) -> None:
        """Do nothing: the ring is read by the host."""


class PeriodReader:
    """The host's side: turn ring records back into periods, with the announced names."""

    def __init__(self, ring: Ring, refresh: Callable[[float], None], wait: float = 0.0):
        """
        `refresh(timeout)` takes in the announcements sent so far, waiting up to timeout (s).

        A record may overtake its name's announcement: the reader then waits up to `wait`
        seconds for it (KeyError after that).
        """
        self.ring = ring
        self.names: dict[int, Hashable] = {}
        self._refresh = refresh
        self._wait = wait

    def _name(self, i: int) -> Hashable:
        if i not in self.names:
            self._refresh(0.0)
            end = time.monotonic() + self._wait
            while i not in self.names and time.monotonic() < end:
                self._refresh(min(0.05, max(0.0, end - time.monotonic())))
        return self.names[i]

    def read(self, limit: Optional[int] = None) -> list[Forwarded]:
        """Return the periods written since the last call (oldest first)."""
        out = []
        for r in self.ring.read(limit):
            flags = r[5]
            sample = Sample(*r[0:5])
            ref = Reference(*r[6:10]) if flags & _REF else None
            m = r[10]
            command = (bool(m & 1), bool(m & 2), bool(m & 4), bool(m & 8))
            keys = self._name(r[11])
            truth = Truth(*r[13:19], tuple(r[19:23])) if flags & _TRUTH else None
            internals = dict(zip(keys, r[23:23 + len(keys)]))
            out.append((sample, ref, command, internals, truth, self._name(r[12]),
                        bool(flags & _PLAY)))
        return out
