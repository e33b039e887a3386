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
The one control loop: read -> reference -> update -> write -> record, once per period.

As ros2_control's controller manager runs read/update/write in one thread, so does this loop,
for every way the package runs: the headless runner (the plant as mock hardware, no pacing),
real-time simulation and the rig (paced at the sample rate, or by the DAQ's sample clock), and
the hardware side of the distributed graph (the controller is then a stand-in that forwards
the sample and returns the newest command received, `pneumatic_servo.loop.remote`).

Per period k:
1. `hardware.read()` returns sample k (it blocks on a hardware-timed DAQ; else the pacer
   waited for the period to start);
2. `reference.reference(sample)` gives the reference at the sample's time (None: nothing is
   playing, the loop writes the idle command and does not call the controller);
3. `controller.step(sample, ref, truth)` gives the command answering sample k;
4. `hardware.write(command)`: before sample k + 1 is read. If the update took longer than the
   budget (measured from the start of the period), the late command is not written: the
   last command written is held (`hardware.write(None)`, which feeds a rig's watchdog with
   no fresh command), and the late update is counted;
5. each recorder gets (sample, ref, the command the hardware now holds, internals, truth), in
   the loop's thread: a recorder that publishes must only enqueue (`loop.recording`). Before
   the first write that is the idle command, or a rig's `outputs` (its safe state), so that a
   late first update still leaves its sample in the record.

Times come from one injected monotonic clock; nothing here reads another.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
import time
from typing import Any, Callable, Iterable, Mapping, Optional, Protocol, Sequence

from pneumatic_servo.loop.recording import Histogram
from pneumatic_servo.record import Recorder
from pneumatic_servo.signals import Reference, Sample, Truth, ValveCommand

#: A period longer than this many nominal periods counts as an overrun.
OVERRUN_FACTOR = 1.5
#: A period longer than this is a stall [s]: counted, and the last `STALLS_KEPT` kept with the
#: time they ended on the loop's clock (CLOCK_MONOTONIC, one for every process of the
#: machine), so a benchmark can tell the loop's own stalls from those a process beside it saw.
STALL_S = 5e-3
STALLS_KEPT = 16
#: The pacer sleeps until this long before the deadline, then spins on the clock [s]: a
#: spin holds the GIL that the recording thread needs, and at SCHED_FIFO a sleep wakes
#: within tens of microseconds.
SPIN_S = 5e-5


class Hardware(Protocol):
    """What the loop reads samples from and writes commands to (a rig, or the mock plant)."""

    def read(self) -> Sample:
        """Return the next sample (blocking until due on a hardware-timed DAQ)."""

    def write(self, command: Optional[ValveCommand]) -> None:
        """Write a fresh command, or None: hold the last one (no fresh command this period)."""

    @property
    def truth(self) -> Optional[Truth]:
        """Return the simulated true state at the last sample (None on a real rig)."""


class ReferenceSource(Protocol):
    """Where the loop samples the reference: the trajectory being played."""

    def reference(self, sample: Sample) -> Optional[Reference]:
        """Return the reference at the sample's time, or None while nothing plays."""


class Stepper(Protocol):
    """The controller slot: a `ControllerCore`, a bare `Controller` adapter, or a stand-in."""

    def step(self, sample: Sample, ref: Reference, truth: Optional[Truth] = None
             ) -> ValveCommand:
        """Return the command answering sample for reference ref."""

    def internals(self) -> Mapping[str, float]:
        """Return the internal signals of the last step."""


