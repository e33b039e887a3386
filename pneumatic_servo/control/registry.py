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
Build any controller by name: `make_controller('smc7', cylinder, hold_ms=5)`.

Adding a controller is one entry in `_BUILDERS`: name -> 'module:function'. The function is
imported when first used and is called as
`builder(cylinder, *, model_mass=..., estimator=..., overrides=...) -> Controller`; it reads and
validates its own gains (and overrides) and raises ConfigError for bad values. A registered
controller whose module is not installed yet is left out of `available_controllers()`.
"""

from __future__ import annotations

import importlib
import math
from typing import Any, Callable, Mapping

from pneumatic_servo.control.base import Controller, Gain
from pneumatic_servo.control.estimator import ESTIMATORS
from pneumatic_servo.control.hold import ZeroOrderHold

_BUILDERS: dict[str, str] = {
    'smc3': 'pneumatic_servo.control.smc:build_smc3',
    'smc7': 'pneumatic_servo.control.smc:build_smc7',
    'smci3': 'pneumatic_servo.control.smc:build_smci3',
    'smci7': 'pneumatic_servo.control.smc:build_smci7',
    'dvmpc': 'pneumatic_servo.control.dvmpc.controller:build',
}

#: Every registered controller name (some may not be importable yet: see available_controllers).
CONTROLLERS: tuple[str, ...] = tuple(_BUILDERS)

#: The open-loop excitation experiments (control/excitation.py), built like controllers but
#: left out of `available_controllers()` so that comparisons and gain tables skip them.
_EXPERIMENT_BUILDERS: dict[str, str] = {
    'excite_random': 'pneumatic_servo.control.excitation:build_random',
    'excite_push': 'pneumatic_servo.control.excitation:build_push',
    'excite_endstop': 'pneumatic_servo.control.excitation:build_endstop',
}
EXPERIMENTS: tuple[str, ...] = tuple(_EXPERIMENT_BUILDERS)
_BUILDERS.update(_EXPERIMENT_BUILDERS)


def _builder(name: str) -> Callable[..., Controller] | None:
    """Import the builder of `name`; None if its module does not exist (not yet written)."""
    module_name, func = _BUILDERS[name].split(':')
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name == module_name:
            return None
        raise
    return getattr(module, func)


def available_controllers() -> tuple[str, ...]:
    """Return the registered controller names whose builder can be imported, in registry order."""
    return tuple(name for name in CONTROLLERS if _builder(name) is not None)


def runnable() -> tuple[str, ...]:
    """Return every name `make_controller` builds: the available controllers and experiments."""
    return available_controllers() + EXPERIMENTS


def hold_steps(hold_ms: Any, dt: float) -> int:
    """Return the ZOH length in samples for hold_ms; ValueError unless it is a whole multiple."""
    period_ms = dt * 1e3
    ok = (not isinstance(hold_ms, bool) and isinstance(hold_ms, (int, float))
          and math.isfinite(hold_ms) and hold_ms >= 0)
    steps = round(hold_ms / period_ms) if ok else 0
    if not ok or abs(steps * period_ms - hold_ms) > 1e-9 * max(1.0, abs(hold_ms)):
        raise ValueError(f'hold_ms = {hold_ms!r} is not allowed: the zero-order hold must be a '
                         f'non-negative integer multiple of the sample period {period_ms:g} ms '
                         f'(0 = no hold)')
    return steps


def gain_table(name: str, cylinder: Any, hold_ms: int = 0) -> tuple[Gain, ...]:
    """
    Return the settings controller (or experiment) `name` takes, from its own module's table.

    `cylinder` (CylinderParams) picks DVMPC's weights (by its kind of friction) and `hold_ms`
    their table; the sliding-mode gains and the experiments' settings depend on neither.
    """
    if name == 'dvmpc':
        from pneumatic_servo.control.dvmpc import controller as dvmpc
        return dvmpc.gain_table(dvmpc.weights_for(cylinder), hold_ms)
    if name in EXPERIMENTS:
        from pneumatic_servo.control import excitation
        return excitation.gain_table(name)
    if name in _BUILDERS:
        from pneumatic_servo.control import smc
        return smc.gain_table(name)
    raise ValueError(f'controller = {name!r} is unknown: valid controllers are '
                     f'{", ".join(available_controllers())} (experiments: '
                     f'{", ".join(EXPERIMENTS)})')


def make_controller(name: str, cylinder: Any, *, hold_ms: int = 0,
                    model_mass: float | None = None, estimator: str = 'filtered',
                    overrides: Mapping[str, float] | None = None) -> Controller:
    """
    Build controller `name` for `cylinder` (a CylinderParams), wrapped in a ZeroOrderHold.

    The wrapper is there even without a hold (hold_ms = 0: it computes every sample), so that
    the internals always end with 'held' and a run's schema does not depend on hold_ms.

    Its arguments:
        name: one of `available_controllers()`.
        cylinder: the cylinder's parameters (the controller uses its dt, P0 and, if
            model-based, its geometry and valves).
        hold_ms: zero-order hold period in ms, a non-negative multiple of the sample period.
        model_mass: the moving mass (kg) a model-based controller assumes (the plant's may
            differ to test robustness; None: the cylinder's `mass`); model-free controllers
            ignore it.
        estimator: 'filtered' (encoder only) or 'ideal' (plant truth, simulation diagnosis).
        overrides: gain name -> SI value, validated against the config's ranges.

    Raises ValueError for an unknown name or estimator or a bad hold_ms or model_mass, and
    ConfigError for an invalid gain in the config file or in overrides.
    """
    builder = _builder(name) if name in _BUILDERS else None
    if builder is None:
        raise ValueError(f'controller = {name!r} is unknown: valid controllers are '
                         f'{", ".join(available_controllers())} (experiments: '
                         f'{", ".join(EXPERIMENTS)})')
    if estimator not in ESTIMATORS:
        raise ValueError(f'estimator = {estimator!r} is unknown: valid estimators are '
                         f'{", ".join(ESTIMATORS)}')
    if model_mass is None:
        model_mass = cylinder.mass
    if isinstance(model_mass, bool) or not isinstance(model_mass, (int, float)) \
            or not (math.isfinite(model_mass) and model_mass > 0.0):
        raise ValueError(f'model_mass = {model_mass!r} kg must be a finite number > 0')
    steps = hold_steps(hold_ms, cylinder.dt)
    extra = {'hold_steps': steps} if getattr(builder, 'needs_hold', False) else {}
    controller = builder(cylinder, model_mass=float(model_mass), estimator=estimator,
                         overrides=dict(overrides) if overrides else None, **extra)
    return ZeroOrderHold(controller, steps)
