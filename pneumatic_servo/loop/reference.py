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
The reference source of the loop: the trajectory being played, sampled at each sample's time.

A play is scheduled to start at a sample stamp (integer ns): the sample stamped t_k >= t_start
is answered with element (t_k - t_start) / dt of `Trajectory.sample_arrays(dt)`, exactly what the
headless runner feeds its controller, so the loop needs no second clock and lockstep runs are
reproducible. From the play's last sample on its state is `ended` and later samples get its last
position at rest (v = a = 0), so a rig keeps its piston under control. Before the first play
starts there is no reference (the loop then writes its idle command); before a later play
starts, the previous one's last position holds.

Because the start is part of the play, every copy of the player agrees on every sample: the
trajectory node's (hosted with the loop, or watching the samples), a distributed controller's,
and the metrics node's. `generation` counts the plays so that a copy knows a new one from its
`Status`. `schedule` comes from the trajectory node's thread while the loop's thread samples:
both hold the lock for a few attribute reads.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
import threading
from typing import Any, Optional

from pneumatic_servo.experiment.trajectories import Trajectory
from pneumatic_servo.signals import Reference, Sample
from pneumatic_servo.wire import interface as itf
from pneumatic_servo.wire.interface import to_nanoseconds


class State(enum.Enum):
    """Where the player is."""

    WAITING = 'waiting'
    RUNNING = 'running'
    ENDED = 'ended'


@dataclass(frozen=True)
class Status:
    """
    What is played: state, kind and parameters (one-line YAML), play count, start, steps.

    `start_ns` is the stamp of the play's first sample (0 while waiting), `steps` the step
    times in absolute sample time with their targets (m).
    """

    state: State
    trajectory: str
    params: str
    generation: int
    start_ns: int
    duration: float
    steps: tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class _Play:
    """One scheduled play: the arrays, when it starts, and its parameters."""

    trajectory: Trajectory
    params: str
    start_ns: int
    y: list[float]
    v: list[float]
    a: list[float]


class TrajectoryPlayer:
    """Plays scheduled trajectories against incoming sample stamps (integer ns)."""

    def __init__(self, dt: float):
        if not dt > 0.0:
            raise ValueError(f'sample period = {dt!r} s must be > 0')
        self.dt_ns = int(round(dt * 1e9))
        self._lock = threading.Lock()
        self._play: Optional[_Play] = None
        self._previous: Optional[float] = None
        self.generation = 0
        #: Stamp of the newest sample answered (-1: none yet).
        self.last_stamp = -1

    def schedule(self, trajectory: Trajectory, start_ns: int, params: str = '',
                 generation: Optional[int] = None) -> None:
        """Play `trajectory` from the sample stamped start_ns on (a copy passes generation)."""
        _, y, v, a = trajectory.sample_arrays(self.dt_ns * 1e-9)
        play = _Play(trajectory, params, int(start_ns), y.tolist(), v.tolist(), a.tolist())
        with self._lock:
            if self._play is not None:
                self._previous = self._play.y[-1]
            self._play = play
            self.generation = self.generation + 1 if generation is None else int(generation)

    @property
    def trajectory(self) -> Optional[Trajectory]:
        """Return the trajectory of the current play (None before the first)."""
        play = self._play
        return None if play is None else play.trajectory

    @property
    def n_samples(self) -> int:
        """Return the samples of the current play (as the headless runner runs it); 0 if none."""
        play = self._play
        return 0 if play is None else len(play.y)

    def state_at(self, stamp_ns: int) -> State:
        """Return the state of the current play at the sample stamped stamp_ns."""
        play = self._play
        if play is None:
            return State.WAITING
        k = self._index(play, stamp_ns)
        if k < 0:
            return State.WAITING
        return State.ENDED if k >= len(play.y) - 1 else State.RUNNING

    def in_play(self, stamp_ns: int) -> bool:
        """Return True if the sample stamped stamp_ns is one of the current play's samples."""
        play = self._play
        return play is not None and 0 <= self._index(play, stamp_ns) < len(play.y)

    def status(self) -> Status:
        """Return the current play's status at the newest sample answered."""
        with self._lock:
            play, generation, last = self._play, self.generation, self.last_stamp
        if play is None:
            return Status(State.WAITING, '', '', generation, 0, 0.0, ())
        t0 = play.start_ns * 1e-9
        state = self.state_at(last) if last >= 0 else State.WAITING
        if state is State.WAITING:
            state = State.RUNNING   # scheduled: announced as running from its start on
        return Status(state, play.trajectory.name, play.params, generation, play.start_ns,
                      float(play.trajectory.duration),
                      tuple((t0 + ts, y) for ts, y in play.trajectory.steps))

    def _index(self, play: _Play, stamp_ns: int) -> int:
        return (stamp_ns - play.start_ns + self.dt_ns // 2) // self.dt_ns

    def reference(self, sample: Sample) -> Optional[Reference]:
        """Return the reference at the sample's time (the loop's reference source)."""
        return self.answer(to_nanoseconds(sample.t), sample.t)

    def answer(self, stamp_ns: int, t: float) -> Optional[Reference]:
        """Return the reference for the sample stamped stamp_ns (t in s); None if none plays."""
        with self._lock:
            play, previous = self._play, self._previous
            self.last_stamp = stamp_ns
        if play is None:
            return None
        k = self._index(play, stamp_ns)
        if k < 0:
            return None if previous is None else Reference(t, previous)
        if k >= len(play.y):
            return Reference(t, play.y[-1])
        return Reference(t, play.y[k], play.v[k], play.a[k])


def decode_status(msg: Any) -> Optional[Status]:
    """Read a `trajectory` message as a Status (None if it holds none)."""
    fields = itf.decode_trajectory(msg)
    if fields is None:
        return None
    return Status(**{**fields, 'state': State(fields['state'])})
