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
Open-loop excitation experiments for identifying a cylinder, run as controllers.

They implement the `Controller` interface so that the headless runner (`pneumatic-servo excite`)
and, on a rig, the controller node behind the DAQ node's safety supervisor run them like any
controller, and record them as bags of the interface. The reference is ignored. Settings are in
config/excitation.yaml; overrides are checked against the same ranges.

- `excite_random` (thesis 3.5): SMC3 modes 1-3 (closed, push, pull) drawn uniformly with a
  seeded generator, each held for `hold`. Soft limits: when the position `lookahead` seconds
  ahead (at the velocity of the last 10 samples) is at or beyond a band edge, the draw is
  replaced by the mode that drives back (pull above `band_high`, push below `band_low`).
- `excite_push`: slow pushes against static friction for the static friction against dP. One
  chamber vents while the other is filled in short pulses (`pulse_on` every `pulse_period`), so
  that dP rises in small steps until the piston breaks away; after `push_distance` (or at a band
  edge) both chambers vent for `rest` and the next push goes the other way.
- `excite_endstop` (thesis 3.6): chamber filling and venting with the piston held at an end stop,
  at the chamber-B end first, then at the chamber-A end. At each end: creep onto the stop
  (pulsed filling of the far chamber, `approach`), vent both (`vent`), fill the large chamber
  (`fill`, its first `gaps` * `gap_period` interrupted by `gap`-long off-gaps that reveal the
  closing delay), fill the small chamber (dead volume only, `fill`; the large one is sealed at
  supply so the piston stays pressed), vent the small chamber, vent the large one (`vent`).
  Its duration is fixed by its settings: `EndStopExcitation.duration`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np

from pneumatic_servo.control.base import Controller, Gain
from pneumatic_servo.control.modes import command, SMC3_MODES
from pneumatic_servo.errors import ConfigError
from pneumatic_servo.model.params import CylinderParams, load_yaml, read_int, read_quantity
from pneumatic_servo.resources import config_path
from pneumatic_servo.signals import ALL_CLOSED, Reference, Sample, ValveCommand

#: Setting -> (unit, low, high, low_open) for every setting of config/excitation.yaml.
_RANGES: dict[str, tuple[str, float, float, bool]] = {
    'hold': ('s', 0.0, 1.0, True),
    'lookahead': ('s', 0.0, 1.0, False),
    'band_low': ('1', 0.0, 1.0, False),
    'band_high': ('1', 0.0, 1.0, False),
    'pulse_on': ('s', 0.0, 1.0, True),
    'pulse_period': ('s', 0.0, 10.0, True),
    'push_distance': ('m', 0.0, 10.0, True),
    'rest': ('s', 0.0, 60.0, False),
    'approach': ('s', 0.0, 60.0, False),
    'fill': ('s', 0.0, 60.0, True),
    'vent': ('s', 0.0, 60.0, True),
    'gap': ('s', 0.0, 1.0, True),
    'gap_period': ('s', 0.0, 1.0, True),
}
_INTS: dict[str, tuple[int, int]] = {'seed': (0, 2 ** 31 - 1), 'gaps': (0, 1000)}
SETTINGS: dict[str, tuple[str, ...]] = {
    'excite_random': ('hold', 'band_low', 'band_high', 'lookahead', 'seed'),
    'excite_push': ('pulse_on', 'pulse_period', 'push_distance', 'rest', 'band_low',
                    'band_high'),
    'excite_endstop': ('approach', 'pulse_on', 'pulse_period', 'fill', 'vent', 'gap', 'gaps',
                       'gap_period'),
}
_INTERNALS = ('mode', 'phase', 'v1', 'v2', 'v3', 'v4')


def _read(doc: Mapping[str, Any], where: str, key: str, file: str | Path) -> float | int:
    if key in _INTS:
        return read_int(doc, where, *_INTS[key], file)
    unit, low, high, low_open = _RANGES[key]
    return read_quantity(doc, where, unit, low, high, file, low_open=low_open)


