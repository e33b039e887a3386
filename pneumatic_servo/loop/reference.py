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
The trajectory node's core: answer each sample with the reference at its time.

The reference is not played on a clock of its own: each sample (stamp t_k) is answered with
the reference at t_k - t_start, so the graph needs no synchronised clocks and lockstep runs
are reproducible. The values are those of `Trajectory.sample_arrays(dt)` indexed by the sample
number since the start, exactly what the headless runner feeds its controller. The state is
`ended` from the last sample of the run on (the lockstep plant stops there, as the runner
does); samples after it get the last position at rest (v = a = 0), so a rig keeps its piston
under control.

The node also announces its state (waiting, running, ended) with the steps of the trajectory
on /diagnostics, so that the metrics node scores the steps that were really played, including
after a restart with other parameters.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
from typing import Any, Mapping

from pneumatic_servo.experiment.trajectories import Trajectory
from pneumatic_servo.signals import Reference
from pneumatic_servo.wire import interface as itf

#: Name of the DiagnosticStatus the trajectory node publishes on /diagnostics.
STATUS_NAME = f'{itf.PREFIX}/trajectory'


class State(enum.Enum):
    """Where the player is."""

    WAITING = 'waiting'
    RUNNING = 'running'
    ENDED = 'ended'


@dataclass(frozen=True)
class Status:
    """What the trajectory node announces: state, kind, start time and steps (absolute times)."""

    state: State
    trajectory: str
    start_ns: int
    duration: float
    steps: tuple[tuple[float, float], ...]

    def values(self) -> dict[str, str]:
        """Return the status as DiagnosticStatus key-value pairs, SI units."""
        out = {'trajectory': self.trajectory, 'start_s': repr(self.start_ns * 1e-9),
               'start_ns': str(self.start_ns), 'duration_s': repr(self.duration),
               'n_steps': str(len(self.steps))}
        for i, (t, y) in enumerate(self.steps):
            out[f'step_{i}_t_s'] = repr(t)
            out[f'step_{i}_y_m'] = repr(y)
        return out


def encode_status(m: itf.MessageSet, t: float, status: Status) -> Any:
    """Return a DiagnosticArray with the trajectory status (level OK; message = state)."""
    st = m.DiagnosticStatus(
        level=m.byte(0), name=STATUS_NAME, message=status.state.value, hardware_id='',
        values=[m.KeyValue(key=k, value=v) for k, v in status.values().items()])
    sec, nanosec = itf.stamp_parts(t)
    return m.DiagnosticArray(header=m.Header(stamp=m.Time(sec=sec, nanosec=nanosec),
                                             frame_id=''), status=[st])


def decode_status(msg: Any) -> Status | None:
    """Return the trajectory status in a DiagnosticArray, or None if it holds none."""
    for st in msg.status:
        if st.name != STATUS_NAME:
            continue
        v: Mapping[str, str] = {kv.key: kv.value for kv in st.values}
        n = int(v['n_steps'])
        steps = tuple((float(v[f'step_{i}_t_s']), float(v[f'step_{i}_y_m'])) for i in range(n))
        return Status(State(st.message), v['trajectory'], int(v['start_ns']),
                      float(v['duration_s']), steps)
    return None


class TrajectoryPlayer:
    """Plays one trajectory against incoming sample stamps (integer ns)."""

    def __init__(self, trajectory: Trajectory, dt: float, auto_start: bool = True):
        self.dt_ns = int(round(dt * 1e9))
        self._load(trajectory, dt)
        self.state = State.WAITING
        self.start_ns = 0
        self._start_next = auto_start

    def _load(self, trajectory: Trajectory, dt: float) -> None:
        t, y, v, a = trajectory.sample_arrays(dt)
        self.trajectory = trajectory
        self._arrays = (t, y, v, a)
        self._final = Reference(0.0, float(y[-1]))

    @property
    def n_samples(self) -> int:
        """Return the samples of one play of the trajectory (as the headless runner runs)."""
        return len(self._arrays[0])

    def restart(self, trajectory: Trajectory | None = None, dt: float | None = None) -> None:
        """Start again (with another trajectory if given) at the next sample."""
        if trajectory is not None:
            self._load(trajectory, self.dt_ns * 1e-9 if dt is None else dt)
        self._start_next = True

    def status(self) -> Status:
        """Return the current status, steps in absolute sample time."""
        t0 = self.start_ns * 1e-9
        return Status(self.state, self.trajectory.name, self.start_ns,
                      float(self.trajectory.duration),
                      tuple((t0 + ts, y) for ts, y in self.trajectory.steps))

    def answer(self, stamp_ns: int, t: float) -> tuple[Reference | None, bool]:
        """
        Return the reference for the sample stamped stamp_ns (t in s) and a state change flag.

        The reference is None while waiting for a start; the flag is True when the state changed
        (the caller then announces the new status).
        """
        changed = False
        if self._start_next:
            self._start_next = False
            self.start_ns = stamp_ns
            self.state = State.RUNNING
            changed = True
        if self.state is State.WAITING:
            return None, changed
        k = (stamp_ns - self.start_ns + self.dt_ns // 2) // self.dt_ns
        if k < 0:
            return None, changed
        if self.state is State.ENDED or k >= self.n_samples:
            return Reference(t, self._final.y), changed
        if k == self.n_samples - 1:
            self.state = State.ENDED   # the last sample of the run is being answered
            changed = True
        _, y, v, a = self._arrays
        return Reference(t, float(y[k]), float(v[k]), float(a[k])), changed
