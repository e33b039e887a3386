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
Desired trajectories (position, velocity, acceleration) and the open-loop random-mode input.

Everything is SI: positions in m (thesis frame, Va = Aa*y), times in s, frequencies in Hz.
A trajectory is a frozen value object: `reference(t)` for one instant, `sample_arrays(dt)` for a
whole run. Step-type trajectories (multistep, square) list their steps in `steps`, which is what
`pneumatic_servo.experiment.metrics` needs to cut a run into step responses.

Kinds (thesis 5.2.2 for the multistep, 3.5 for the random modes):

- `MultiStep`: piecewise-constant setpoints with zero desired velocity and acceleration (the thesis
  ignores the step discontinuities). `multistep_for('hfc')` is the thesis trajectory.
- `Sine`, `MultiSine`: smooth periodic references with analytic derivatives.
- `Square`: a square wave realised as steps, so the step metrics apply to it.
- `SCurve`: quintic (minimum-jerk) point-to-point moves with dwells; y, v, a are consistent and
  v and a are continuous.
- `random_modes`: seeded, uniformly drawn valve modes held for a ZOH period (open-loop excitation).
"""

from __future__ import annotations

import abc
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
import math
from typing import Any, ClassVar

import numpy as np

from pneumatic_servo.signals import Reference

#: Times closer than this (s) count as equal: a step at t_s is active from t >= t_s - tolerance.
#: It absorbs the rounding of t = k*dt without ever merging two distinct 1 ms samples.
TIME_TOLERANCE = 1e-9

#: Longest run a trajectory may describe (s); longer is almost certainly a unit mistake (ms).
MAX_DURATION = 3600.0
#: Highest frequency (Hz) of a sine component: the valves need 4 ms to open and 2 ms to close, so a
#: faster reference cannot be followed by on/off valves at all (and 1 kHz sampling gives 20 samples
#: per period at 50 Hz).
MAX_FREQUENCY_HZ = 50.0
#: Largest amplitude (m): longer than either cylinder's stroke (0.6 m, 0.3 m) so only a unit
#: mistake trips it; the stroke check does the real work.
MAX_AMPLITUDE = 1.0

Bounds = tuple[float, float, bool, bool]  # (low, high, low inclusive, high inclusive)


def _fmt(value: Any) -> str:
    """Format a parameter value for an error message."""
    if isinstance(value, float):
        return f'{value:g}'
    return repr(value)


def _range_text(bounds: Bounds) -> str:
    low, high, low_in, high_in = bounds
    return f"{'[' if low_in else '('}{_fmt(low)}, {_fmt(high)}{']' if high_in else ')'}"


def _check_number(kind: str, pname: str, value: Any, bounds: Bounds | None = None) -> float:
    """Return `value` as a float, or raise ValueError naming the trajectory and the parameter."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f'trajectory {kind!r}: {pname} = {value!r} is not a number')
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f'trajectory {kind!r}: {pname} = {_fmt(number)} is not finite')
    if bounds is not None:
        low, high, low_in, high_in = bounds
        above = number >= low if low_in else number > low
        below = number <= high if high_in else number < high
        if not (above and below):
            raise ValueError(f'trajectory {kind!r}: {pname} = {_fmt(value)} is out of range '
                             f'{_range_text(bounds)}')
    return number


def _check_sequence(kind: str, pname: str, values: Any, bounds: Bounds | None = None,
                    min_len: int = 1) -> tuple[float, ...]:
    """Return `values` as a tuple of floats, each checked like `_check_number`."""
    if isinstance(values, (str, bytes)) or not isinstance(values, (Sequence, np.ndarray)):
        raise ValueError(f'trajectory {kind!r}: {pname} = {values!r} is not a sequence of numbers')
    if len(values) < min_len:
        raise ValueError(f'trajectory {kind!r}: {pname} needs at least {min_len} value(s), '
                         f'got {len(values)}')
    return tuple(_check_number(kind, f'{pname}[{i}]', v, bounds) for i, v in enumerate(values))


_POSITIVE_DURATION: Bounds = (0.0, MAX_DURATION, False, True)
_FREQUENCY: Bounds = (0.0, MAX_FREQUENCY_HZ, False, True)
_AMPLITUDE: Bounds = (0.0, MAX_AMPLITUDE, False, True)


