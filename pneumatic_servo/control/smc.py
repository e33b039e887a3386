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
Sliding-mode controllers SMC3, SMC7 (thesis 4.2) and SMCI3, SMCI7 (thesis 4.3).

Error e = y - y_d (notes.md erratum 10); its derivatives come from the estimator
(`pneumatic_servo.control.estimator`) minus the reference's v and a.

- SMC3/SMC7 surface (4.2.9)/(4.2.16): s = e''/w^2 + 2 z e'/w + e, in m; eps, beta in m.
- SMCI3/SMCI7 surface (4.3.1): s = e''/w^3 + 3 z e'/w^2 + 3 z^2 e/w + I, I = integral of e dt,
  in m s; eps, beta, e_limit in m s. The thesis prints "eps = 5 mm, beta = 20 mm" for SMCI;
  as s is in m s we read them as 5e-3 m s and 20e-3 m s (the same numbers in mm s). At rest
  with I = 0 that is a deadband |e| <= eps w / (3 z^2) = 0.33 mm, of the same size as SMC's
  0.5 mm, which is what the thesis' "reduced steady-state error" needs; the other reading
  (scaling eps by some time) has no basis in the text.
- I is clamped to |I| <= e_limit (4.3.2) at every sample (conditional integration: at the bound
  it stops accumulating in the saturating direction and unwinds as soon as e changes sign).
  Both the estimator and I run at every sample, also inside a zero-order hold (`observe`).
- Three modes (4.2.10): s > eps -> mode 3 (pull), s < -eps -> mode 2 (push), else mode 1.
- Seven modes (Table 4.2.2 with erratum 9): s < -beta -> 6; -beta <= s < -eps -> 2 if E1 > 0
  else 4; |s| <= eps -> 1; eps < s <= beta -> 5 if E1 > 0 else 3; s > beta -> 7, with
  E1 = (Ps + P0) - (Pa + Pb), Ps the measured supply pressure (sample.ps). The timeout tau is a
  minimum dwell: inside one region the controller switches between its two candidate modes
  only once the current mode has been held for tau; changes of region are immediate.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

from pneumatic_servo.control.base import Controller, Gain
from pneumatic_servo.control.estimator import make_estimator
from pneumatic_servo.control.modes import SMC3_MODES, SMC7_MODES
from pneumatic_servo.errors import ConfigError
from pneumatic_servo.model.params import check_keys, load_yaml, read_quantity
from pneumatic_servo.resources import config_path
from pneumatic_servo.signals import Reference, Sample, Truth, ValveCommand

#: Names of the sliding-mode controllers this module builds.
SMC_NAMES = ('smc3', 'smc7', 'smci3', 'smci7')

# Gain name -> (unit, low, high, low_open, high_open); the unit of eps/beta depends on the surface.
# omega from 0.1 rad/s (a 10 s surface time constant, far below any tuning range): the surface's
# 1/omega**3 must stay finite (omega = 1e-235 made it a division by zero).
_RANGES: dict[str, tuple[str, float, float, bool, bool]] = {
    'omega': ('rad/s', 0.1, 1e4, False, False),
    'zeta': ('1', 0.0, 100.0, True, False),
    'eps': ('', 0.0, 0.1, True, False),
    'beta': ('', 0.0, 0.5, True, False),
    'tau': ('s', 0.0, 1.0, False, False),
    'e_limit': ('m s', 0.0, 1.0, True, False),
    'cutoff': ('Hz', 0.0, 1e4, True, False),
}
_GAINS = {
    'smc3': ('omega', 'zeta', 'eps'),
    'smc7': ('omega', 'zeta', 'eps', 'beta', 'tau'),
    'smci3': ('omega', 'zeta', 'eps', 'e_limit'),
    'smci7': ('omega', 'zeta', 'eps', 'beta', 'tau', 'e_limit'),
}
_TIME_TOL = 1e-9  # s, float slack when comparing a dwell time with tau


def gain_names(name: str) -> tuple[str, ...]:
    """Return the gain names of controller `name` that the config and `overrides` accept."""
    return _GAINS[name] + ('cutoff',)


def gain_unit(name: str, gain: str) -> str:
    """Return the SI unit of gain `gain` of SMC `name` (eps and beta depend on the surface)."""
    return _spec(name, gain)[0]


def _spec(name: str, gain: str) -> tuple[str, float, float, bool, bool]:
    unit, low, high, low_open, high_open = _RANGES[gain]
    if not unit:
        unit = 'm s' if name.startswith('smci') else 'm'
    return unit, low, high, low_open, high_open


