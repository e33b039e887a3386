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
Monte Carlo model perturbations: seeded scale factors on groups of cylinder parameters.

Each group (friction, dead volumes, valve delays, flow coefficients, supply pressure) is one
dimensionless factor per run, drawn from its own distribution with its own random stream
(seed, sample, group), so that enabling a group never changes another group's draws and the
same sample index gives the same plant in every setting (common random numbers: controllers
are compared on the same perturbed plants). A factor of 1 is the published value.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import Any, Mapping

import numpy as np

from pneumatic_servo.errors import ConfigError
from pneumatic_servo.model.params import ClassicalFriction, CylinderParams, HfcFriction

#: The perturbation groups, in table-column order; what each factor scales is in `perturb`.
GROUPS = ('friction', 'dead_volumes', 'valve_delays', 'flow_coefficients', 'supply_pressure')
DISTRIBUTIONS = ('uniform', 'normal')
#: The largest factor a distribution may reach (x10 is no longer a perturbation of this rig).
MAX_FACTOR = 10.0
#: A normal factor is clipped to mean +- CLIP_STD standard deviations (and must stay > 0 there).
CLIP_STD = 3.0


@dataclass(frozen=True)
class Distribution:
    """A factor's distribution: uniform on [a, b], or normal (mean a, std b) clipped at 3 std."""

    kind: str
    a: float
    b: float

    def draw(self, rng: np.random.Generator) -> float:
        """Return one factor drawn with `rng`."""
        if self.kind == 'uniform':
            return float(rng.uniform(self.a, self.b))
        x = float(rng.normal(self.a, self.b))
        return min(max(x, self.a - CLIP_STD * self.b), self.a + CLIP_STD * self.b)


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value):
        raise ConfigError(f'{where} = {value!r} is not a finite number')
    return float(value)


def read_distribution(doc: Any, where: str) -> Distribution:
    """Validate `{distribution: uniform, low, high}` or `{distribution: normal, mean, std}`."""
    if not isinstance(doc, Mapping):
        raise ConfigError(f'{where} = {doc!r} must be a mapping {{distribution: uniform, low, '
                          f'high}} or {{distribution: normal, mean, std}}')
    kind = doc.get('distribution')
    if kind not in DISTRIBUTIONS:
        raise ConfigError(f'{where}.distribution = {kind!r} is unknown; choose one of '
                          f'{", ".join(DISTRIBUTIONS)}')
    names = ('low', 'high') if kind == 'uniform' else ('mean', 'std')
    unknown = sorted(str(k) for k in doc if k not in ('distribution', *names))
    if unknown:
        raise ConfigError(f'{where}: unknown key(s) {", ".join(unknown)}; allowed: '
                          f'distribution, {", ".join(names)}')
    for name in names:
        if name not in doc:
            raise ConfigError(f'{where}: missing field {name}')
    # + 0.0: a std of -0.0 is zero (numpy's normal refuses its sign bit)
    a, b = (_number(doc[n], f'{where}.{n}') + 0.0 for n in names)
    if kind == 'uniform':
        if not 0.0 < a <= b <= MAX_FACTOR:
            raise ConfigError(f'{where}: low = {a!r}, high = {b!r} must satisfy 0 < low <= '
                              f'high <= {MAX_FACTOR:g} (dimensionless factors)')
    elif not (b >= 0.0 and a - CLIP_STD * b > 0.0 and a + CLIP_STD * b <= MAX_FACTOR):
        raise ConfigError(f'{where}: mean = {a!r}, std = {b!r} must keep mean +- {CLIP_STD:g} '
                          f'std inside (0, {MAX_FACTOR:g}] (std >= 0; factors are clipped '
                          f'there)')
    return Distribution(kind, a, b)


def draw_factors(distributions: Mapping[str, Distribution], seed: int,
                 sample: int) -> dict[str, float]:
    """Return the factor of every group for Monte Carlo `sample` (1.0 for groups not drawn)."""
    factors = {}
    for index, group in enumerate(GROUPS):
        dist = distributions.get(group)
        rng = np.random.default_rng([seed, sample, index])
        factors[group] = dist.draw(rng) if dist is not None else 1.0
    return factors


def _scale_friction(friction: Any, f: float) -> Any:
    if isinstance(friction, HfcFriction):
        names = ('fs0_p', 'fs0_n', 'alpha_p', 'alpha_n', 'fc0_p', 'fc0_n', 'beta_p', 'beta_n',
                 'cv_p', 'cv_n')
    elif isinstance(friction, ClassicalFriction):
        names = ('fs', 'fc', 'cv')
    else:
        raise TypeError(f'unknown friction model {type(friction).__name__}')
    return replace(friction, **{n: getattr(friction, n) * f for n in names})


def perturb(cylinder: CylinderParams, factors: Mapping[str, float]) -> CylinderParams:
    """
    Return `cylinder` with its parameter groups scaled.

    friction: every force term (static, Coulomb, their pressure slopes, viscous; not the
    Stribeck velocity); dead_volumes: both chambers'; valve_delays: both valves' opening and
    closing delays; flow_coefficients: both valves' filling (choked and unchoked) and discharge
    coefficients; supply_pressure: Ps.
    """
    f = {g: float(factors.get(g, 1.0)) for g in GROUPS}
    geometry = replace(cylinder.geometry,
                       dead_volume_a=cylinder.geometry.dead_volume_a * f['dead_volumes'],
                       dead_volume_b=cylinder.geometry.dead_volume_b * f['dead_volumes'])

    def valve(v: Any) -> Any:
        return replace(v, c_fill=v.c_fill * f['flow_coefficients'],
                       c_dis=v.c_dis * f['flow_coefficients'],
                       c_choked_fill=v.c_choked_fill * f['flow_coefficients'],
                       tau_open=v.tau_open * f['valve_delays'],
                       tau_close=v.tau_close * f['valve_delays'])

    valves = replace(cylinder.valves, a=valve(cylinder.valves.a), b=valve(cylinder.valves.b))
    return replace(cylinder, geometry=geometry, valves=valves,
                   friction=_scale_friction(cylinder.friction, f['friction']),
                   ps=cylinder.ps * f['supply_pressure'])
