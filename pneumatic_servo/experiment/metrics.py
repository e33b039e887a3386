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
The performance metrics of thesis 5.2.3: RMSE, SPS and per-step SSE, settling time, overshoot.

All values are SI (m, s, switches/s); `to_mm_dict()` gives the edge form (mm) for tables and JSON.
Readings of 5.2.3 where the text leaves a choice:

- Error e = y - y_d. RMSE over every sample of the run.
- SPS: a switch is a change of one valve's commanded state between consecutive samples; the first
  sample has no predecessor, so the initial state is not a switch. SPS = switches summed over the
  four valves / 4 / run duration, the run lasting n sample periods (n samples, the period being
  the mean spacing of t), i.e. 4.0 s for 4000 samples at 1 ms.
- Steps: step i's segment holds the samples from its time to the next step's time (excluded) or
  the end of the run. The steady state of a step is its target y_target.
- Settling time ts: time from the step to the first sample after which |y - y_target| <= band
  (1 mm) for the rest of the segment; None (N/A) if the segment's last sample is outside the band.
- SSE: max |y - y_target| over the samples 0.6 s to 1.0 s after the step (both inclusive), or
  0.8 s to 1.0 s when ts > 0.6 s or ts is N/A (never settled: the latest window is the closest to
  steady state), clipped to the segment; None if no sample falls in the window.
- OS: the largest excursion past y_target in the direction of the step (above it for an upward
  step, below it for a downward one), 0 if the response never passes it. The direction is from
  the previous step's target to this target; for the first step from the position at its first
  sample (the piston at rest before the run). A zero-size step has OS = 0.
- A run cut off mid-step: the last step is incomplete when its segment (to the end of the last
  sample period) is shorter than both the SSE window's end (1.0 s) and every earlier step's
  segment (so a square wave of short half periods is not flagged). Its SSE, ts and OS are N/A
  and `incomplete` says why.
- Averages over the steps; one N/A step makes that average N/A (None); None without steps.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
import math
from typing import Any

import numpy as np

from pneumatic_servo.experiment.trajectories import TIME_TOLERANCE

#: Settling band (m): "within 1 mm of its steady state".
SETTLE_BAND = 1e-3
#: SSE window after a step (s), and the later one used when the settling time exceeds
#: SSE_LATE_AFTER (s) or is N/A.
SSE_WINDOW = (0.6, 1.0)
SSE_LATE_WINDOW = (0.8, 1.0)
SSE_LATE_AFTER = 0.6

NUM_VALVES = 4


def _mm(value: float | None) -> float | None:
    return None if value is None else value * 1e3


@dataclass(frozen=True)
class StepMetrics:
    """
    One step's response: time [s], target [m], SSE [m], ts [s], OS [m]; None = N/A.

    `incomplete` is empty for a scored step, else why the run ended too early to score it.
    """

    t_step: float
    target: float
    sse: float | None
    ts: float | None
    os: float | None
    incomplete: str = ''

    def to_mm_dict(self) -> dict[str, Any]:
        """Return the edge form: t_step_s, target_mm, sse_mm, ts_s, os_mm, incomplete."""
        return {'t_step_s': self.t_step, 'target_mm': self.target * 1e3,
                'sse_mm': _mm(self.sse), 'ts_s': self.ts, 'os_mm': _mm(self.os),
                'incomplete': self.incomplete}


@dataclass(frozen=True)
class RunMetrics:
    """
    A run's metrics: RMSE [m], SPS [1/s per valve], the steps, and their averages (SI).

    sse [m], ts [s] and os [m] are the step averages, None (N/A) if any step's value is N/A or
    the run has no steps.
    """

    rmse: float
    sps: float
    steps: tuple[StepMetrics, ...]
    sse: float | None
    ts: float | None
    os: float | None

    def to_mm_dict(self) -> dict[str, Any]:
        """Return the edge form: rmse_mm, sps, sse_mm, ts_s, os_mm and steps (None = N/A)."""
        return {'rmse_mm': self.rmse * 1e3, 'sps': self.sps, 'sse_mm': _mm(self.sse),
                'ts_s': self.ts, 'os_mm': _mm(self.os),
                'steps': [s.to_mm_dict() for s in self.steps]}


def _check_steps(steps: Iterable[Sequence[float]]) -> tuple[tuple[float, float], ...]:
    """Return steps as ((t_step, y_target), ...) floats, checked finite and increasing in time."""
    out = []
    for i, step in enumerate(steps):
        try:
            t_step, target = (float(x) for x in step)
        except (TypeError, ValueError):
            raise ValueError(f'steps[{i}] = {step!r} is not a (t_step, y_target) pair') from None
        if not (math.isfinite(t_step) and math.isfinite(target)):
            raise ValueError(f'steps[{i}] = {step!r} contains NaN or inf')
        if out and t_step <= out[-1][0] + TIME_TOLERANCE:
            raise ValueError(f'steps[{i}]: t_step = {t_step:g} s is not after the previous step '
                             f'({out[-1][0]:g} s)')
        out.append((t_step, target))
    return tuple(out)