class Trajectory(abc.ABC):
    """
    A desired motion y(t), v(t) = dy/dt, a(t) = dv/dt over [0, duration] (SI units).

    Subclasses are frozen dataclasses providing `duration` [s], `evaluate` and `position_bounds`.
    For t > duration the reference keeps its law (periodic kinds continue, step and s-curve
    kinds hold their last position); t < 0 is refused.
    """

    name: ClassVar[str]
    duration: float

    @abc.abstractmethod
    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (y [m], v [m/s], a [m/s^2]) at the times `t` (s, a float array, t >= 0)."""

    @abc.abstractmethod
    def position_bounds(self) -> tuple[float, float]:
        """
        Return (y_low, y_high) [m] that enclose every position, including the initial one.

        Exact for step and s-curve kinds; for sines it is center -/+ the summed amplitudes,
        which can only overstate the reach.
        """

    @property
    def initial_position(self) -> float:
        """Return where the piston rests at t = 0 before the reference starts (m)."""
        return float(self.evaluate(np.zeros(1))[0][0])

    @property
    def steps(self) -> tuple[tuple[float, float], ...]:
        """Return the (t_step [s], y_target [m]) of a step-type trajectory; empty otherwise."""
        return ()

    def reference(self, t: float) -> Reference:
        """Return the desired position, velocity and acceleration at time t (s)."""
        t = float(t)
        if not math.isfinite(t) or t < 0.0:
            raise ValueError(f'trajectory {self.name!r}: reference time t = {t:g} s must be '
                             f'finite and >= 0')
        y, v, a = self.evaluate(np.array([t]))
        return Reference(t=t, y=float(y[0]), v=float(v[0]), a=float(a[0]))

    def sample_arrays(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Return (t, y, v, a) arrays for t = 0, dt, ..., n samples with n = round(duration/dt)."""
        dt = float(dt)
        if not math.isfinite(dt) or dt <= 0.0 or dt > self.duration:
            raise ValueError(f'trajectory {self.name!r}: sample period dt = {dt:g} s is out of '
                             f'range (0, duration = {self.duration:g}]')
        n = round(self.duration / dt)
        t = np.arange(n) * dt
        y, v, a = self.evaluate(t)
        return t, y, v, a


class _StepTrajectory(Trajectory):
    """Shared law of step-type trajectories: y holds the latest target, v = a = 0."""

    def _step_table(self) -> tuple[np.ndarray, np.ndarray]:
        times = np.array([s[0] for s in self.steps])
        targets = np.array([s[1] for s in self.steps])
        return times, targets

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        times, targets = self._step_table()
        index = np.searchsorted(times, t + TIME_TOLERANCE, side='right') - 1
        y = np.where(index >= 0, targets[np.maximum(index, 0)], self.initial_position)
        return y, np.zeros_like(t), np.zeros_like(t)

    def position_bounds(self) -> tuple[float, float]:
        levels = [self.initial_position] + [s[1] for s in self.steps]
        return min(levels), max(levels)


@dataclass(frozen=True)
class MultiStep(_StepTrajectory):
    """
    Setpoint steps: at rest at `initial` (m), then `targets[i]` (m) from t = sum(hold[:i]).

    `hold` (s) is one period for all steps or one per step. The thesis trajectory (5.2.2) is
    MultiStep(0.222, (0.422, 0.222, 0.322, 0.332), 1.0): steps at t = 0, 1, 2, 3 s, 4 s in all.
    """

    name: ClassVar[str] = 'multistep'
    initial: float
    targets: tuple[float, ...]
    hold: float | tuple[float, ...] = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, 'initial', _check_number(self.name, 'initial', self.initial))
        targets = _check_sequence(self.name, 'targets', self.targets)
        object.__setattr__(self, 'targets', targets)
        if isinstance(self.hold, (Sequence, np.ndarray)) and not isinstance(self.hold, str):
            hold = _check_sequence(self.name, 'hold', self.hold, _POSITIVE_DURATION)
            if len(hold) != len(targets):
                raise ValueError(f'trajectory {self.name!r}: hold has {len(hold)} values but '
                                 f'targets has {len(targets)}')
        else:
            hold = _check_number(self.name, 'hold', self.hold, _POSITIVE_DURATION)
        object.__setattr__(self, 'hold', hold)

    @property
    def holds(self) -> tuple[float, ...]:
        """Return the hold period of each step (s)."""
        if isinstance(self.hold, tuple):
            return self.hold
        return (self.hold,) * len(self.targets)

    @property
    def duration(self) -> float:
        return float(sum(self.holds))

    @property
    def initial_position(self) -> float:
        return self.initial

    @property
    def steps(self) -> tuple[tuple[float, float], ...]:
        starts = np.concatenate(([0.0], np.cumsum(self.holds)[:-1]))
        return tuple((float(ts), y) for ts, y in zip(starts, self.targets, strict=True))


