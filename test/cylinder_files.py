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
Cylinder files and bags of the tests' own.

`write_cylinder`: a preset's file with some leaf values changed.

Foreign bags, which this package's `excite` did not record: another plant set-up, other
experiments. The plant is the package's, configured unlike the identification model in ways
that model does not represent: 10 pressure substeps, a pressure-sensor filter other than the
base file's, a small leak from each chamber to the atmosphere and a supply that droops while a
chamber fills. The experiments are a rig owner's, not `excite`'s: random SMC3 modes of another
hold and band, filling and venting of each chamber with the piston pressed on one end stop (one
bag per stop, no closing-delay gaps), slow pulsed pushes of other pulses; `excite`'s own
experiments run on the same plant too. The readings are in the base file's frame (the encoder
zeroed at the A stop plus the base file's y_a0), the bags record that frame, no controller
name and no internals: what another simulator writing `write_run` would give. Used by the
identification tests and `benchmarks/identify.py`.
"""

from __future__ import annotations

from dataclasses import replace
import math
from pathlib import Path
from typing import Callable, Mapping

import numpy as np
import yaml

from pneumatic_servo.control.excitation import make_excitation, run_trajectory
from pneumatic_servo.model.params import CylinderParams
from pneumatic_servo.model.plant import Plant
from pneumatic_servo.record import Run
from pneumatic_servo.resources import config_path
from pneumatic_servo.signals import Reference, Sample, ValveCommand
from pneumatic_servo.wire.bag import FRAME_KEY


def write_cylinder(directory: Path, base: str, name: str,
                   values: Mapping[str, float]) -> Path:
    """Write config/<base>.yaml as `directory`/<name>.yaml, named `name`, with {'a.b': value}."""
    doc = yaml.safe_load(config_path(base).read_text(encoding='utf-8'))
    doc['name'] = name
    for path, value in values.items():
        *parents, key = path.split('.')
        node = doc
        for part in parents:
            node = node[part]
        node[key]['value'] = value
    out = directory / f'{name}.yaml'
    out.write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')
    return out


#: The unmodelled differences: substeps, true sensor filter [Hz], chamber leak time constant
#: [s] (gauge pressure decays as exp(-t/tau) with the valves closed), supply droop per open
#: fill valve [-].
SUBSTEPS = 10
FILTER_HZ = 100.0
LEAK_TAU = 200.0
DROOP = 0.01

_CLOSED: ValveCommand = (False, False, False, False)
_PUSH: ValveCommand = (True, False, False, True)
_PULL: ValveCommand = (False, True, True, False)
_MODES = (_CLOSED, _PUSH, _PULL)


class ForeignPlant(Plant):
    """The package's plant with a leak from each chamber and a drooping supply."""

    def __init__(self, params: CylinderParams, *, seed: int, leak_tau: float = LEAK_TAU,
                 droop: float = DROOP, substeps: int = SUBSTEPS,
                 filter_hz: float = FILTER_HZ) -> None:
        params = replace(params, sensors=replace(params.sensors, pressure_filter_hz=filter_hz))
        super().__init__(params, seed=seed, substeps=substeps)
        self.leak = math.exp(-params.dt / leak_tau)
        self.droop = droop
        self.nominal_ps = params.ps

    def step(self, u: ValveCommand) -> Sample:
        """Droop the supply by the open fill valves, step, then leak both chambers."""
        self._ps = self.nominal_ps * (1.0 - self.droop * (int(u[0]) + int(u[2])))
        sample = super().step(u)
        p0 = self._p0
        self._pa = p0 + (self._pa - p0) * self.leak
        self._pb = p0 + (self._pb - p0) * self.leak
        return sample


Program = Callable[[int, Sample], ValveCommand]


def record(truth: CylinderParams, base: CylinderParams, program: Program, seconds: float,
           y0: float, seed: int, **differences: float) -> Run:
    """
    Run `program(k, reading)` open loop on the foreign plant of `truth`; return its run.

    `differences` override the plant's (leak_tau, droop, substeps, filter_hz), e.g. to see
    one alone.
    """
    plant = ForeignPlant(truth, seed=seed, **differences)
    offset = base.geometry.y_a0 - truth.geometry.y_a0
    run = Run(controller='', metadata={FRAME_KEY: repr(base.geometry.y_a0)})
    sample = plant.reset(y0)
    for k in range(round(seconds / truth.dt)):
        reading = replace(sample, y=sample.y + offset)
        u = program(k, reading)
        run.samples.append(reading)
        run.references.append(Reference(reading.t, reading.y))
        run.commands.append(u)
        sample = plant.step(u)
    return run