def _check_band(settle_band: float) -> float:
    band = float(settle_band)
    if not math.isfinite(band) or band <= 0.0:
        raise ValueError(f'settle_band = {settle_band!r} m must be finite and > 0')
    return band


class _StepAccumulator:
    """
    One step's SSE, ts and OS, fed its segment in chunks: memory flat in the segment's length.

    Chunks are numpy arrays, so a whole segment (compute_metrics) and a node's sample-by-sample
    feed (MetricsTracker, buffered) share this one implementation and agree exactly.
    """

    def __init__(self, t_step: float, target: float, direction_from: float | None,
                 band: float) -> None:
        self.t_step, self.target, self.band = t_step, target, band
        self._direction_from = direction_from  # None: the position at the first sample
        self._direction = 0.0
        self.n = 0
        self._settled_at: float | None = None  # first sample after the last one outside
        self._sse: dict[tuple[float, float], float | None] = {
            SSE_WINDOW: None, SSE_LATE_WINDOW: None}
        self._os = -math.inf

    def add(self, t: np.ndarray, y: np.ndarray) -> None:
        """Feed the next samples (t [s], y [m]) of the segment."""
        if t.size == 0:
            return
        if self.n == 0:
            start = float(y[0]) if self._direction_from is None else self._direction_from
            self._direction = float(np.sign(self.target - start))
        self.n += t.size
        e = y - self.target
        outside = np.flatnonzero(np.abs(e) > self.band)
        if outside.size == 0:
            if self._settled_at is None:
                self._settled_at = float(t[0])
        elif outside[-1] == e.size - 1:
            self._settled_at = None
        else:
            self._settled_at = float(t[outside[-1] + 1])
        for (start, end), best in self._sse.items():
            window = ((t >= self.t_step + start - TIME_TOLERANCE)
                      & (t <= self.t_step + end + TIME_TOLERANCE))
            if window.any():
                value = float(np.max(np.abs(e[window])))
                self._sse[(start, end)] = value if best is None else max(best, value)
        self._os = max(self._os, float(np.max(self._direction * e)))

    def result(self) -> StepMetrics:
        """Return the step's metrics from the samples fed (at least one)."""
        ts = None if self._settled_at is None else self._settled_at - self.t_step
        late = ts is None or ts > SSE_LATE_AFTER + TIME_TOLERANCE
        sse = self._sse[SSE_LATE_WINDOW if late else SSE_WINDOW]
        os = max(0.0, self._os) if self._direction != 0.0 else 0.0
        return StepMetrics(t_step=self.t_step, target=self.target, sse=sse, ts=ts, os=os)


def _flag_cut_off(steps: list[StepMetrics], t_end: float) -> list[StepMetrics]:
    """
    Mark the last step incomplete if the run ended before it could be scored (module docstring).

    t_end is the end of the run: the last sample's time plus one sample period.
    """
    if not steps:
        return steps
    last = steps[-1]
    length = t_end - last.t_step
    earlier = [b.t_step - a.t_step for a, b in zip(steps, steps[1:])]
    needed = min([SSE_WINDOW[1], *earlier])
    if length >= needed - TIME_TOLERANCE:
        return steps
    reason = f'the run ends {length:.3f} s into this step; scoring it needs {needed:g} s'
    cut = StepMetrics(t_step=last.t_step, target=last.target, sse=None, ts=None, os=None,
                      incomplete=reason)
    return steps[:-1] + [cut]


def _average(values: Sequence[float | None]) -> float | None:
    if not values or any(v is None for v in values):
        return None
    return math.fsum(values) / len(values)


def _run_metrics(rmse: float, sps: float, steps: Sequence[StepMetrics]) -> RunMetrics:
    """Assemble a run's metrics with the step averages."""
    return RunMetrics(rmse=rmse, sps=sps, steps=tuple(steps),
                      sse=_average([s.sse for s in steps]), ts=_average([s.ts for s in steps]),
                      os=_average([s.os for s in steps]))


def _run_duration(t_first: float, t_last: float, n: int) -> float:
    """N sample periods, the period being the mean spacing of the samples."""
    return (t_last - t_first) * n / (n - 1)


def _as_vector(name: str, values: Any, n: int | None) -> np.ndarray:
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f'{name} is not an array of numbers') from None
    if array.ndim != 1:
        raise ValueError(f'{name} must be 1-D, got shape {array.shape}')
    if array.size == 0:
        raise ValueError(f'{name} is empty')
    if n is not None and array.size != n:
        raise ValueError(f'{name} has {array.size} samples but t has {n}')
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        raise ValueError(f'{name} contains NaN or inf (first at index {bad[0]})')
    return array