def gain_table(name: str) -> tuple[Gain, ...]:
    """Return the gains of SMC `name`: the published defaults with their units and ranges."""
    defaults = load_gains(name)
    out = []
    for gain in gain_names(name):
        unit, low, high, low_open, high_open = _spec(name, gain)
        out.append(Gain(gain, defaults[gain], unit, low, high, low_open, high_open))
    return tuple(out)


def load_gains(name: str, path: str | Path | None = None,
               overrides: Mapping[str, float] | None = None) -> dict[str, float]:
    """
    Read and validate the gains of SMC `name` from controllers.yaml, then apply overrides.

    Returns SI values keyed by `gain_names(name)` ('cutoff' is the estimator's low-pass
    cut-off). Every value, from the file or an override, is checked against the same range;
    errors are ConfigError naming the file (or 'overrides'), the field, the value and the range.
    """
    file = Path(path) if path is not None else config_path('controllers')
    doc = load_yaml(file)
    check_keys(doc, name, _GAINS[name], file)
    check_keys(doc, 'estimator', ('cutoff',), file)
    gains: dict[str, float] = {}
    for gain in gain_names(name):
        unit, low, high, low_open, high_open = _spec(name, gain)
        where = 'estimator.cutoff' if gain == 'cutoff' else f'{name}.{gain}'
        gains[gain] = read_quantity(doc, where, unit, low, high, file,
                                    low_open=low_open, high_open=high_open)
    if overrides:
        allowed = gain_names(name)
        for gain, value in overrides.items():
            if gain not in allowed:
                raise ConfigError(f'overrides: unknown gain {gain!r} for {name}; '
                                  f'allowed: {", ".join(allowed)}')
            unit, low, high, low_open, high_open = _spec(name, gain)
            leaf = {gain: {'value': value, 'unit': unit, 'source': 'override'}}
            gains[gain] = read_quantity(leaf, gain, unit, low, high, f'overrides ({name})',
                                        low_open=low_open, high_open=high_open)
    if 'beta' in gains and not gains['beta'] > gains['eps']:
        unit = _spec(name, 'beta')[0]
        raise ConfigError(f'{file}: {name}.beta = {gains["beta"]!r} {unit} must exceed '
                          f'{name}.eps = {gains["eps"]!r} {unit} (the outer deadband beta '
                          f'encloses eps, Table 4.2.2)')
    return gains


