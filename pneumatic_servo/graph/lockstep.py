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
The sample/command handshake of the node graph, without ROS.

Protocol (one period k, sample time t_k, stamps compared as integer nanoseconds):
the plant (or DAQ) publishes sample k stamped t_k and starts waiting; the trajectory answers
with the reference stamped t_k, the controller with the valve command stamped t_k; the plant
integrates [t_k, t_k + dt] with that command and publishes sample k+1.

- Lockstep: the plant advances as soon as the command for t_k arrives, or when the bounded
  wait (a steady-clock deadline) expires; then the command counts as missed and the last one
  applied is held. Time is the plant's: /clock follows the samples, never the wall.
- Real time: the plant advances on a 1 kHz wall-clock timer; at each tick the newest command
  received since the last tick is applied (it may answer an earlier sample: `LatestCommand`),
  otherwise it is a miss and the last command is held.

`CommandGate` (lockstep) and `LatestCommand` (real time) are the plant's side; `StampMatcher`
is the subscriber's side (the controller pairs a sample with the reference, and the truth if it
needs it, of the same stamp); `StartGate` holds the first sample back until the graph is
connected, so that no subscriber loses the beginning of a run.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
import math
from typing import Any, Hashable, Sequence

from pneumatic_servo.signals import ALL_CLOSED, ValveCommand
from pneumatic_servo.wire.interface import to_nanoseconds


class Offer(enum.Enum):
    """What the gate did with a command."""

    ACCEPTED = 'accepted'       # answers the awaited sample
    DUPLICATE = 'duplicate'     # a second command for the awaited sample: the first one stands
    STALE = 'stale'             # answers an earlier sample: it came too late
    UNEXPECTED = 'unexpected'   # answers no sample published yet (another plant on the topic?)


@dataclass(frozen=True)
class Release:
    """The command to integrate the awaited period with, and whether it had to be held."""

    stamp_ns: int
    command: ValveCommand
    missed: bool


class CommandGate:
    """
    Matches commands to the sample they answer; counts misses and holds the last command.

    Times passed in (`now`) are steady-clock seconds; the gate never reads a clock itself.
    """

    def __init__(self, timeout: float, initial: ValveCommand = ALL_CLOSED):
        if not (math.isfinite(timeout) and timeout > 0.0):
            raise ValueError(f'command timeout = {timeout!r} s must be finite and > 0')
        self.timeout = float(timeout)
        self.held: ValveCommand = tuple(initial)  # type: ignore[assignment]
        self.received = 0
        self.missed = 0
        self.consecutive_missed = 0
        self.stale = 0
        self.unexpected = 0
        self.duplicate = 0
        self._awaited: int | None = None
        self._last_released: int | None = None
        self._deadline = math.inf
        self._answer: ValveCommand | None = None

    @property
    def waiting(self) -> bool:
        """Return True between `expect` and `release`."""
        return self._awaited is not None

    @property
    def ready(self) -> bool:
        """Return True once the command for the awaited sample has arrived."""
        return self._answer is not None

    @property
    def deadline(self) -> float:
        """Steady time (s) at which the awaited command counts as missed (inf if none)."""
        return self._deadline

    def expect(self, stamp_ns: int, now: float, timeout: float | None = None) -> None:
        """
        Start waiting for the command answering the sample stamped `stamp_ns`, sent at now.

        `timeout` overrides the gate's own for this sample (the real-time mode passes the time
        left to the next tick).
        """
        if self._awaited is not None:
            raise RuntimeError(f'expect({stamp_ns}) while still waiting for {self._awaited}: '
                               'release() the previous sample first')
        if self._last_released is not None and stamp_ns <= self._last_released:
            raise ValueError(f'sample stamp {stamp_ns} ns does not follow the last one '
                             f'({self._last_released} ns): stamps must increase')
        self._awaited = int(stamp_ns)
        self._deadline = now + (self.timeout if timeout is None else timeout)
        self._answer = None

    def offer(self, stamp_ns: int, command: Sequence[bool]) -> Offer:
        """Take a received command stamped `stamp_ns`; say whether it answers the awaited one."""
        if self._awaited is not None and stamp_ns == self._awaited:
            if self._answer is not None:
                self.duplicate += 1
                return Offer.DUPLICATE
            self._answer = tuple(bool(x) for x in command)  # type: ignore[assignment]
            return Offer.ACCEPTED
        too_old = (stamp_ns < self._awaited if self._awaited is not None else
                   self._last_released is not None and stamp_ns <= self._last_released)
        if too_old:
            self.stale += 1
            return Offer.STALE
        self.unexpected += 1
        return Offer.UNEXPECTED

    def expired(self, now: float) -> bool:
        """Return True if waiting, the command has not arrived and the deadline has passed."""
        return self._awaited is not None and self._answer is None and now >= self._deadline

    def release(self) -> Release:
        """End the wait: the command received, or the held one (a miss) if none arrived."""
        if self._awaited is None:
            raise RuntimeError('release() without a sample awaiting its command')
        stamp = self._awaited
        if self._answer is None:
            self.missed += 1
            self.consecutive_missed += 1
            missed = True
        else:
            self.received += 1
            self.consecutive_missed = 0
            self.held = self._answer
            missed = False
        self._awaited = None
        self._last_released = stamp
        self._answer = None
        self._deadline = math.inf
        return Release(stamp, self.held, missed)

    def force(self, command: Sequence[bool]) -> None:
        """Hold `command` from now on (the safe state at shutdown), whatever arrives later."""
        self.held = tuple(bool(x) for x in command)  # type: ignore[assignment]
        self._answer = None