def _as_commands(values: Any, n: int) -> np.ndarray:
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError('valve_cmds is not an array of 0/1 or bool') from None
    if array.shape != (n, NUM_VALVES):
        raise ValueError(f'valve_cmds has shape {array.shape}, expected ({n}, {NUM_VALVES})')
    bad = np.flatnonzero(~np.isin(array, (0.0, 1.0)).all(axis=1))
    if bad.size:
        raise ValueError(f'valve_cmds must be 0/1 or bool (NaN or other value at row {bad[0]})')
    return array.astype(bool)


def compute_metrics(t: Any, y: Any, y_ref: Any, valve_cmds: Any,
                    steps: Iterable[Sequence[float]], *,
                    settle_band: float = SETTLE_BAND) -> RunMetrics:
    """
    Compute the 5.2.3 metrics of a run (see the module docstring for the exact readings).

    t [s] strictly increasing, y and y_ref [m]: n samples each; valve_cmds: n x 4 (bool or 0/1,
    V1..V4); steps: (t_step [s], y_target [m]) pairs, e.g. `Trajectory.steps`, each step's
    segment holding at least one sample. Raises ValueError naming the offending input.
    """
    t = _as_vector('t', t, None)
    if t.size < 2:
        raise ValueError('t needs at least 2 samples (the run duration is n sample periods)')
    bad = np.flatnonzero(np.diff(t) <= 0.0)
    if bad.size:
        raise ValueError(f't must be strictly increasing (index {bad[0] + 1})')
    y = _as_vector('y', y, t.size)
    y_ref = _as_vector('y_ref', y_ref, t.size)
    commands = _as_commands(valve_cmds, t.size)
    step_list = _check_steps(steps)
    band = _check_band(settle_band)

    e = y - y_ref
    rmse = math.sqrt(math.fsum((e * e).tolist()) / t.size)
    switches = int(np.count_nonzero(commands[1:] != commands[:-1]))
    sps = switches / NUM_VALVES / _run_duration(float(t[0]), float(t[-1]), t.size)

    results = []
    for i, (t_step, target) in enumerate(step_list):
        first = int(np.searchsorted(t, t_step - TIME_TOLERANCE, side='left'))
        if i + 1 < len(step_list):
            last = int(np.searchsorted(t, step_list[i + 1][0] - TIME_TOLERANCE, side='left'))
        else:
            last = t.size
        if first >= last:
            raise ValueError(f'steps[{i}] at t = {t_step:g} s has no sample in its segment')
        step = _StepAccumulator(t_step, target, step_list[i - 1][1] if i > 0 else None, band)
        step.add(t[first:last], y[first:last])
        results.append(step.result())
    t_end = float(t[-1]) + (float(t[-1]) - float(t[0])) / (t.size - 1)
    return _run_metrics(rmse, sps, _flag_cut_off(results, t_end))