#: The thesis multistep (5.2.2) for each cylinder. HFC: 222 -> 422 -> 222 -> 322 -> 332 mm.
#: LFC (not in the thesis, whose 222-422 mm does not fit a 300 mm stroke): the HFC positions
#: scaled by 300/600 about y = 0 of the thesis frame, 111 -> 211 -> 111 -> 161 -> 166 mm, so the
#: step sizes keep the same fraction of the stroke (100, 100, 50 and 5 mm) and the same timing.
MULTISTEP_PRESETS: Mapping[str, MultiStep] = {
    'hfc': MultiStep(0.222, (0.422, 0.222, 0.322, 0.332), 1.0),
    'lfc': MultiStep(0.111, (0.211, 0.111, 0.161, 0.166), 1.0),
}


def multistep_for(cylinder_name: str) -> MultiStep:
    """Return the multistep trajectory of a cylinder ('hfc' or 'lfc'); see MULTISTEP_PRESETS."""
    try:
        return MULTISTEP_PRESETS[cylinder_name]
    except KeyError:
        raise ValueError(f'no multistep preset for cylinder {cylinder_name!r}; known: '
                         f'{", ".join(sorted(MULTISTEP_PRESETS))}') from None


@dataclass(frozen=True)
class Square(_StepTrajectory):
    """
    Square wave realised as steps, so that the step metrics apply to it.

    At rest at `center` (m), then center + amplitude from t = 0, center - amplitude from
    period/2 (s), and so on; the last half period may be cut by `duration` (s).
    """

    name: ClassVar[str] = 'square'
    center: float
    amplitude: float
    period: float
    duration: float

    def __post_init__(self) -> None:
        object.__setattr__(self, 'center', _check_number(self.name, 'center', self.center))
        object.__setattr__(self, 'amplitude',
                           _check_number(self.name, 'amplitude', self.amplitude, _AMPLITUDE))
        object.__setattr__(self, 'period',
                           _check_number(self.name, 'period', self.period, _POSITIVE_DURATION))
        object.__setattr__(self, 'duration',
                           _check_number(self.name, 'duration', self.duration, _POSITIVE_DURATION))

    @property
    def initial_position(self) -> float:
        return self.center

    @property
    def steps(self) -> tuple[tuple[float, float], ...]:
        half = self.period / 2.0
        count = max(1, math.ceil(self.duration / half - TIME_TOLERANCE))
        return tuple((k * half, self.center + (self.amplitude if k % 2 == 0 else -self.amplitude))
                     for k in range(count))


@dataclass(frozen=True)
class Sine(Trajectory):
    """y = center + amplitude*sin(2*pi*frequency_hz*t) (m), with its analytic v and a."""

    name: ClassVar[str] = 'sine'
    center: float
    amplitude: float
    frequency_hz: float
    duration: float

    def __post_init__(self) -> None:
        object.__setattr__(self, 'center', _check_number(self.name, 'center', self.center))
        object.__setattr__(self, 'amplitude',
                           _check_number(self.name, 'amplitude', self.amplitude, _AMPLITUDE))
        object.__setattr__(self, 'frequency_hz',
                           _check_number(self.name, 'frequency_hz', self.frequency_hz, _FREQUENCY))
        object.__setattr__(self, 'duration',
                           _check_number(self.name, 'duration', self.duration, _POSITIVE_DURATION))

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        w = 2.0 * math.pi * self.frequency_hz
        phase = w * np.asarray(t, dtype=float)
        s, c = np.sin(phase), np.cos(phase)
        return (self.center + self.amplitude * s, self.amplitude * w * c,
                -self.amplitude * w * w * s)

    def position_bounds(self) -> tuple[float, float]:
        return self.center - self.amplitude, self.center + self.amplitude