class LatestCommand:
    """
    Real time: at each tick the newest command received since the last tick is applied.

    A command answers some sample k; in real time it may come after later samples were
    published (two DDS hops and two Python callbacks rarely fit in one 1 ms period), and it is
    still the controller's latest decision, so it is applied at the next tick: what a rig's
    output stage does. A tick with nothing new is a miss and holds the last command. Commands
    older than the one last applied are stale. Same calls as `CommandGate`, so that
    `PlantLoop` drives either; `expect` notes the newest sample published.
    """

    def __init__(self, initial: ValveCommand = ALL_CLOSED):
        self.held: ValveCommand = tuple(initial)  # type: ignore[assignment]
        self.timeout = math.inf
        self.received = 0
        self.missed = 0
        self.consecutive_missed = 0
        self.stale = 0
        self.unexpected = 0
        self.superseded = 0
        self.max_lag = 0          # samples between the sample answered and the one just taken
        self._published: int | None = None
        self._applied = -1
        self._pending: tuple[int, ValveCommand] | None = None
        self._k_published: dict[int, int] = {}
        self._k = -1

    @property
    def waiting(self) -> bool:
        """Return True once a sample has been published (a tick can release it)."""
        return self._published is not None

    @property
    def ready(self) -> bool:
        """Return True if a new command is waiting for the next tick."""
        return self._pending is not None

    def expect(self, stamp_ns: int, now: float, timeout: float | None = None) -> None:
        """Note that the sample stamped stamp_ns has been published."""
        self._published = int(stamp_ns)
        self._k += 1
        self._k_published[self._published] = self._k
        while len(self._k_published) > 10_000:
            del self._k_published[next(iter(self._k_published))]

    def offer(self, stamp_ns: int, command: Sequence[bool]) -> Offer:
        """Keep the newest command; an older one than applied or pending is stale."""
        if self._published is None or stamp_ns > self._published:
            self.unexpected += 1
            return Offer.UNEXPECTED
        newest = self._pending[0] if self._pending is not None else self._applied
        if stamp_ns <= newest:
            self.stale += 1
            return Offer.STALE
        if self._pending is not None:
            self.superseded += 1
        self._pending = (int(stamp_ns), tuple(bool(x) for x in command))  # type: ignore
        return Offer.ACCEPTED

    def expired(self, now: float) -> bool:
        """Never: in real time the tick, not a deadline, ends each period."""
        return False

    def release(self) -> Release:
        """Return the tick: apply the newest command if one came, else hold (a miss)."""
        stamp = self._published if self._published is not None else -1
        if self._pending is None:
            self.missed += 1
            self.consecutive_missed += 1
            return Release(stamp, self.held, True)
        answered, self.held = self._pending
        self._pending = None
        self._applied = answered
        self.received += 1
        self.consecutive_missed = 0
        lag = self._k - self._k_published.get(answered, self._k)
        self.max_lag = max(self.max_lag, lag)
        return Release(answered, self.held, False)

    def force(self, command: Sequence[bool]) -> None:
        """Hold `command` from now on (the safe state at shutdown), whatever arrives later."""
        self.held = tuple(bool(x) for x in command)  # type: ignore[assignment]
        self._pending = None
        self._applied = self._published if self._published is not None else self._applied


class StartGate:
    """
    Holds the first sample until the graph is connected and has had `delay` s to settle.

    Connected means at least `subscribers` subscriptions on the sample topic and at least one
    publisher on the command topic; `delay` covers the other links (trajectory -> controller)
    that the plant cannot see. The settle delay restarts whenever the condition drops.
    """

    def __init__(self, subscribers: int, delay: float):
        if subscribers < 0:
            raise ValueError(f'subscribers = {subscribers} must be >= 0')
        if not (math.isfinite(delay) and delay >= 0.0):
            raise ValueError(f'start delay = {delay!r} s must be finite and >= 0')
        self.subscribers = int(subscribers)
        self.delay = float(delay)
        self._since: float | None = None
        self.open = False

    def update(self, n_subscribers: int, n_command_publishers: int, now: float) -> bool:
        """Update with the current graph counts at steady time now; return True once open."""
        if self.open:
            return True
        if n_subscribers >= self.subscribers and n_command_publishers >= 1:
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


class PlantLoop:
    """
    The plant's side of a run: sample k out, the command for it in, one period integrated.

    `plant` is the core simulator (`model.plant.Plant`: reset(y) -> Sample, step(u) -> Sample,
    truth), built exactly as the headless runner builds it; so is `y0`. `n_samples` > 0 ends
    the run after that many samples have been answered (the runner's length), 0 runs forever.
    """

    def __init__(self, plant: Any, y0: float, gate: CommandGate, n_samples: int = 0):
        if n_samples < 0:
            raise ValueError(f'n_samples = {n_samples} must be >= 0 (0 = no end)')
        self.plant = plant
        self.y0 = float(y0)
        self.gate = gate
        self.n_samples = int(n_samples)
        self.k = -1
        self.sample: Any = None

    @property
    def finished(self) -> bool:
        """Return True once the last sample of a finite run has been answered and integrated."""
        return self.n_samples > 0 and self.k >= self.n_samples

    def start(self, now: float, timeout: float | None = None) -> Any:
        """Reset the plant to y0 and return sample 0 (the gate now awaits its command)."""
        self.sample = self.plant.reset(self.y0)
        self.k = 0
        self.gate.expect(to_nanoseconds(self.sample.t), now, timeout)
        return self.sample

    def advance(self, now: float, timeout: float | None = None) -> tuple[Release, Any]:
        """
        Integrate the awaited period with its command (or the held one).

        Returns the release and the next sample, or None as the sample once the run has ended.
        """
        release = self.gate.release()
        self.sample = self.plant.step(release.command)
        self.k += 1
        if self.finished:
            return release, None
        self.gate.expect(to_nanoseconds(self.sample.t), now, timeout)
        return release, self.sample