class ArrayReference:
    """
    The reference of a finite run: sample k gets element k of the trajectory's arrays.

    What the headless runner has always fed its controller: the trajectory sampled at
    k * dt, indexed by the sample number, so no float time lookup can pick a neighbour. The
    arrays are turned into floats a chunk at a time, so a long run holds no list of them.
    """

    CHUNK = 4096

    def __init__(self, arrays: Sequence[Any]):
        _, self._y, self._v, self._a = arrays
        self._k = 0
        self._chunk: tuple[list[float], list[float], list[float]] = ([], [], [])
        self._base = 0

    def __len__(self) -> int:
        """Return the number of samples of the run."""
        return len(self._y)

    def reference(self, sample: Sample) -> Optional[Reference]:
        """Return element k for the k-th sample asked for; None after the last."""
        k = self._k
        if k >= len(self._y):
            return None
        self._k = k + 1
        i = k - self._base
        if i >= len(self._chunk[0]):
            self._base, i = k, 0
            end = k + self.CHUNK
            self._chunk = (self._y[k:end].tolist(), self._v[k:end].tolist(),
                           self._a[k:end].tolist())
        y, v, a = self._chunk
        return Reference(sample.t, y[i], v[i], a[i])


class Pacer:
    """A steady-clock software timer: wait until the next period starts (sleep, then spin)."""

    def __init__(self, dt: float, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep):
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'period = {dt!r} s must be finite and > 0')
        self.dt = float(dt)
        self._clock = clock
        self._sleep = sleep
        self._next = math.nan
        #: Whole periods skipped because the loop was late by more than one period.
        self.skipped = 0

    def start(self) -> None:
        """Make the first period start now."""
        self._next = self._clock()

    def wait(self) -> float:
        """Block until the current period starts; return its nominal start time."""
        if math.isnan(self._next):
            self.start()
        deadline = self._next
        remaining = deadline - self._clock()
        if remaining > SPIN_S:
            self._sleep(remaining - SPIN_S)
        while self._clock() < deadline:
            pass
        late = self._clock() - deadline
        if late < self.dt:
            self._next = deadline + self.dt
        else:   # late by whole periods: restart the grid now rather than burst to catch up
            self.skipped += int(late // self.dt)
            self._next = self._clock() + self.dt
        return deadline


@dataclass(frozen=True)
class LoopStats:
    """Timing of the loop since its start (s; percentiles to 10 us) and its counts."""

    periods: int
    period_p50: float
    period_p99: float
    period_max: float
    overruns: int
    consecutive_overruns: int
    late_updates: int
    update_p50: float
    update_p99: float
    update_max: float
    skipped_periods: int


class ControlLoop:
    """
    Run read -> reference -> update -> write -> record, one period per `cycle()`.

    `pacer` (None: run as fast as read() returns, as the headless runner and a hardware-timed
    DAQ do), `budget` [s] the longest update whose command is still written (None: no limit),
    `idle` the command written while no reference plays (the rig's safe state).
    """

    def __init__(self, hardware: Hardware, reference: ReferenceSource, controller: Stepper,
                 recorders: Iterable[Recorder] = (), *, dt: float,
                 pacer: Optional[Pacer] = None, budget: Optional[float] = None,
                 idle: Optional[ValveCommand] = None,
                 clock: Callable[[], float] = time.monotonic,
                 wants_truth: bool = False):
        if budget is not None and not (math.isfinite(budget) and budget > 0.0):
            raise ValueError(f'update budget = {budget!r} s must be finite and > 0')
        self.hardware = hardware
        self.reference = reference
        self.controller = controller
        self.recorders = list(recorders)
        self.dt = float(dt)
        self.pacer = pacer
        self.budget = budget
        self.idle = idle
        self._clock = clock
        self._wants_truth = wants_truth
        self.k = 0
        self.overruns = 0
        self.consecutive_overruns = 0
        self.late_updates = 0
        self._last_start = math.nan
        self._first_start = math.nan
        #: Whole-run histograms: the period between reads, and read-to-command time.
        self.periods = Histogram()
        self.updates = Histogram()
        #: Periods over STALL_S: how many, and the last STALLS_KEPT as (end time [s], period [s]).
        self.stall_count = 0
        self.stalls: deque[tuple[float, float]] = deque(maxlen=STALLS_KEPT)
        self._no_internals: dict[str, float] = {}
        #: A hardware that measures its own periods (the rig: `last_period`, for its overrun
        #: trip) is the one measure; others are timed here, on the loop's clock.
        self._measured = hasattr(hardware, 'last_period')
        #: The command the hardware holds (what a held period applies), for the recorders.
        self.applied: Optional[ValveCommand] = idle

    def cycle(self) -> ValveCommand | None:
        """Run one period; return the command written (None: the last one was held)."""
        if self.pacer is not None:
            self.pacer.wait()
        sample = self.hardware.read()
        start = self._clock()
        if not math.isnan(self._last_start):
            period = self.hardware.last_period if self._measured else start - self._last_start
            self.periods.add(period)
            if period > OVERRUN_FACTOR * self.dt:
                self.overruns += 1
                self.consecutive_overruns += 1
            else:
                self.consecutive_overruns = 0
            if period > STALL_S:
                self.stall_count += 1
                self.stalls.append((start, period))
        self._last_start = start
        if self.k == 0:
            self._first_start = start
        truth = self.hardware.truth if self._wants_truth else None
        ref = self.reference.reference(sample)
        if ref is None:
            command: ValveCommand | None = self.idle
            internals: Mapping[str, float] = self._no_internals
        else:
            command = self.controller.step(sample, ref, truth)
            internals = self.controller.internals()
            used = self._clock() - start
            self.updates.add(used)
            if self.budget is not None and used > self.budget:
                self.late_updates += 1
                command = None
        self.hardware.write(command)
        if command is not None:
            self.applied = command
        applied = self.applied
        if applied is None:   # nothing written yet: what the hardware holds (a rig: safe)
            applied = getattr(self.hardware, 'outputs', None)
        if applied is not None:
            for recorder in self.recorders:
                recorder.record(sample, ref, applied, internals, truth)
        self.k += 1
        return command

    def run(self, n: Optional[int] = None, should_stop: Callable[[], bool] = lambda: False
            ) -> int:
        """Cycle n times (None: until should_stop() is true); return the periods run."""
        if self.pacer is not None:
            self.pacer.start()
        done = 0
        while (n is None or done < n) and not should_stop():
            self.cycle()
            done += 1
        return done

    def stats(self) -> LoopStats:
        """Return the timing statistics of the run so far."""
        p, u = self.periods, self.updates
        return LoopStats(
            periods=self.k, period_p50=p.percentile(50.0), period_p99=p.percentile(99.0),
            period_max=p.max, overruns=self.overruns,
            consecutive_overruns=self.consecutive_overruns, late_updates=self.late_updates,
            update_p50=u.percentile(50.0), update_p99=u.percentile(99.0), update_max=u.max,
            skipped_periods=self.pacer.skipped if self.pacer is not None else 0)

    def report(self) -> dict[str, float | int | str]:
        """
        Return the statistics as status values: counts, and times in ms.

        `stalls_ms_at_s` lists the last stalls as `<period ms>@<end time s>`, on the loop's clock.
        """
        st = self.stats()
        span = self._last_start - self._first_start
        rate = (st.periods - 1) / span if st.periods > 1 and span > 0.0 else math.nan
        return {'loop_periods': st.periods, 'loop_rate_hz': rate,
                'period_p50_ms': st.period_p50 * 1e3, 'period_p99_ms': st.period_p99 * 1e3,
                'period_max_ms': st.period_max * 1e3,
                'overruns': st.overruns, 'late_updates': st.late_updates,
                'update_p50_ms': st.update_p50 * 1e3, 'update_p99_ms': st.update_p99 * 1e3,
                'update_max_ms': st.update_max * 1e3, 'skipped_periods': st.skipped_periods,
                'stalls_over_5ms': self.stall_count,
                'stalls_ms_at_s': ' '.join(f'{p * 1e3:.2f}@{t:.4f}' for t, p in self.stalls)}