def gain_table(kind: str) -> tuple[Gain, ...]:
    """Return experiment `kind`'s settings: the file's defaults with their units and ranges."""
    defaults = load_settings(kind)
    out = []
    for key in SETTINGS[kind]:
        if key in _INTS:
            out.append(Gain(key, defaults[key], '', *_INTS[key]))
        else:
            unit, low, high, low_open = _RANGES[key]
            out.append(Gain(key, defaults[key], '' if unit == '1' else unit, low, high, low_open))
    return tuple(out)


def load_settings(kind: str, path: str | Path | None = None,
                  overrides: Mapping[str, float] | None = None) -> dict[str, Any]:
    """
    Read the settings of experiment `kind` from excitation.yaml, then apply overrides.

    Overrides (a whole float sets an integer setting) go through the same ranges; errors are
    ConfigError naming the file (or 'overrides'), the field, the value and the range.
    """
    if kind not in SETTINGS:
        raise ConfigError(f'excitation = {kind!r} is unknown; choose one of '
                          f'{", ".join(SETTINGS)}')
    file = Path(path) if path is not None else config_path('excitation')
    doc = load_yaml(file)
    values = {key: _read(doc, f'{kind}.{key}', key, file) for key in SETTINGS[kind]}
    for key, value in (overrides or {}).items():
        if key not in SETTINGS[kind]:
            raise ConfigError(f'overrides: unknown setting {key!r} for {kind}; allowed: '
                              f'{", ".join(SETTINGS[kind])}')
        if key in _INTS and isinstance(value, float) and value.is_integer():
            value = int(value)
        unit = _RANGES[key][0] if key in _RANGES else '1'
        leaf = {key: {'value': value, 'unit': unit, 'source': 'override'}}
        values[key] = _read(leaf, key, key, f'overrides ({kind})')
    if 'band_low' in values and not values['band_low'] < values['band_high']:
        raise ConfigError(f'{kind}: band_low = {values["band_low"]!r} must be below band_high = '
                          f'{values["band_high"]!r} (fractions of the stroke)')
    if 'pulse_on' in values and not values['pulse_on'] < values['pulse_period']:
        raise ConfigError(f'{kind}: pulse_on = {values["pulse_on"]!r} s must be shorter than '
                          f'pulse_period = {values["pulse_period"]!r} s')
    if 'gap' in values and not values['gap'] < values['gap_period']:
        raise ConfigError(f'{kind}: gap = {values["gap"]!r} s must be shorter than '
                          f'gap_period = {values["gap_period"]!r} s')
    return values


def _steps(seconds: float, dt: float) -> int:
    """Return a duration as a whole number of samples (at least one)."""
    return max(1, round(seconds / dt))


class _Excitation(Controller):
    """Common part: the sample count since reset, the band and the internals."""

    __slots__ = ('dt', 'low', 'high', '_k', '_mode', '_phase', '_u')

    def __init__(self, name: str, cylinder: CylinderParams, band: tuple[float, float]):
        super().__init__(name, _INTERNALS)
        geo = cylinder.geometry
        self.dt = cylinder.dt
        self.low = geo.y_a0 + band[0] * geo.stroke
        self.high = geo.y_a0 + band[1] * geo.stroke
        self.reset()

    def reset(self) -> None:
        """Restart the experiment from its first sample."""
        self._k = 0
        self._mode = 1
        self._phase = 0
        self._u: ValveCommand = ALL_CLOSED

    def internals(self) -> dict[str, float]:
        """Return the mode (SMC3 numbering where it applies), the phase and the four valves."""
        return {'mode': float(self._mode), 'phase': float(self._phase),
                **{f'v{i + 1}': float(u) for i, u in enumerate(self._u)}}

    def _emit(self, u: ValveCommand) -> ValveCommand:
        self._u = u
        self._k += 1
        return u