@dataclass(frozen=True)
class MultiSine(Trajectory):
    """
    y = center + sum_i amplitudes[i]*sin(2*pi*frequencies_hz[i]*t + phases[i]) (m).

    Without `phases` (rad) they are drawn uniformly in [0, 2*pi) from numpy's default_rng(seed),
    so the same seed gives the same trajectory.
    """

    name: ClassVar[str] = 'multisine'
    center: float
    amplitudes: tuple[float, ...]
    frequencies_hz: tuple[float, ...]
    duration: float
    phases: tuple[float, ...] | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        kind = self.name
        object.__setattr__(self, 'center', _check_number(kind, 'center', self.center))
        amplitudes = _check_sequence(kind, 'amplitudes', self.amplitudes, _AMPLITUDE)
        frequencies = _check_sequence(kind, 'frequencies_hz', self.frequencies_hz, _FREQUENCY)
        if len(frequencies) != len(amplitudes):
            raise ValueError(f'trajectory {kind!r}: frequencies_hz has {len(frequencies)} values '
                             f'but amplitudes has {len(amplitudes)}')
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) \
                or self.seed < 0:
            raise ValueError(f'trajectory {kind!r}: seed = {self.seed!r} must be an integer >= 0')
        if self.phases is None:
            rng = np.random.default_rng(int(self.seed))
            phases = tuple(float(p) for p in rng.uniform(0.0, 2.0 * math.pi, len(amplitudes)))
        else:
            phases = _check_sequence(kind, 'phases', self.phases)
            if len(phases) != len(amplitudes):
                raise ValueError(f'trajectory {kind!r}: phases has {len(phases)} values but '
                                 f'amplitudes has {len(amplitudes)}')
        object.__setattr__(self, 'amplitudes', amplitudes)
        object.__setattr__(self, 'frequencies_hz', frequencies)
        object.__setattr__(self, 'phases', phases)
        object.__setattr__(self, 'duration',
                           _check_number(kind, 'duration', self.duration, _POSITIVE_DURATION))

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        y = np.full_like(t, self.center)
        v = np.zeros_like(t)
        a = np.zeros_like(t)
        for amp, freq, phi in zip(self.amplitudes, self.frequencies_hz, self.phases,
                                  strict=True):
            w = 2.0 * math.pi * freq
            s, c = np.sin(w * t + phi), np.cos(w * t + phi)
            y += amp * s
            v += amp * w * c
            a -= amp * w * w * s
        return y, v, a

    def position_bounds(self) -> tuple[float, float]:
        reach = sum(self.amplitudes)
        return self.center - reach, self.center + reach