class SlidingModeController(Controller):
    """SMC3, SMC7, SMCI3 or SMCI7, chosen by `name`; see the module docstring for the laws."""

    __slots__ = ('_est', '_dt', '_p0', '_seven', '_integral', '_c2', '_c1', '_c0', '_eps',
                 '_beta', '_tau', '_e_limit', '_table', '_e', '_e_int', '_s', '_e1', '_mode',
                 '_since')

    def __init__(self, name: str, *, omega: float, zeta: float, eps: float, p0: float,
                 dt: float, beta: float = math.inf, tau: float = 0.0,
                 e_limit: float = 0.0, estimator: str = 'filtered', cutoff: float = 50.0):
        if name not in SMC_NAMES:
            raise ValueError(f'sliding-mode controller {name!r} is unknown: valid names are '
                             f'{", ".join(SMC_NAMES)}')
        est = make_estimator(estimator, dt, cutoff)
        seven = name.endswith('7')
        integral = name.startswith('smci')
        names = ['s', 'mode', 'e', 'v_est', 'a_est']
        if seven:
            names.append('e1')
        if integral:
            names.append('e_int')
        super().__init__(name, tuple(names), est.needs_truth)
        self._est = est
        self._dt = float(dt)
        self._p0 = float(p0)
        self._seven = seven
        self._integral = integral
        if integral:   # (4.3.1)
            self._c2 = 1.0 / omega ** 3
            self._c1 = 3.0 * zeta / omega ** 2
            self._c0 = 3.0 * zeta ** 2 / omega
        else:          # (4.2.9)
            self._c2 = 1.0 / omega ** 2
            self._c1 = 2.0 * zeta / omega
            self._c0 = 1.0
        self._eps = float(eps)
        self._beta = float(beta)
        self._tau = float(tau)
        self._e_limit = float(e_limit)
        self._table = SMC7_MODES if seven else SMC3_MODES
        self.reset()

    def reset(self) -> None:
        """Clear the estimator, the integral and the dwell timer; start in mode 1."""
        self._est.reset()
        self._e = 0.0
        self._e_int = 0.0
        self._s = 0.0
        self._e1 = 0.0
        self._mode = 1
        self._since = -math.inf

    def observe_truth(self, truth: Truth) -> None:
        """Hand the plant's true state to the estimator (used by 'ideal' only)."""
        self._est.observe_truth(truth)

    def observe(self, sample: Sample, ref: Reference) -> None:
        """Update the estimator and the integral for a sample inside a hold."""
        self._est.update(sample.t, sample.y)
        e = sample.y - ref.y
        self._e = e
        if self._integral:
            self._integrate(e)

    def _integrate(self, e: float) -> None:
        lim = self._e_limit
        i = self._e_int + e * self._dt
        if i > lim:
            i = lim
        elif i < -lim:
            i = -lim
        self._e_int = i

    def step(self, sample: Sample, ref: Reference) -> ValveCommand:
        """Update the estimates, evaluate s and return the valve command of the chosen mode."""
        est = self._est
        est.update(sample.t, sample.y)
        e = sample.y - ref.y
        self._e = e
        if self._integral:
            self._integrate(e)
        s = (self._c2 * (est.a - ref.a) + self._c1 * (est.v - ref.v) + self._c0 * e
             + self._e_int)
        self._s = s
        eps = self._eps
        if not self._seven:
            mode = 3 if s > eps else (2 if s < -eps else 1)
        else:
            beta = self._beta
            e1 = (sample.ps + self._p0) - (sample.pa + sample.pb)
            self._e1 = e1
            if s > beta:
                mode = 7
            elif s > eps:
                mode = self._dwell(5 if e1 > 0.0 else 3, 5, 3, sample.t)
            elif s >= -eps:
                mode = 1
            elif s >= -beta:
                mode = self._dwell(2 if e1 > 0.0 else 4, 2, 4, sample.t)
            else:
                mode = 6
            if mode != self._mode:
                self._since = sample.t
        self._mode = mode
        return self._table[mode - 1]

    def _dwell(self, wanted: int, first: int, second: int, t: float) -> int:
        """Keep the current candidate of a two-mode region until it has been held for tau."""
        current = self._mode
        if current != wanted and (current == first or current == second) \
                and t - self._since < self._tau - _TIME_TOL:
            return current
        return wanted

    def internals(self) -> dict[str, float]:
        """Return s, mode, e, v_est, a_est (+ e1 for 7 modes, + e_int for SMCI), last step."""
        est = self._est
        d = {'s': self._s, 'mode': float(self._mode), 'e': self._e, 'v_est': est.v,
             'a_est': est.a}
        if self._seven:
            d['e1'] = self._e1
        if self._integral:
            d['e_int'] = self._e_int
        return d


def _build(name: str, cylinder: Any, *, model_mass: float, estimator: str,
           overrides: Mapping[str, float] | None) -> SlidingModeController:
    """
    Build SMC `name` for `cylinder` (uses its dt and P0) with the config's gains.

    The sliding-mode laws need no plant model, so `model_mass` is accepted and unused.
    """
    del model_mass
    gains = load_gains(name, overrides=overrides)
    nyquist = 0.5 / cylinder.dt
    if not gains['cutoff'] < nyquist:
        raise ConfigError(f'estimator.cutoff = {gains["cutoff"]!r} Hz is out of range '
                          f'(0, {nyquist:g}) Hz: it must lie below the Nyquist frequency '
                          f'of dt = {cylinder.dt:g} s')
    return SlidingModeController(name, p0=cylinder.gas.p0, dt=cylinder.dt,
                                 estimator=estimator, **gains)


def build_smc3(cylinder: Any, **kwargs: Any) -> SlidingModeController:
    """Registry builder for SMC3."""
    return _build('smc3', cylinder, **kwargs)


def build_smc7(cylinder: Any, **kwargs: Any) -> SlidingModeController:
    """Registry builder for SMC7."""
    return _build('smc7', cylinder, **kwargs)


def build_smci3(cylinder: Any, **kwargs: Any) -> SlidingModeController:
    """Registry builder for SMCI3."""
    return _build('smci3', cylinder, **kwargs)


def build_smci7(cylinder: Any, **kwargs: Any) -> SlidingModeController:
    """Registry builder for SMCI7."""
    return _build('smci7', cylinder, **kwargs)