class RandomModeExcitation(_Excitation):
    """Thesis 3.5: uniformly drawn SMC3 modes, each held for `hold`, kept inside the band."""

    __slots__ = ('hold_steps', 'seed', 'lookahead', '_rng', '_drawn', '_history')

    #: Samples of the backward difference that estimates the velocity for the lookahead.
    VELOCITY_SAMPLES = 10

    def __init__(self, cylinder: CylinderParams, *, hold: float, band_low: float,
                 band_high: float, lookahead: float, seed: int):
        self.hold_steps = _steps(hold, cylinder.dt)
        self.seed = int(seed)
        self.lookahead = lookahead
        super().__init__('excite_random', cylinder, (band_low, band_high))

    def reset(self) -> None:
        """Restart the draws from the seed."""
        super().reset()
        self._rng = np.random.default_rng(self.seed)
        self._drawn = 1
        self._history: list[float] = []

    def step(self, sample: Sample, ref: Reference) -> ValveCommand:
        """Draw a new mode every hold; override it with the driving-back mode outside the band."""
        if self._k % self.hold_steps == 0:
            self._drawn = int(self._rng.integers(1, 4))
        history = self._history
        history.append(sample.y)
        if len(history) > self.VELOCITY_SAMPLES + 1:
            del history[0]
        velocity = (history[-1] - history[0]) / (self.dt * max(1, len(history) - 1))
        ahead = sample.y + velocity * self.lookahead
        mode = self._drawn
        if ahead >= self.high:
            mode = 3
        elif ahead <= self.low:
            mode = 2
        self._mode = mode
        return self._emit(command(SMC3_MODES, mode))


_PUSH_POS: ValveCommand = (True, False, False, True)
_PUSH_NEG: ValveCommand = (False, True, True, False)
_VENT_BOTH: ValveCommand = (False, True, False, True)


class PushExcitation(_Excitation):
    """Slow pulsed pushes in alternating directions against static friction (see module doc)."""

    __slots__ = ('on_steps', 'period_steps', 'distance', 'rest_steps', '_start', '_since',
                 '_direction')

    def __init__(self, cylinder: CylinderParams, *, pulse_on: float, pulse_period: float,
                 push_distance: float, rest: float, band_low: float, band_high: float):
        self.on_steps = _steps(pulse_on, cylinder.dt)
        self.period_steps = _steps(pulse_period, cylinder.dt)
        self.distance = push_distance
        self.rest_steps = round(rest / cylinder.dt)
        super().__init__('excite_push', cylinder, (band_low, band_high))

    def reset(self) -> None:
        """Start with a rest, then push towards +y."""
        super().reset()
        self._start = 0.0
        self._since = 0
        self._direction = -1   # the direction of the last push; the first one is +1

    def step(self, sample: Sample, ref: Reference) -> ValveCommand:
        """Rest (both vent), then pulse one chamber while the other vents, until it slid."""
        y = sample.y
        if self._phase == 0:                   # resting
            if self._since >= self.rest_steps:
                self._direction = -self._direction
                if (self._direction > 0 and y >= self.high) or \
                        (self._direction < 0 and y <= self.low):
                    self._direction = -self._direction
                self._phase, self._since, self._start = 1, 0, y
        elif (y - self._start) * self._direction >= self.distance or \
                (self._direction > 0 and y >= self.high) or \
                (self._direction < 0 and y <= self.low):
            self._phase, self._since = 0, 0
        if self._phase == 0:
            self._mode = 1
            u = _VENT_BOTH
        else:
            on = self._since % self.period_steps < self.on_steps
            pos = self._direction > 0
            self._mode = 2 if pos else 3
            u = (on and pos, not pos, on and not pos, pos)
        self._since += 1
        return self._emit(u)