def _quintic(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-jerk blend s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 and its first two derivatives."""
    t2 = tau * tau
    s = t2 * tau * (10.0 + tau * (-15.0 + 6.0 * tau))
    ds = 30.0 * t2 * (1.0 - tau) ** 2
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
    return s, ds, dds


@dataclass(frozen=True)
class SCurve(Trajectory):
    """
    Smooth point-to-point moves through `waypoints` (m), starting at rest at waypoints[0].

    Each move is a quintic of `move_time` (s), followed by a `dwell` (s) at rest. Position,
    velocity and acceleration are continuous (v = a = 0 at each waypoint); a move of D metres
    peaks at 1.875*D/move_time in speed and 5.774*D/move_time^2 in acceleration.
    """

    name: ClassVar[str] = 'scurve'
    waypoints: tuple[float, ...]
    move_time: float
    dwell: float = 0.0

    def __post_init__(self) -> None:
        kind = self.name
        object.__setattr__(self, 'waypoints',
                           _check_sequence(kind, 'waypoints', self.waypoints, min_len=2))
        object.__setattr__(self, 'move_time',
                           _check_number(kind, 'move_time', self.move_time, _POSITIVE_DURATION))
        object.__setattr__(self, 'dwell', _check_number(kind, 'dwell', self.dwell,
                                                        (0.0, MAX_DURATION, True, True)))

    @property
    def duration(self) -> float:
        return (len(self.waypoints) - 1) * (self.move_time + self.dwell)

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        segment = self.move_time + self.dwell
        start = np.array(self.waypoints[:-1])
        distance = np.diff(np.array(self.waypoints))
        index = np.clip(np.floor(t / segment).astype(int), 0, len(start) - 1)
        tau = np.clip((t - index * segment) / self.move_time, 0.0, 1.0)
        s, ds, dds = _quintic(tau)
        d = distance[index]
        return (start[index] + d * s, d * ds / self.move_time,
                d * dds / self.move_time ** 2)

    def position_bounds(self) -> tuple[float, float]:
        return min(self.waypoints), max(self.waypoints)


#: Trajectory kinds known to `make_trajectory`, for CLI choices.
TRAJECTORIES = ('multistep', 'sine', 'square', 'multisine', 'scurve')

_KINDS: Mapping[str, type[Trajectory]] = {
    'multistep': MultiStep, 'sine': Sine, 'square': Square, 'multisine': MultiSine,
    'scurve': SCurve,
}


def _defaults(name: str, preset: MultiStep) -> dict[str, Any]:
    """Return the default parameters of a kind for a cylinder, spanning its multistep's range."""
    low, high = preset.position_bounds()
    center, half = (low + high) / 2.0, (high - low) / 2.0
    if name == 'multistep':
        return {'initial': preset.initial, 'targets': preset.targets, 'hold': preset.hold}
    if name == 'sine':
        return {'center': center, 'amplitude': half, 'frequency_hz': 0.5, 'duration': 4.0}
    if name == 'square':
        return {'center': center, 'amplitude': half, 'period': 2.0, 'duration': 4.0}
    if name == 'multisine':
        return {'center': center, 'amplitudes': (0.5 * half, 0.3 * half, 0.2 * half),
                'frequencies_hz': (0.2, 0.7, 1.9), 'duration': 4.0, 'phases': None, 'seed': 0}
    return {'waypoints': (low, high, low, center), 'move_time': 0.5, 'dwell': 0.5}


def _preset_for(cylinder: Any) -> MultiStep:
    """
    Return the multistep of a cylinder: its preset by name, else one fitted to its stroke.

    A cylinder of another name (a user's file) gets the HFC multistep with every position at the
    same fraction of the stroke above y_a0, so that steps keep their share of the stroke.
    """
    name = cylinder if isinstance(cylinder, str) else getattr(cylinder, 'name', None)
    if isinstance(name, str) and name.lower() in MULTISTEP_PRESETS:
        return MULTISTEP_PRESETS[name.lower()]
    geometry = getattr(cylinder, 'geometry', None)
    if geometry is None:
        shown = name if isinstance(name, str) else cylinder
        raise ValueError(f'unknown cylinder {shown!r}; known: '
                         f'{", ".join(sorted(MULTISTEP_PRESETS))} (or a loaded cylinder file, '
                         f'a CylinderParams)')
    from pneumatic_servo.model.params import load_cylinder
    hfc = load_cylinder('hfc').geometry
    base = MULTISTEP_PRESETS['hfc']

    def scale(y: float) -> float:
        return geometry.y_a0 + (y - hfc.y_a0) * geometry.stroke / hfc.stroke

    return MultiStep(scale(base.initial), tuple(scale(y) for y in base.targets), base.hold)


def _stroke_limits(cylinder: Any, y_min: float | None,
                   y_max: float | None) -> tuple[float | None, float | None]:
    """Explicit limits win; else a CylinderParams-like object's geometry.y_a0 / y_b0, if any."""
    geometry = getattr(cylinder, 'geometry', None)
    if y_min is None:
        y_min = getattr(geometry, 'y_a0', None)
    if y_max is None:
        y_max = getattr(geometry, 'y_b0', None)
    return y_min, y_max


def make_trajectory(name: str, cylinder: Any = 'hfc', *, y_min: float | None = None,
                    y_max: float | None = None, **params: Any) -> Trajectory:
    """
    Build a trajectory by kind name with cylinder-specific defaults, validated.

    `cylinder` is 'hfc', 'lfc' or a CylinderParams (of any name: see `_preset_for`). `params`
    override the defaults (SI: m, s, Hz); see the classes for their meaning. Stroke limits
    `y_min`, `y_max` (m) default to `cylinder.geometry.y_a0` / `y_b0` when the cylinder object
    has them; a trajectory whose positions (initial one included) leave [y_min, y_max] is refused.
    Raises ValueError naming the parameter, its value and the allowed range.
    """
    if name not in _KINDS:
        raise ValueError(f'unknown trajectory {name!r}; known: {", ".join(TRAJECTORIES)} '
                         f'(random mode excitation: use random_modes())')
    kind = _KINDS[name]
    values = _defaults(name, _preset_for(cylinder))
    unknown = sorted(set(params) - set(values))
    if unknown:
        raise ValueError(f'trajectory {name!r}: unknown parameter(s) {", ".join(unknown)}; '
                         f'allowed: {", ".join(values)}')
    values.update(params)
    trajectory = kind(**values)
    y_min, y_max = _stroke_limits(cylinder, y_min, y_max)
    low, high = trajectory.position_bounds()
    lower = -math.inf if y_min is None else _check_number(name, 'y_min', y_min)
    upper = math.inf if y_max is None else _check_number(name, 'y_max', y_max)
    if lower >= upper:
        raise ValueError(f'trajectory {name!r}: stroke limits y_min = {lower:g} m >= '
                         f'y_max = {upper:g} m')
    if low < lower or high > upper:
        raise ValueError(f'trajectory {name!r}: positions span [{low:g}, {high:g}] m, which '
                         f'leaves the stroke limits [{lower:g}, {upper:g}] m')
    return trajectory


def random_modes(duration: float, hold: float, seed: int, modes: Sequence[int] = (1, 2, 3), *,
                 dt: float = 1e-3) -> np.ndarray:
    """
    Return the mode number of each sample of a random-mode open-loop run (thesis 3.5).

    Every `hold` seconds (the ZOH period, a multiple of `dt`) a mode is drawn uniformly from
    `modes` with numpy's default_rng(seed); it is held until the next draw (a draw may repeat the
    previous mode, so a mode lasts a multiple of `hold`). The array has round(duration/dt) int
    entries, one per sample at t = k*dt; the last hold may be cut by `duration`. Map modes to
    valve commands with `modes_to_commands` and the mode table of pneumatic_servo.control.modes.
    """
    kind = 'random_modes'
    dt = _check_number(kind, 'dt', dt, (0.0, 1.0, False, True))
    duration = _check_number(kind, 'duration', duration, (dt, MAX_DURATION, True, True))
    hold = _check_number(kind, 'hold', hold, (dt, MAX_DURATION, True, True))
    hold_steps = round(hold / dt)
    if abs(hold_steps * dt - hold) > TIME_TOLERANCE:
        raise ValueError(f'{kind}: hold = {hold:g} s is not a multiple of dt = {dt:g} s')
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f'{kind}: seed = {seed!r} must be an integer >= 0')
    choices = tuple(modes)
    if not choices or any(isinstance(m, bool) or not isinstance(m, (int, np.integer)) or m < 1
                          for m in choices) or len(set(choices)) != len(choices):
        raise ValueError(f'{kind}: modes = {modes!r} must be distinct integers >= 1')
    n = round(duration / dt)
    rng = np.random.default_rng(int(seed))
    draws = rng.choice(np.array(choices, dtype=np.int64), size=-(-n // hold_steps))
    return np.repeat(draws, hold_steps)[:n]


def modes_to_commands(modes: np.ndarray,
                      table: Mapping[int, Sequence[bool]]) -> np.ndarray:
    """Map mode numbers to an (n, 4) bool array of valve commands (V1..V4) through `table`."""
    modes = np.asarray(modes)
    missing = sorted(set(np.unique(modes).tolist()) - set(table))
    if missing:
        raise ValueError(f'modes_to_commands: mode(s) {missing} are not in the mode table '
                         f'(has {sorted(table)})')
    for mode, command in table.items():
        if len(command) != 4:
            raise ValueError(f'modes_to_commands: mode {mode} maps to {command!r}, '
                             f'expected 4 valve commands')
    keys = sorted(table)
    lookup = np.array([[bool(c) for c in table[k]] for k in keys], dtype=bool)
    return lookup[np.searchsorted(np.array(keys), modes)]