def random_modes(base: CylinderParams, seed: int, hold: float = 0.05,
                 band: tuple[float, float] = (0.3, 0.7)) -> Program:
    """Random SMC3 modes held `hold` s, pushed back inside `band` (fractions of the stroke)."""
    rng = np.random.default_rng(1000 + seed)
    geo = base.geometry
    low, high = (geo.y_a0 + f * geo.stroke for f in band)
    steps = round(hold / base.dt)
    state = {'mode': 0}

    def program(k: int, sample: Sample) -> ValveCommand:
        y = sample.y
        if k % steps == 0:
            state['mode'] = int(rng.integers(0, 3))
        if y > high:
            return _PULL
        if y < low:
            return _PUSH
        return _MODES[state['mode']]
    return program


def at_stop(base: CylinderParams, end: str) -> tuple[Program, float]:
    """
    Return a program pressing the piston on stop `end`, then filling and venting each chamber.

    At 'b' chamber A is the large one, at 'a' chamber B; also returns its length [s].
    """
    dt = base.dt
    fill_l, vent_l, fill_s, vent_s = (0, 1, 2, 3) if end == 'b' else (2, 3, 0, 1)
    phases = ((1.0, (fill_l, vent_s)), (0.8, (vent_l, vent_s)), (0.7, (fill_l, vent_s)),
              (0.5, (fill_s,)), (0.6, (vent_s,)), (0.8, (vent_l,)))
    bounds = np.cumsum([round(s / dt) for s, _ in phases])

    def program(k: int, sample: Sample) -> ValveCommand:
        i = int(np.searchsorted(bounds, k, side='right'))
        u = [False] * 4
        for valve in phases[min(i, len(phases) - 1)][1]:
            u[valve] = True
        return (u[0], u[1], u[2], u[3])
    return program, float(bounds[-1] * dt)


def slow_pushes(base: CylinderParams, pulse_on: float = 0.006, period: float = 0.03,
                distance: float = 0.008, rest: float = 0.3) -> Program:
    """Pulsed fills against a venting chamber until the piston slid `distance`, both ways."""
    dt = base.dt
    on, per, rest_n = round(pulse_on / dt), round(period / dt), round(rest / dt)
    state = {'dir': 1, 'start': None, 'k0': 0, 'resting': True}

    def program(k: int, sample: Sample) -> ValveCommand:
        y = sample.y
        if state['resting']:
            if k - state['k0'] < rest_n:
                return (False, True, False, True)
            state.update(resting=False, start=y, k0=k)
        if (y - state['start']) * state['dir'] >= distance:
            state.update(resting=True, k0=k, dir=-state['dir'])
            return (False, True, False, True)
        pulse = (k - state['k0']) % per < on
        return (pulse, False, False, True) if state['dir'] > 0 else (False, True, pulse, False)
    return program


def excite_program(kind: str, base: CylinderParams, seed: int = 0) -> tuple[Program, float]:
    """Return `excite`'s experiment `kind` (for the base file) as a program, and its length."""
    gains = {'seed': float(seed)} if kind == 'random' else {}
    experiment = make_excitation(f'excite_{kind}', base, gains)
    _, seconds = run_trajectory(experiment, base)
    return (lambda k, sample: experiment.step(sample, None)), seconds


def excite_runs(truth: CylinderParams, base: CylinderParams,
                seed: int = 0) -> list[tuple[str, Run]]:
    """
    Return the named runs of `excite`'s experiments on the foreign plant of `truth`.

    `seed` shifts the random experiments' seeds and the plants' (0: the documented figures).
    """
    geo = truth.geometry
    mid = geo.y_a0 + 0.5 * geo.stroke
    runs = []
    for kind, s in (('random', seed), ('random', seed + 1), ('push', 0), ('endstop', 0)):
        program, seconds = excite_program(kind, base, s)
        runs.append((f'excite_{kind}{s}', record(truth, base, program, seconds, mid,
                                                 20 + (s if kind == 'random' else seed))))
    return runs


def foreign_runs(truth: CylinderParams, base: CylinderParams,
                 seed: int = 0) -> list[tuple[str, Run]]:
    """
    Return the named runs of every foreign experiment on the plant of `truth`.

    `seed` shifts the random modes' seeds and the plants' (0: the documented figures).
    """
    geo = truth.geometry
    mid = geo.y_a0 + 0.5 * geo.stroke
    runs = [(f'modes{s}', record(truth, base, random_modes(base, s), 4.0, mid, s))
            for s in (seed, seed + 1, seed + 2)]
    for end in ('b', 'a'):
        program, seconds = at_stop(base, end)
        runs.append((f'stop_{end}', record(truth, base, program, seconds, mid, 10 + seed)))
    runs.append(('pushes', record(truth, base, slow_pushes(base), 8.0, mid, 11 + seed)))
    return runs