class MetricsTracker:
    """
    Streaming form of `compute_metrics`, for a node or a recorder that sees one sample at a time.

    Feed samples with `add`; `rmse` and `sps` are the running values; `add` returns the
    StepMetrics of the steps whose segment the sample closed (a step is known once the next
    step's first sample arrives, the last one at `finish`). Steps are given up front or, when
    found on the way (a recorded reference), announced with `add_step` before their first
    sample. `finish()` returns the same RunMetrics as compute_metrics on the same samples
    (exactly: the same per-step code, and an exactly rounded running sum of squares); memory
    stays flat in the run's length.
    """

    #: Samples of the current segment buffered before they are folded into its step.
    CHUNK = 4096

    def __init__(self, steps: Iterable[Sequence[float]] = (), *,
                 settle_band: float = SETTLE_BAND) -> None:
        self._steps = list(_check_steps(steps))
        self._band = _check_band(settle_band)
        self._n = 0
        self._partials: list[float] = []  # exact running sum of e^2 (Shewchuk's algorithm)
        self._switches = 0
        self._t_first = 0.0
        self._t_last = 0.0
        self._last_cmd: tuple[bool, ...] = ()
        self._current = -1  # index of the step whose segment is being filled
        self._step: _StepAccumulator | None = None
        self._seg_t: list[float] = []
        self._seg_y: list[float] = []
        self._done: list[StepMetrics] = []

    @property
    def n(self) -> int:
        """Return the number of samples fed so far."""
        return self._n

    @property
    def rmse(self) -> float | None:
        """RMSE so far (m), None before the first sample."""
        if self._n == 0:
            return None
        return math.sqrt(math.fsum(self._partials) / self._n)

    @property
    def sps(self) -> float | None:
        """Switches per second per valve so far, None before the second sample."""
        if self._n < 2:
            return None
        return self._switches / NUM_VALVES / _run_duration(self._t_first, self._t_last, self._n)

    @property
    def completed_steps(self) -> tuple[StepMetrics, ...]:
        """Return the StepMetrics emitted so far."""
        return tuple(self._done)

    def add_step(self, t_step: float, target: float) -> None:
        """Announce a step found on the way; it must come after the steps and samples so far."""
        i = len(self._steps)
        (step,) = _check_steps([(t_step, target)])
        if self._steps and step[0] <= self._steps[-1][0] + TIME_TOLERANCE:
            raise ValueError(f'steps[{i}]: t_step = {t_step:g} s is not after the previous step '
                             f'({self._steps[-1][0]:g} s)')
        if self._n and step[0] <= self._t_last:
            raise ValueError(f'steps[{i}]: t_step = {t_step:g} s is not after the last sample '
                             f'({self._t_last:g} s)')
        self._steps.append(step)

    def add(self, t: float, y: float, y_ref: float,
            valve_cmd: Sequence[bool]) -> tuple[StepMetrics, ...]:
        """Feed one sample (t [s], y [m], y_ref [m], 4 valve commands); return steps completed."""
        values = {'t': t, 'y': y, 'y_ref': y_ref}
        for name, value in values.items():
            try:
                values[name] = float(value)
            except (TypeError, ValueError):
                raise ValueError(f'{name} = {value!r} is not a number') from None
            if not math.isfinite(values[name]):
                raise ValueError(f'{name} = {value!r} is NaN or inf')
        t, y, y_ref = values['t'], values['y'], values['y_ref']
        if self._n and t <= self._t_last:
            raise ValueError(f't must be strictly increasing ({t:g} s after {self._t_last:g} s)')
        command = tuple(valve_cmd)
        if len(command) != NUM_VALVES or any(c not in (0, 1) for c in command):
            raise ValueError(f'valve_cmd = {valve_cmd!r} must be {NUM_VALVES} values, bool or 0/1')
        command = tuple(bool(c) for c in command)

        completed = []
        nxt = self._current + 1
        while nxt < len(self._steps) and t >= self._steps[nxt][0] - TIME_TOLERANCE:
            if self._current >= 0:
                completed.append(self._close_segment())
            self._current = nxt
            t_step, target = self._steps[nxt]
            previous = self._steps[nxt - 1][1] if nxt > 0 else None
            self._step = _StepAccumulator(t_step, target, previous, self._band)
            nxt += 1
        if self._step is not None:
            self._seg_t.append(t)
            self._seg_y.append(y)
            if len(self._seg_t) >= self.CHUNK:
                self._flush()

        e = y - y_ref
        self._add_square(e * e)
        if self._n:
            self._switches += sum(a != b for a, b in zip(command, self._last_cmd, strict=True))
        else:
            self._t_first = t
        self._last_cmd = command
        self._t_last = t
        self._n += 1
        return tuple(completed)

    def finish(self) -> RunMetrics:
        """Close the last step and return the run's metrics (needs >= 2 samples, all steps hit)."""
        if self._n < 2:
            raise ValueError('t needs at least 2 samples (the run duration is n sample periods)')
        if self._current < len(self._steps) - 1:
            missing = self._current + 1
            raise ValueError(f'steps[{missing}] at t = {self._steps[missing][0]:g} s has no '
                             f'sample in its segment')
        steps = list(self._done)
        if self._current >= 0 and len(steps) == self._current:
            steps.append(self._close_segment())
        t_end = self._t_last + (self._t_last - self._t_first) / (self._n - 1)
        return _run_metrics(self.rmse, self.sps, _flag_cut_off(steps, t_end))

    def _flush(self) -> None:
        assert self._step is not None
        self._step.add(np.array(self._seg_t), np.array(self._seg_y))
        self._seg_t, self._seg_y = [], []

    def _close_segment(self) -> StepMetrics:
        self._flush()
        assert self._step is not None
        if self._step.n == 0:
            i = self._current
            raise ValueError(f'steps[{i}] at t = {self._steps[i][0]:g} s has no sample in its '
                             f'segment')
        result = self._step.result()
        self._done.append(result)
        return result

    def _add_square(self, x: float) -> None:
        """Add x to the exact running sum kept as non-overlapping partials (Shewchuk 1997)."""
        partials = self._partials
        i = 0
        for p in partials:
            if abs(x) < abs(p):
                x, p = p, x
            hi = x + p
            lo = p - (hi - x)
            if lo:
                partials[i] = lo
                i += 1
            x = hi
        partials[i:] = [x]