class EndStopExcitation(_Excitation):
    """Filling and venting with the piston held at each end stop in turn (see module doc)."""

    __slots__ = ('_schedule', 'on_steps', 'period_steps', 'gap_steps', 'gap_period_steps',
                 'gap_count', 'duration')

    #: Phase names, numbered from 1 in the internals; each end repeats them.
    PHASES = ('approach', 'vent_both', 'fill_large', 'fill_small', 'vent_small', 'vent_large')

    def __init__(self, cylinder: CylinderParams, *, approach: float, pulse_on: float,
                 pulse_period: float, fill: float, vent: float, gap: float, gaps: int,
                 gap_period: float):
        dt = cylinder.dt
        self.on_steps = _steps(pulse_on, dt)
        self.period_steps = _steps(pulse_period, dt)
        self.gap_steps = _steps(gap, dt)
        self.gap_period_steps = _steps(gap_period, dt)
        self.gap_count = int(gaps)
        lengths = (round(approach / dt), _steps(vent, dt), _steps(fill, dt), _steps(fill, dt),
                   _steps(vent, dt), _steps(vent, dt))
        schedule = []
        start = 0
        for end in ('b', 'a'):
            for i, n in enumerate(lengths):
                schedule.append((start, start + n, end, i))
                start += n
        self._schedule = tuple(schedule)
        #: Total length of the experiment [s].
        self.duration = start * dt
        super().__init__('excite_endstop', cylinder, (0.0, 1.0))

    def _command(self, end: str, phase: int, k: int) -> ValveCommand:
        """Return the command of `phase` at sample k of it, at end 'b' (large A) or 'a'."""
        fill_l, vent_l, fill_s, vent_s = (0, 1, 2, 3) if end == 'b' else (2, 3, 0, 1)
        u = [False, False, False, False]
        if phase == 0:
            u[vent_s] = True
            u[fill_l] = k % self.period_steps < self.on_steps
        elif phase == 1:
            u[vent_l] = u[vent_s] = True
        elif phase == 2:
            u[vent_s] = True
            in_train = k < self.gap_count * self.gap_period_steps
            u[fill_l] = not (in_train and k % self.gap_period_steps >= self.gap_period_steps
                             - self.gap_steps)
        elif phase == 3:
            u[fill_s] = True
        elif phase == 4:
            u[vent_s] = True
        else:
            u[vent_l] = True
        return (u[0], u[1], u[2], u[3])

    def step(self, sample: Sample, ref: Reference) -> ValveCommand:
        """Follow the fixed schedule; after its end all valves stay closed."""
        k = self._k
        for start, stop, end, phase in self._schedule:
            if start <= k < stop:
                self._phase = phase + 1 + (0 if end == 'b' else len(self.PHASES))
                self._mode = 0
                return self._emit(self._command(end, phase, k - start))
        self._phase = 0
        return self._emit(ALL_CLOSED)


_CLASSES = {'excite_random': RandomModeExcitation, 'excite_push': PushExcitation,
            'excite_endstop': EndStopExcitation}


#: The length of a random-mode or push experiment when none is asked for [s]: a slow push
#: takes about 1.3 s to break away, slide and rest, so 10 s give three or more per direction.
DEFAULT_DURATION = {'excite_random': 4.0, 'excite_push': 10.0}


def run_trajectory(experiment: Controller, cylinder: CylinderParams,
                   duration: float | None = None) -> tuple[dict[str, Any], float]:
    """
    Return the trajectory parameters of a run of `experiment` on `cylinder`, and its length [s].

    The piston rests (a one-step multistep) where the experiment starts: mid-stroke for the
    end-stop experiment, whose schedule fixes its length; mid-band for the others, which last
    `duration` (default DEFAULT_DURATION of its kind).
    """
    if isinstance(experiment, EndStopExcitation):
        geo = cylinder.geometry
        start, length = geo.y_a0 + 0.5 * geo.stroke, experiment.duration
    else:
        start = 0.5 * (experiment.low + experiment.high)
        length = DEFAULT_DURATION[experiment.name] if duration is None else duration
    return {'initial': start, 'targets': (start,), 'hold': length}, length


def make_excitation(kind: str, cylinder: CylinderParams,
                    overrides: Mapping[str, float] | None = None) -> _Excitation:
    """Build experiment `kind` for `cylinder` with the settings of excitation.yaml + overrides."""
    return _CLASSES[kind](cylinder, **load_settings(kind, overrides=overrides))


def _builder(kind: str):
    def build(cylinder: CylinderParams, *, model_mass: float, estimator: str,
              overrides: Mapping[str, float] | None) -> _Excitation:
        del model_mass, estimator   # open loop: no model, no estimator
        return make_excitation(kind, cylinder, overrides)
    build.__doc__ = f'Registry builder for {kind} (open loop: mass and estimator unused).'
    return build


build_random = _builder('excite_random')
build_push = _builder('excite_push')
build_endstop = _builder('excite_endstop')
