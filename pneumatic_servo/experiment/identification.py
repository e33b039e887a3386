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
Identification of a cylinder's parameters from recorded bags (thesis 3.5, 3.6), ROS-free.

Each fit uses scipy.optimize.least_squares and gives each parameter a standard error:

- Valves and dead volumes, per chamber (3.6): the chamber's pressure is replayed with the
  plant's own valve and chamber equations (`model.valves`, compiled as they are by numba) from
  the recorded valve commands and the *measured* piston position, through the base file's
  sensor filter, and compared with the recorded pressure. Free: c_fill, c_choked_fill, c_dis
  and the dead volume (log-parameterised). The opening delay acts in whole samples: the
  coefficients are fitted per sample count, walking downhill from the base file's; then the
  closing delay and the opening delay by grid searches. A delay is only known to the interval
  of equal fits: its centre is the estimate, the interval's uniform standard deviation its
  standard error. zeta_choked stays the base file's (the thesis read it off a curve). The
  volumes are measured from the recorded end-stop readings (the extremes of any end-stop bag,
  else the base file's y_a0 and y_b0).
- Friction (3.5): the position is filtered with a zero-phase low-pass (scipy.signal.filtfilt,
  2nd-order Butterworth, `cutoff_hz`) and differentiated by central differences (np.gradient)
  for velocity and acceleration; the pressures go through the inverse of the sensor's RC
  filter and the same zero-phase filter, so that all signals share one delay-free filter. The
  friction estimate (3.5.1) F_f = Pa Aa - Pb Ab - P0 (Aa - Ab) - M a of the samples that slide
  faster than STRIBECK_FACTOR Stribeck velocities, away from the stroke ends, gives the
  Coulomb level, dP slope and viscous coefficient (per direction for the dP-dependent model
  3.5.3-3.5.7, shared for the classical 3.5.2; with `mass`, M too) by linear least squares;
  slow breakaways from rest give the static level (see `identify_friction` for what is kept
  from the base file, and why). R^2 (3.5.6) is reported per direction on all sliding samples.

Standard errors come from the Jacobian at the optimum, s^2 (J^T J)^-1, inflated by the
number of samples per independent sample of the filtered signals (fs / (2 f_c) for friction,
fs / (2 f_RC) for the pressures), since neighbouring residuals are correlated. The kinetic
friction's add in quadrature the change of each value when the low-pass is FILTER_CHECK times
lower (the filtering's bias, which the noise does not show); the static level's is the
standard error of the mean over the breakaways with the bracketing pulse's width in
quadrature (`_static_error`). A parameter whose relative
standard error exceeds `MAX_RELATIVE_SE` is refused (IdentificationError), not written; too
little excitation for a fit is refused before it, naming the experiment to record.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path
import types
from typing import Any, Iterable, Sequence

import numba
import numpy as np
from scipy import optimize, signal

from pneumatic_servo.model import valves as _valves
from pneumatic_servo.model.params import CylinderParams, load_yaml, STD_ERROR_KEY
from pneumatic_servo.model.sensors import rc_alpha
from pneumatic_servo.record import Run
from pneumatic_servo.wire.bag import read_run

FRICTION_MODELS = ('hfc', 'classical')
#: What `identify` may estimate; 'mass' is optional.
GROUPS = ('friction', 'valves', 'mass')
#: A parameter with a larger relative standard error is refused as not identified.
MAX_RELATIVE_SE = 0.5
#: Samples closer than this to a stroke end are left out of the friction fit [m].
END_MARGIN = 0.005
#: Fewest sliding samples per direction the friction fit accepts.
MIN_SLIDING = 200
#: Fewest samples with a chamber's fill (and vent) valve open that the valve fit accepts.
MIN_FLOWING = 100
#: Delay grid step [s] and range of the grid search.
DELAY_STEP = 2.5e-4
DELAY_MAX = 0.02


class IdentificationError(ValueError):
    """The bags cannot give a parameter (too little excitation, unreadable): says which, why."""


@dataclass(frozen=True)
class Estimate:
    """One identified parameter: its config field, SI value, unit, standard error and data."""

    field: str
    value: float
    unit: str
    std_error: float
    note: str


@dataclass
class Identification:
    """All estimates of one `identify` call, with the friction fit's R^2 per direction."""

    estimates: list[Estimate] = field(default_factory=list)
    r2: dict[str, float] = field(default_factory=dict)
    bags: tuple[str, ...] = ()
    friction_model: str = 'hfc'


# ---------------------------------------------------------------------------------------------
# Recorded data
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class BagData:
    """The arrays of one bag: t [s], y [m], pa, pb, ps [Pa] and the commands (n x 4 bool)."""

    name: str
    t: np.ndarray
    y: np.ndarray
    pa: np.ndarray
    pb: np.ndarray
    ps: np.ndarray
    u: np.ndarray
    controller: str


def bag_data(name: str, run: Run) -> BagData:
    """Return the arrays of a run read from bag `name`; IdentificationError if unusable."""
    n = min(len(run.samples), len(run.commands))
    if n < 10:
        raise IdentificationError(f'{name}: only {n} samples with a valve command')
    s = run.samples[:n]
    arrays = {k: np.array([getattr(x, k) for x in s], dtype=float)
              for k in ('t', 'y', 'pa', 'pb', 'ps')}
    if not all(np.all(np.isfinite(a)) for a in arrays.values()):
        raise IdentificationError(f'{name}: non-finite samples')
    return BagData(name=name, u=np.array(run.commands[:n], dtype=bool).reshape(-1, 4),
                   controller=run.controller, **arrays)


def read_bags(paths: Iterable[str | Path]) -> list[BagData]:
    """Read every bag (BagError names a bad one) into arrays."""
    return [bag_data(str(p), read_run(p)) for p in paths]


# ---------------------------------------------------------------------------------------------
# Valves and dead volumes: pressure replay at the measured position
# ---------------------------------------------------------------------------------------------

def _compiled_advance() -> Any:
    """Compile `model.valves.advance_pressure` itself with numba: one source of the physics."""
    scope = dict(_valves.__dict__)
    scope['fill_flow'] = numba.njit(_valves.fill_flow)
    scope['discharge_flow'] = numba.njit(_valves.discharge_flow)
    func = types.FunctionType(_valves.advance_pressure.__code__, scope, 'advance_pressure')
    return numba.njit(func), numba.njit(_valves.valve_state_step)


_ADVANCE, _VALVE_STEP = _compiled_advance()


@numba.njit
def _replay(travel: np.ndarray, fill: np.ndarray, vent: np.ndarray, p_init: float, area: float,
            dead: float, ps: float, p0: float, krt: float, kappa: float, inc_open: float,
            inc_close: float, c_fill: float, c_choked: float, zeta: float, c_dis: float,
            dt: float, alpha: float) -> np.ndarray:
    """
    Return the filtered pressure readings of one chamber, as the plant and sensors make them.

    travel[k] = the chamber's piston travel from its own end stop [m] at sample k; the valves
    answer sample k with fill[k], vent[k] over [t_k, t_k+1] (plant.py, steps 2).
    """
    n = travel.shape[0]
    out = np.empty(n)
    p = p_init
    reading = p_init
    out[0] = reading
    s_fill = 0.0
    s_vent = 0.0
    vol = dead + area * max(travel[0], 0.0)
    for k in range(n - 1):
        s_fill = _VALVE_STEP(s_fill, fill[k], inc_open, inc_close)
        s_vent = _VALVE_STEP(s_vent, vent[k], inc_open, inc_close)
        vol_new = dead + area * max(travel[k + 1], 0.0)
        if vol_new != vol:
            p *= (vol / vol_new) ** kappa
        vol = vol_new
        f_on = s_fill == 1.0
        v_on = s_vent == 1.0
        if f_on or v_on:
            p = _ADVANCE(p, dt, krt / vol, f_on, v_on, ps, p0, c_fill, c_choked, zeta, c_dis)
        reading += alpha * (p - reading)
        out[k + 1] = reading
    return out


@dataclass(frozen=True)
class _Chamber:
    """What the pressure replay of one chamber needs from the bags and the base file."""

    side: str
    travels: tuple[np.ndarray, ...]
    fills: tuple[np.ndarray, ...]
    vents: tuple[np.ndarray, ...]
    measured: tuple[np.ndarray, ...]
    supplies: tuple[float, ...]
    area: float


def end_positions(bags: Sequence[BagData], base: CylinderParams) -> tuple[float, float]:
    """Return the recorded readings at the end stops: the extremes of the end-stop bags."""
    geo = base.geometry
    ends = [b for b in bags if b.controller == 'excite_endstop']
    if not ends:
        return geo.y_a0, geo.y_b0
    return min(float(b.y.min()) for b in ends), max(float(b.y.max()) for b in ends)


def _chambers(bags: Sequence[BagData], base: CylinderParams) -> tuple[_Chamber, _Chamber]:
    """Return the replay inputs of chambers A and B, travel from the recorded end stops."""
    geo = base.geometry
    y_a, y_b = end_positions(bags, base)
    out = []
    for side, (fi, vi), area, pick, travel in (
            ('a', (0, 1), geo.area_a, 'pa', lambda y: y - y_a),
            ('b', (2, 3), geo.area_b, 'pb', lambda y: y_b - y)):
        out.append(_Chamber(
            side=side, travels=tuple(travel(b.y) for b in bags),
            fills=tuple(b.u[:, fi].copy() for b in bags),
            vents=tuple(b.u[:, vi].copy() for b in bags),
            measured=tuple(getattr(b, pick) for b in bags),
            supplies=tuple(float(np.median(b.ps)) for b in bags), area=area))
    return out[0], out[1]


def _residuals(ch: _Chamber, base: CylinderParams, c_fill: float, c_choked: float,
               c_dis: float, dead: float, tau_open: float, tau_close: float) -> np.ndarray:
    """Return the recorded minus replayed pressure readings [kPa] of a chamber, all bags."""
    gas, dt = base.gas, base.dt
    valve = getattr(base.valves, ch.side)
    alpha = rc_alpha(base.sensors.pressure_filter_hz, dt) if base.sensors.enabled else 1.0
    parts = []
    for travel, fill, vent, meas, ps in zip(ch.travels, ch.fills, ch.vents, ch.measured,
                                            ch.supplies, strict=True):
        sim = _replay(travel, fill, vent, float(meas[0]), ch.area, dead, ps, gas.p0,
                      gas.K * gas.R * gas.T, gas.K, dt / tau_open, dt / tau_close, c_fill,
                      c_choked, valve.zeta_choked, c_dis, dt, alpha)
        parts.append((meas - sim) * 1e-3)
    return np.concatenate(parts)


def _standard_errors(result: Any, inflation: float) -> np.ndarray:
    """Return the standard errors of least_squares' x: s^2 (J^T J)^-1, inflated."""
    jac = result.jac
    dof = max(1, jac.shape[0] - jac.shape[1])
    s2 = 2.0 * result.cost / dof * inflation
    try:
        cov = np.linalg.inv(jac.T @ jac) * s2
    except np.linalg.LinAlgError:
        return np.full(jac.shape[1], np.inf)
    diag = np.diag(cov)
    return np.sqrt(np.where(diag > 0.0, diag, np.inf))


def _delay_interval(cost: Any) -> tuple[float, float, float]:
    """
    Grid-search a delay: return (centre, low, high) of the grid values of least cost.

    The valve state moves in whole samples, so a range of delays gives identical replays; the
    interval of those is what the data say.
    """
    grid = np.arange(DELAY_STEP, DELAY_MAX + 0.5 * DELAY_STEP, DELAY_STEP)
    costs = np.array([cost(tau) for tau in grid])
    best = costs.min()
    tied = grid[costs <= best * (1.0 + 1e-9)]
    low, high = float(tied.min()), float(tied.max())
    return 0.5 * (low + high), low - 0.5 * DELAY_STEP, high + 0.5 * DELAY_STEP


def identify_valves(bags: Sequence[BagData], base: CylinderParams,
                    names: str) -> list[Estimate]:
    """Return the valve coefficients, delays and dead volume estimates of both chambers."""
    inflation = 1.0 / (base.dt * 2.0 * base.sensors.pressure_filter_hz)
    inflation = max(1.0, inflation)
    estimates = []
    for ch in _chambers(bags, base):
        fill_n = int(sum(f.sum() for f in ch.fills))
        vent_n = int(sum(v.sum() for v in ch.vents))
        if min(fill_n, vent_n) < MIN_FLOWING:
            raise IdentificationError(
                f'{names}: chamber {ch.side.upper()} has {fill_n} filling and {vent_n} venting '
                f'samples (at least {MIN_FLOWING} of each needed) to identify valves.'
                f'{ch.side}; record `pneumatic-servo excite endstop`')
        valve = getattr(base.valves, ch.side)
        dead0 = getattr(base.geometry, f'dead_volume_{ch.side}')
        taus = [valve.tau_open, valve.tau_close]

        def fit(x0: np.ndarray) -> Any:
            with np.errstate(over='ignore', invalid='ignore'):   # trial steps may overshoot
                return optimize.least_squares(
                    lambda x: _residuals(ch, base, *np.exp(x), *taus), x0, method='lm',
                    diff_step=1e-4)

        # the opening delay acts in whole samples: fit the coefficients for a count of samples,
        # walk downhill in the count from the base file's, then the closing delay, then both
        # delays' intervals
        x = np.log([valve.c_fill, valve.c_choked_fill, valve.c_dis, dead0])
        trials: dict[int, Any] = {}

        def trial(k: int) -> float:
            if k not in trials:
                taus[0] = k * base.dt
                trials[k] = fit(x)
            return trials[k].cost

        k_best = max(1, math.ceil(valve.tau_open / base.dt - 1e-9))
        k_max = round(DELAY_MAX / base.dt)
        while True:
            around = [k for k in (k_best - 1, k_best + 1) if 1 <= k <= k_max]
            better = min(around, key=trial)
            if trial(better) >= trial(k_best):
                break
            k_best = better
        result = trials[k_best]
        taus[0] = k_best * base.dt
        coeffs = np.exp(result.x)
        close_c, close_lo, close_hi = _delay_interval(
            lambda tau: float(np.sum(_residuals(ch, base, *coeffs, taus[0], tau) ** 2)))
        taus[1] = close_c
        result = fit(result.x)
        coeffs = np.exp(result.x)
        open_c, open_lo, open_hi = _delay_interval(
            lambda tau: float(np.sum(_residuals(ch, base, *coeffs, tau, taus[1]) ** 2)))
        taus[0] = open_c
        result = fit(result.x)
        coeffs = np.exp(result.x)
        se = coeffs * _standard_errors(result, inflation)
        rms = math.sqrt(2.0 * result.cost / result.fun.size)
        note = (f'pressure replay of chamber {ch.side.upper()}, {result.fun.size} samples, '
                f'rms {rms:.2f} kPa')
        base_path = f'valves.{ch.side}'
        for key, unit, value, err in (
                ('c_fill', 'sqrt(m kg)', coeffs[0], se[0]),
                ('c_choked_fill', 'm s', coeffs[1], se[1]),
                ('c_dis', 'm s', coeffs[2], se[2])):
            estimates.append(Estimate(f'{base_path}.{key}', float(value), unit, float(err),
                                      note))
        estimates.append(Estimate(f'cylinder.dead_volume_{ch.side}', float(coeffs[3]), 'm^3',
                                  float(se[3]), note))
        for key, (centre, low, high) in (('tau_open', (open_c, open_lo, open_hi)),
                                         ('tau_close', (close_c, close_lo, close_hi))):
            estimates.append(Estimate(
                f'{base_path}.{key}', float(centre), 's', (high - low) / math.sqrt(12.0),
                f'{note}; grid search, equal fit over [{low * 1e3:.2f}, {high * 1e3:.2f}] ms'))
    return estimates


# ---------------------------------------------------------------------------------------------
# Friction
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class SlidingData:
    """The sliding samples of the friction fit: v [m/s], a [m/s^2], dP [Pa], F_p [N]."""

    v: np.ndarray
    a: np.ndarray
    dp: np.ndarray
    fp: np.ndarray


def _inverse_rc(p: np.ndarray, alpha: float) -> np.ndarray:
    """Undo the sensor's first-order filter: x[k] = (p[k] - (1 - alpha) p[k-1]) / alpha."""
    x = p.copy()
    x[1:] = (p[1:] - (1.0 - alpha) * p[:-1]) / alpha
    return x


def sliding_data(bags: Sequence[BagData], base: CylinderParams, cutoff_hz: float,
                 v_min: float) -> SlidingData:
    """Return the filtered, differentiated samples of all bags where the piston slides."""
    dt, geo, gas = base.dt, base.geometry, base.gas
    b, a = signal.butter(2, cutoff_hz * 2.0 * dt)
    alpha = rc_alpha(base.sensors.pressure_filter_hz, dt) if base.sensors.enabled else 1.0
    y_a, y_b = end_positions(bags, base)
    # an end-stop contact spreads over the filter's response: leave out 2/f_c around it
    widen = np.ones(2 * math.ceil(2.0 / (cutoff_hz * dt)) + 1)
    parts: list[tuple[np.ndarray, ...]] = []
    for bag in bags:
        if bag.y.size < 50:
            continue
        y = signal.filtfilt(b, a, bag.y)
        pa = signal.filtfilt(b, a, _inverse_rc(bag.pa, alpha))
        pb = signal.filtfilt(b, a, _inverse_rc(bag.pb, alpha))
        v = np.gradient(y, dt)
        acc = np.gradient(v, dt)
        fp = pa * geo.area_a - pb * geo.area_b - gas.p0 * (geo.area_a - geo.area_b)
        at_end = (bag.y <= y_a + END_MARGIN) | (bag.y >= y_b - END_MARGIN)
        keep = (np.abs(v) >= v_min) & (np.convolve(at_end, widen, mode='same') == 0)
        keep[:widen.size] = keep[-widen.size:] = False      # filter edge transients
        parts.append((v[keep], acc[keep], (pa - pb)[keep], fp[keep]))
    if not parts:
        return SlidingData(*(np.empty(0),) * 4)
    return SlidingData(*(np.concatenate(c) for c in zip(*parts)))


#: Sliding samples above this multiple of the Stribeck velocity feed the linear (Coulomb,
#: viscous, dP-slope) stage; the slower ones then give the static level and the Stribeck velocity.
STRIBECK_FACTOR = 3.0


def _linear_fit(design: np.ndarray, target: np.ndarray,
                inflation: float) -> tuple[np.ndarray, np.ndarray]:
    """Return the least-squares solution and its (inflated) standard errors."""
    result = optimize.least_squares(lambda x: design @ x - target, np.zeros(design.shape[1]),
                                    jac=lambda x: design, method='lm')
    return result.x, _standard_errors(result, inflation)


def friction_r2(data: SlidingData, law: Any, mass: float) -> dict[str, float | None]:
    """Return R^2 (3.5.6) of a friction law on sliding data, per direction (None if empty)."""
    f_hat = data.fp - mass * data.a
    pred = np.array([law.kinetic(float(v), float(d)) for v, d in zip(data.v, data.dp)])
    out: dict[str, float | None] = {}
    for name, sel in (('positive', data.v > 0), ('negative', data.v < 0)):
        if sel.sum() < 3:
            out[name] = None
            continue
        res = f_hat[sel] - pred[sel]
        tot = f_hat[sel] - f_hat[sel].mean()
        out[name] = float(1.0 - res @ res / (tot @ tot))
    return out


@dataclass(frozen=True)
class Breakaways:
    """
    Breakaways from rest: direction (+1/-1), dP [Pa] and F_p [N] just before each.

    `half_rise` [N] is half the last rise of F_p: the static friction lies within it of `fp`.
    """

    direction: np.ndarray
    dp: np.ndarray
    fp: np.ndarray
    half_rise: np.ndarray


#: A breakaway counts if the piston rested this many samples and then slid this many counts.
REST_SAMPLES = 30
BREAK_COUNTS = 3
#: Largest rise of F_p over the 10 samples before a breakaway [N]: slow pushes only, whose
#: last pulse brackets the static friction (a fast rise would overshoot it); the estimate is
#: the middle of that last rise.
RISE_MAX = 20.0


def breakaways(bags: Sequence[BagData], base: CylinderParams) -> Breakaways:
    """Return the slow breakaways of all bags (the thesis's static-friction test, 3.5)."""
    geo, gas, dt = base.geometry, base.gas, base.dt
    alpha = rc_alpha(base.sensors.pressure_filter_hz, dt) if base.sensors.enabled else 1.0
    res = base.sensors.encoder_resolution
    y_a, y_b = end_positions(bags, base)
    out: list[tuple[float, float, float]] = []
    smooth = np.ones(3) / 3.0
    for bag in bags:
        counts = np.round((bag.y - bag.y[0]) / res).astype(np.int64)
        pa = np.convolve(_inverse_rc(bag.pa, alpha), smooth, mode='same')
        pb = np.convolve(_inverse_rc(bag.pb, alpha), smooth, mode='same')
        fp = pa * geo.area_a - pb * geo.area_b - gas.p0 * (geo.area_a - geo.area_b)
        steps = np.flatnonzero(np.diff(counts)) + 1
        for k in steps:
            if k < REST_SAMPLES + 11 or k + 10 >= counts.size:
                continue
            if np.any(counts[k - REST_SAMPLES:k] != counts[k - 1]):
                continue
            direction = np.sign(counts[k] - counts[k - 1])
            if (counts[k + 10] - counts[k - 1]) * direction < BREAK_COUNTS:
                continue
            rise = fp[k - 1] - fp[k - 11]
            if abs(rise) > RISE_MAX:
                continue
            if not y_a + END_MARGIN < bag.y[k] < y_b - END_MARGIN:
                continue
            # the piston broke away during the last rise: take the middle of it
            out.append((float(direction), float(pa[k - 1] - pb[k - 1]),
                        float(fp[k - 1] - 0.5 * rise), 0.5 * abs(float(rise))))
    arr = np.array(out, dtype=float).reshape(-1, 4)
    return Breakaways(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3])


def _static_error(levels: np.ndarray, half_rise: np.ndarray) -> float:
    """
    Return the standard error of a static level: the mean's, and the bracket's in quadrature.

    Each breakaway places F_s within +-half_rise of its estimate; that bracket, as a uniform
    spread, may be common to all of them (the same pulses), so it does not average out.
    """
    sem = float(levels.std(ddof=1) / math.sqrt(levels.size))
    return math.hypot(sem, float(half_rise.mean()) / math.sqrt(3.0))


#: Fewest slow breakaways per direction for the static friction.
MIN_BREAKAWAYS = 3


#: The low-pass ratio of the second kinetic fit that measures the filtering's bias.
FILTER_CHECK = 0.7


def _kinetic_fit(data: SlidingData, v_fast: float, model: str, with_mass: bool, mass: float,
                 inflation: float) -> tuple[list[tuple[str, str]], np.ndarray, np.ndarray]:
    """
    Fit (M,) the Coulomb level, dP slope and viscous coefficient to the fast sliding samples.

    Returns the (field, unit) keys, the values and their standard errors; linear least squares.
    """
    fast = np.abs(data.v) > v_fast
    sign = np.sign(data.v)
    cols: list[np.ndarray] = []
    keys: list[tuple[str, str]] = []
    if with_mass:
        cols.append(data.a)
        keys.append(('cylinder.mass', 'kg'))
    if model == 'hfc':
        for d, sel in (('p', data.v > 0), ('n', data.v < 0)):
            cols += [sign * sel, data.dp * sel, data.v * sel]
            keys += [(f'friction.fc0_{d}', 'N'), (f'friction.beta_{d}', 'N/Pa'),
                     (f'friction.cv_{d}', 'N s/m')]
    else:
        cols += [sign, data.v]
        keys += [('friction.fc', 'N'), ('friction.cv', 'N s/m')]
    design = np.column_stack(cols)
    target = data.fp if with_mass else data.fp - mass * data.a
    values, errors = _linear_fit(design[fast], target[fast], inflation)
    return keys, values, errors


def identify_friction(bags: Sequence[BagData], base: CylinderParams, names: str, *,
                      model: str, with_mass: bool, cutoff_hz: float,
                      v_min: float) -> tuple[list[Estimate], dict[str, float]]:
    """
    Return the friction (and optionally mass) estimates and the fit's R^2 per direction.

    In two stages, as in 3.5: the samples sliding faster than STRIBECK_FACTOR Stribeck
    velocities (the base file's) give the Coulomb level, the dP slope and the viscous
    coefficient by linear least squares (with M when `with_mass`); the slow breakaways from
    rest then give the static level, F_s = F_p at the first motion. Kept from the base file,
    as the thesis measured or tuned them by other means: the static friction's dP slope (a
    breakaway fixes one point of the line, and on equal areas every breakaway happens at the
    same dP) and the Stribeck velocity (tuned by hand in 3.5; the filtered data around a
    stick-slip transition cannot resolve it).
    """
    geo = base.geometry
    if with_mass and model == 'hfc' and math.isclose(geo.area_a, geo.area_b):
        raise IdentificationError(
            f'{names}: the moving mass cannot be identified with the dP-dependent friction on '
            f"a cylinder with equal areas: F_p = A dP is then the friction's own beta dP "
            f'term (any M fits with beta = A - M a/dP); use --friction classical or leave '
            f'mass out')
    data = sliding_data(bags, base, cutoff_hz, v_min)
    law = base.friction.as_hfc()
    v_fast = STRIBECK_FACTOR * max(law.vs_p, law.vs_n)
    for label, sel in (('positive', data.v > 0), ('negative', data.v < 0)):
        fast = int((sel & (np.abs(data.v) > v_fast)).sum())
        if fast < MIN_SLIDING:
            raise IdentificationError(
                f'{names}: {fast} samples slide faster than {v_fast * 1e3:.0f} mm/s in the '
                f'{label} direction (at least {MIN_SLIDING} needed) to identify the friction; '
                f'record `pneumatic-servo excite random`')
    inflation = max(1.0, 1.0 / (base.dt * 2.0 * cutoff_hz))
    # stage 1, linear; its standard errors add in quadrature the change of each value when the
    # low-pass is FILTER_CHECK times lower, the filtering's bias that the noise does not show
    keys, lin, lin_se = _kinetic_fit(data, v_fast, model, with_mass, base.mass, inflation)
    _, lin_low, _ = _kinetic_fit(sliding_data(bags, base, FILTER_CHECK * cutoff_hz, v_min),
                                 v_fast, model, with_mass, base.mass, inflation)
    values = dict(zip((k for k, _ in keys), lin))
    errors = dict(zip((k for k, _ in keys), np.hypot(lin_se, lin - lin_low)))
    units = dict(keys)
    mass = values.get('cylinder.mass', base.mass)
    # stage 2: the static level from the slow breakaways; its dP slope stays the base file's
    # (at breakaway F_p = F_s(dP) fixes one point of the line per direction, not its slope)
    events = breakaways(bags, base)
    for label, d in (('positive', 1.0), ('negative', -1.0)):
        n_events = int((events.direction == d).sum())
        if n_events < MIN_BREAKAWAYS:
            raise IdentificationError(
                f'{names}: {n_events} slow breakaways from rest in the {label} direction (at '
                f'least {MIN_BREAKAWAYS} needed) to identify the static friction; record '
                f'`pneumatic-servo excite push`')
    break_note = (f'{events.direction.size} slow breakaways (F_s = F_p in the middle of its last '
                  f'rise before the first motion)')
    if model == 'hfc':
        for d, s_ in (('p', 1.0), ('n', -1.0)):
            sel_e = events.direction == s_
            fs0 = s_ * (events.fp[sel_e] - getattr(law, f'alpha_{d}') * events.dp[sel_e])
            values[f'friction.fs0_{d}'] = float(fs0.mean())
            errors[f'friction.fs0_{d}'] = _static_error(fs0, events.half_rise[sel_e])
            units[f'friction.fs0_{d}'] = 'N'
            values[f'friction.alpha_{d}'] = getattr(law, f'alpha_{d}')
            values[f'friction.vs_{d}'] = getattr(law, f'vs_{d}')
    else:
        fs = np.abs(events.fp)
        values['friction.fs'] = float(fs.mean())
        errors['friction.fs'] = _static_error(fs, events.half_rise)
        units['friction.fs'] = 'N'
        values['friction.vs'] = law.vs_p
    fitted = _law_from(model, {k.split('.', 1)[1]: v for k, v in values.items()
                               if k.startswith('friction.')})
    r2 = friction_r2(data, fitted, mass)
    note = (f'friction fit (3.5.1) of {int((data.v > 0).sum())} + {int((data.v < 0).sum())} '
            f'sliding samples, R^2 {r2["positive"]:.2f} / {r2["negative"]:.2f}')
    estimates = [Estimate(k, float(values[k]), units[k], float(errors[k]),
                          break_note if k.startswith(('friction.fs', )) else note)
                 for k in sorted(errors, key=lambda k: (k.startswith('friction'), k))]
    return estimates, {k: v for k, v in r2.items() if v is not None}


def _law_from(model: str, values: dict[str, float]) -> Any:
    """Return the friction law object of fitted values (keys as in the config file)."""
    from pneumatic_servo.model.params import ClassicalFriction, HfcFriction
    if model == 'hfc':
        return HfcFriction(**{k: v for k, v in values.items() if k != 'mass'})
    return ClassicalFriction(**{k: v for k, v in values.items() if k != 'mass'})


# ---------------------------------------------------------------------------------------------
# The whole identification and the cylinder file it writes
# ---------------------------------------------------------------------------------------------

def field_value(cylinder: CylinderParams, field_path: str) -> float | None:
    """
    Return the value `cylinder` holds for an estimate's field, in SI units.

    None where its friction law has no such parameter (an HFC file asked for a classical
    friction's `fc`, say); what `identify` prints beside each estimate and what its tests
    compare with.
    """
    section, *rest = field_path.split('.')
    if section == 'cylinder':
        return cylinder.mass if rest[0] == 'mass' else getattr(cylinder.geometry, rest[0])
    if section == 'valves':
        return getattr(getattr(cylinder.valves, rest[0]), rest[1])
    return getattr(cylinder.friction, rest[0], None)


def _experiment_for(field_path: str) -> str:
    """Return the excitation experiment that excites a parameter best."""
    if field_path.startswith('friction.fs'):
        return 'push'
    if field_path.startswith(('friction.', 'cylinder.mass')):
        return 'random'
    return 'endstop'


def identify(bags: Sequence[BagData], base: CylinderParams, *,
             groups: Sequence[str] = ('friction', 'valves'), friction_model: str = 'hfc',
             cutoff_hz: float = 50.0, v_min: float = 0.005) -> Identification:
    """Estimate the `groups` of parameters from the bags, starting from the base cylinder."""
    unknown = sorted(set(groups) - set(GROUPS))
    if unknown or not groups:
        raise IdentificationError(f'groups = {",".join(groups)!r}: choose from '
                                  f'{", ".join(GROUPS)}')
    if friction_model not in FRICTION_MODELS:
        raise IdentificationError(f'friction = {friction_model!r} is unknown; choose one of '
                                  f'{", ".join(FRICTION_MODELS)}')
    nyquist = 0.5 / base.dt
    if not 0.0 < cutoff_hz < nyquist:
        raise IdentificationError(f'cutoff = {cutoff_hz!r} Hz is out of range (0, {nyquist:g})')
    names = ', '.join(Path(b.name).name for b in bags)
    out = Identification(bags=tuple(b.name for b in bags), friction_model=friction_model)
    if 'valves' in groups:
        out.estimates += identify_valves(bags, base, names)
    if 'friction' in groups or 'mass' in groups:
        est, out.r2 = identify_friction(bags, base, names, model=friction_model,
                                        with_mass='mass' in groups, cutoff_hz=cutoff_hz,
                                        v_min=v_min)
        out.estimates += est
    for e in out.estimates:
        if not (math.isfinite(e.std_error) and e.std_error <= MAX_RELATIVE_SE * abs(e.value)) \
                and e.value != 0.0:
            raise IdentificationError(
                f'{names}: {e.field} = {e.value:.4g} {e.unit} is not identified (standard '
                f'error {e.std_error:.3g} {e.unit}, more than {MAX_RELATIVE_SE:.0%} of it): '
                f'the bags do not excite it enough; record `pneumatic-servo excite '
                f'{_experiment_for(e.field)}`')
    return out


def _leaf(e: Estimate, bags: str) -> dict[str, Any]:
    return {'value': e.value, 'unit': e.unit, 'source': f'identified from {bags}: {e.note}',
            STD_ERROR_KEY: e.std_error}


_HFC_FIELDS = ('fs0_p', 'fs0_n', 'alpha_p', 'alpha_n', 'fc0_p', 'fc0_n', 'beta_p', 'beta_n',
               'cv_p', 'cv_n', 'vs_p', 'vs_n')


def _kept_friction(base_doc: dict[str, Any], base: CylinderParams, model: str,
                   base_name: str) -> dict[str, Any]:
    """Return the friction mapping of `model` with the base file's values (converted if need)."""
    if base_doc['friction'].get('model') == model:
        return dict(base_doc['friction'])
    law = base.friction.as_hfc()
    if model == 'hfc':
        values = {k: getattr(law, k) for k in _HFC_FIELDS}
    else:
        values = {'fs': 0.5 * (law.fs0_p + law.fs0_n), 'fc': 0.5 * (law.fc0_p + law.fc0_n),
                  'cv': 0.5 * (law.cv_p + law.cv_n), 'vs': 0.5 * (law.vs_p + law.vs_n)}
    units = {'fs': 'N', 'fc': 'N', 'cv': 'N s/m', 'vs': 'm/s', 'alpha': 'N/Pa', 'beta': 'N/Pa'}
    out: dict[str, Any] = {'model': model}
    for key, value in values.items():
        stem = key.split('_')[0]
        out[key] = {'value': float(value), 'unit': units[stem.rstrip('0')],
                    'source': f'not identified: the {base_name} friction law, as {model}'}
    return out


def cylinder_document(base_file: str | Path, base: CylinderParams, result: Identification,
                      name: str) -> dict[str, Any]:
    """
    Return the base file's document with every identified leaf replaced (and named `name`).

    The friction takes the identified model; its values that were not identified (the static
    dP slope, the Stribeck velocity) are the base file's, converted if its model differs.
    """
    doc = load_yaml(base_file)
    doc['name'] = name
    bags = ', '.join(Path(b).name for b in result.bags)
    doc['description'] = f'identified from {bags} (base {Path(base_file).name})'
    if any(e.field.startswith('friction.') for e in result.estimates):
        doc['friction'] = _kept_friction(doc, base, result.friction_model,
                                         Path(base_file).name)
    for e in result.estimates:
        *parents, key = e.field.split('.')
        node = doc
        for part in parents:
            node = node[part]
        node[key] = _leaf(e, bags)
    return doc
