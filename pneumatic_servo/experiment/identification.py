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

Any bag of the interface, from any recorder: what each bag can give is read from its data
(valve switching, motion, the piston pressed on an end stop), not from the controller that
wrote it. What the bags cannot give, or give implausibly, keeps the base file's value and is
reported (`Identification.missing`, each with its reason and the experiment to record).

- End stops (`end_stops`): a bag presses the piston on a stop when its reading stays at the
  bag's extreme for STOP_REST while the pressures push into it with more than STOP_FORCE of
  the full supply force (friction cannot hold that). One stop seen gives the other from the
  base file's stroke; none, the bags' recorded frame (`wire.bag.FRAME_KEY`) or the base file's.
- Valves and dead volumes, per chamber (3.6): the chamber's pressure is replayed with the
  plant's own valve and chamber equations (`model.valves`, compiled as they are by numba) from
  the recorded valve commands, the *measured* piston position and the supply during each step
  (`supply_during_steps`: the supply reading through the inverse of its sensor filter), through
  the chamber sensor's RC filter, and compared with the recorded pressure. Free: c_fill,
  c_choked_fill, c_dis (each only with MIN_FLOWING, MIN_CHOKED samples of its regime) and the
  dead volume, and the sensor's cut-off (a nuisance parameter, reported in the note: the base
  file's value is assumed, not measured, and the dead volumes' fast transients are mostly the
  filter's), all log-parameterised. The opening delay acts in whole samples: the coefficients
  are fitted per sample count, walking downhill from the base file's; then the closing delay
  and the opening delay by grid searches. A delay is only known to the interval of equal fits:
  its centre is the estimate, the interval's uniform standard deviation its standard error (the
  closing delay shows only where a valve reopens before it has closed). zeta_choked stays the
  base file's.
- Friction (3.5): the position is filtered with a zero-phase low-pass (scipy.signal.filtfilt,
  2nd-order Butterworth, `cutoff_hz`) and differentiated by central differences (np.gradient)
  for velocity and acceleration; the pressures go through the inverse of the sensor's RC
  filter and the same zero-phase filter. The friction estimate (3.5.1) F_f = Pa Aa - Pb Ab -
  P0 (Aa - Ab) - (M + dM) a (dM: a bag's known added mass) of the samples that slide faster
  than STRIBECK_FACTOR Stribeck velocities, away from the stroke ends, gives the Coulomb
  level, dP slope and viscous coefficient (per direction for the dP-dependent model
  3.5.3-3.5.7, shared for the classical 3.5.2; with `mass`, M too) by linear least squares.
  Static friction comes from the breakaways from rest whose force rose slowly (SLOW_RATE, as
  the thesis pushed slowly): a fast rise reads low, since the filtered pressures lag.

Standard errors are honest about correlated residuals and model error: the residuals of these
fits are not white noise but mostly model error (a leak, substeps, another filter, flow the
model does not represent) that lasts over a filling or a slide. Each fit's covariance is the
cluster-robust sandwich (J^T J)^-1 (sum_g s_g s_g^T) (J^T J)^-1 G/(G-1), s_g = J_g^T r_g the
score of block g, blocks BLOCK_S long inside each bag: a block's residuals may be correlated
in any way, so an error that a fit to perfect data of the wrong model would show counts with
its real weight. It is floored by the classical s^2 (J^T J)^-1 inflated by the samples per
independent sample of the filtered signals. The valves' add in quadrature the change of each
value when the replay may also leak to the atmosphere at a fitted rate (a seal leak the model
lacks biases the coefficients, while its residuals are absorbed by them) and the errors in
variables (`_input_errors`: the supply inputs carry the transducer's noise). The kinetic
friction's add the change of each value when the low-pass is FILTER_CHECK times lower (the
filtering's bias);
the static level's is the standard error of the mean over the breakaways with the bracketing
pulse's width in quadrature. A value whose standard error exceeds MAX_RELATIVE_SE of it, or
of the wrong sign, is not written (`plausible`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from pathlib import Path
import re
import tempfile
import types
from typing import Any, Callable, Iterable, Sequence

import numba
import numpy as np
from scipy import optimize, signal
import yaml

from pneumatic_servo.errors import ConfigError
from pneumatic_servo.model import valves as _valves
from pneumatic_servo.model.params import (
    CylinderParams,
    load_cylinder,
    load_yaml,
    STD_ERROR_KEY,
)
from pneumatic_servo.model.sensors import rc_alpha
from pneumatic_servo.progress import Progress
from pneumatic_servo.record import Run
from pneumatic_servo.wire.bag import Bounds, bounds_of_bag, FRAME_KEY, read_run

FRICTION_MODELS = ('hfc', 'classical')
#: What `identify` may estimate; 'mass' is optional.
GROUPS = ('friction', 'valves', 'mass')
#: A parameter with a larger relative standard error is not identified.
MAX_RELATIVE_SE = 0.5
#: Samples closer than this to a stroke end are left out of the friction fit [m].
END_MARGIN = 0.005
#: Fewest sliding samples per direction the friction fit accepts.
MIN_SLIDING = 200
#: Fewest samples of a valve regime (unchoked filling, venting) to fit its coefficient; choked
#: filling lasts a few samples per filling (from P0 to zeta Ps), so it needs fewer.
MIN_FLOWING = 100
MIN_CHOKED = 20
#: Delay grid step [s] and range of the grid search.
DELAY_STEP = 2.5e-4
DELAY_MAX = 0.02
#: The scale [1/s] of the leak rate in the model-error check's fit.
LEAK_SCALE = 0.01
#: Refits of the input-noise check (`_input_errors`) and the seed of its noise.
INPUT_REFITS = 8
INPUT_SEED = 0
#: Length of the blocks of the cluster-robust standard errors [s].
BLOCK_S = 0.5
#: An end-stop contact: the reading at the bag's extreme for this long [s] ...
STOP_REST = 0.1
#: ... with the pressures pushing into the stop by more than this share of Ab (Ps - P0).
STOP_FORCE = 0.4

#: The command of the experiment that excites each kind of parameter.
RECORD = {'endstop': 'pneumatic-servo excite endstop', 'random': 'pneumatic-servo excite random',
          'push': 'pneumatic-servo excite push',
          'mass': 'bags with a known added mass (identify ... --added-mass-kg M BAG ...)'}


class IdentificationError(ValueError):
    """The bags cannot give anything asked for (or `strict` and not everything): says why."""


@dataclass(frozen=True)
class Estimate:
    """One identified parameter: its config field, SI value, unit, standard error and data."""

    field: str
    value: float
    unit: str
    std_error: float
    note: str


@dataclass(frozen=True)
class Missing:
    """A parameter the bags do not give: its field, why not, and what to record for it."""

    field: str
    reason: str
    record: str


@dataclass(frozen=True)
class Stops:
    """The readings [m] at the end stops, whether a bag showed each, where they came from."""

    y_a: float
    y_b: float
    seen_a: bool
    seen_b: bool
    #: 'contact' (a bag pressed the piston on a stop), 'frame' (the bags' record) or 'base'.
    source: str
    note: str


@dataclass
class Identification:
    """All estimates of one `identify` call, what is missing, the notes and the frame shift."""

    estimates: list[Estimate] = field(default_factory=list)
    missing: list[Missing] = field(default_factory=list)
    r2: dict[str, float] = field(default_factory=dict)
    bags: tuple[str, ...] = ()
    friction_model: str = 'hfc'
    notes: list[str] = field(default_factory=list)
    stops: Stops | None = None
    #: The identified file's y_a0 minus the bags' A-stop reading [m]: add it to their positions.
    frame_shift: float = 0.0


# ---------------------------------------------------------------------------------------------
# Recorded data
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class BagData:
    """
    The arrays of one bag: t [s], y [m], pa, pb, ps [Pa] and the commands (n x 4 bool).

    `frame` is the y_a0 [m] the bag records its readings in (None if it does not say);
    `added_mass` [kg] a known mass added to the moving mass for this bag.
    """

    name: str
    t: np.ndarray
    y: np.ndarray
    pa: np.ndarray
    pb: np.ndarray
    ps: np.ndarray
    u: np.ndarray
    controller: str
    frame: float | None = None
    added_mass: float = 0.0


def _frame(metadata: dict[str, str]) -> float | None:
    try:
        value = float(metadata.get(FRAME_KEY, 'nan'))
    except ValueError:
        return None
    return value if math.isfinite(value) else None


def bag_data(name: str, run: Run, added_mass: float = 0.0) -> BagData:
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
                   controller=run.controller, frame=_frame(run.metadata),
                   added_mass=float(added_mass), **arrays)


def read_bags(paths: Iterable[str | Path], added_masses: Sequence[float] | None = None,
              bounds: Bounds | None = None) -> list[BagData]:
    """
    Read every bag (BagError names a bad one) into arrays, each with its added mass [kg].

    `bounds`: the physical bounds its samples must keep (default: those of the cylinder the
    bag names, see `wire.bag.read_run`).
    """
    paths = list(paths)
    masses = [0.0] * len(paths) if added_masses is None else list(added_masses)
    bags = []
    for path, mass in zip(paths, masses, strict=True):
        limits = bounds or bounds_of_bag(path)
        bag = bag_data(str(path), read_run(path, limits), mass)
        if bag.frame is not None and not limits.y_low <= bag.frame <= limits.y_high:
            raise IdentificationError(
                f'{path}: its recorded frame {FRAME_KEY} = {bag.frame:g} m lies outside the '
                f'positions it could read, [{limits.y_low:g}, {limits.y_high:g}] m')
        bags.append(bag)
    return bags


def _label(bag: BagData) -> str:
    return Path(bag.name).name


# ---------------------------------------------------------------------------------------------
# End stops: where a bag presses the piston on one
# ---------------------------------------------------------------------------------------------

def _longest_run(mask: np.ndarray) -> int:
    """Return the length of the longest run of True in `mask`."""
    if not mask.any():
        return 0
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(np.int8), [0]))))
    return int((edges[1::2] - edges[::2]).max())


def stop_contacts(bag: BagData, base: CylinderParams) -> tuple[float | None, float | None]:
    """Return the bag's readings at the A and B stops where it presses the piston on them."""
    geo, gas = base.geometry, base.gas
    res = base.sensors.encoder_resolution
    fp = bag.pa * geo.area_a - bag.pb * geo.area_b - gas.p0 * (geo.area_a - geo.area_b)
    force = STOP_FORCE * geo.area_b * max(float(np.median(bag.ps)) - gas.p0, 0.0)
    need = max(2, round(STOP_REST / base.dt))
    out: list[float | None] = []
    for reading, pushing in ((float(bag.y.min()), fp < -force), (float(bag.y.max()), fp > force)):
        pressed = (np.abs(bag.y - reading) <= 1.5 * res) & pushing
        out.append(reading if force > 0.0 and _longest_run(pressed) >= need else None)
    return out[0], out[1]


def end_stops(bags: Sequence[BagData], base: CylinderParams) -> Stops:
    """Return the end-stop readings of the bags (see the module docstring for the fallbacks)."""
    stroke = base.geometry.stroke
    contacts = [stop_contacts(b, base) for b in bags]
    a = [c[0] for c in contacts if c[0] is not None]
    b = [c[1] for c in contacts if c[1] is not None]
    shown = {'A': [_label(x) for x, c in zip(bags, contacts) if c[0] is not None],
             'B': [_label(x) for x, c in zip(bags, contacts) if c[1] is not None]}
    if a and b:
        y_a, y_b = min(a), max(b)
        note = f'A stop {y_a * 1e3:.2f} mm ({", ".join(shown["A"])}), B stop ' \
               f'{y_b * 1e3:.2f} mm ({", ".join(shown["B"])})'
        if abs(y_b - y_a - stroke) > 0.05 * stroke:
            note += (f'; they lie {(y_b - y_a) * 1e3:.1f} mm apart, the base file says a '
                     f'{stroke * 1e3:.1f} mm stroke')
        return Stops(y_a, y_b, True, True, 'contact', note)
    if a or b:
        seen, other = ('A', 'B') if a else ('B', 'A')
        y_a = min(a) if a else max(b) - stroke
        y_b = y_a + stroke
        reading = y_a if a else y_b
        return Stops(y_a, y_b, bool(a), bool(b), 'contact',
                     f'{seen} stop {reading * 1e3:.2f} mm ({", ".join(shown[seen])}); the '
                     f'{other} stop is missing (no bag presses the piston on it): taken '
                     f"{stroke * 1e3:.1f} mm away (the base file's stroke)")
    frames = sorted({x.frame for x in bags if x.frame is not None})
    if frames:
        return Stops(frames[0], frames[0] + stroke, False, False, 'frame',
                     f"no bag presses the piston on a stop: the stops are the bags' recorded "
                     f'frame (A stop {frames[0] * 1e3:.2f} mm) and the stroke')
    geo = base.geometry
    return Stops(geo.y_a0, geo.y_b0, False, False, 'base',
                 'no bag presses the piston on a stop or records its frame: the base '
                 "file's stops")


def end_positions(bags: Sequence[BagData], base: CylinderParams) -> tuple[float, float]:
    """Return the recorded readings at the end stops (`end_stops`)."""
    stops = end_stops(bags, base)
    return stops.y_a, stops.y_b


# ---------------------------------------------------------------------------------------------
# Standard errors of correlated residuals
# ---------------------------------------------------------------------------------------------

def _blocks(lengths: Sequence[int], dt: float) -> np.ndarray:
    """Return a block number per sample: BLOCK_S-long blocks inside each bag, never across."""
    size = max(1, round(BLOCK_S / dt))
    parts, first = [], 0
    for n in lengths:
        ids = np.arange(n) // size
        parts.append(first + ids)
        first += int(ids[-1]) + 1 if n else 0
    return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)


def robust_errors(jac: np.ndarray, res: np.ndarray, blocks: np.ndarray,
                  inflation: float) -> np.ndarray:
    """
    Return the standard errors of a least-squares fit with correlated residuals.

    The larger of the cluster-robust sandwich over `blocks` and the classical s^2 (J^T J)^-1
    times `inflation` (samples per independent sample); inf where J^T J is singular.
    """
    n, p = jac.shape
    try:
        bread = np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        return np.full(p, np.inf)
    classical = np.diag(bread) * float(res @ res) / max(1, n - p) * inflation
    ids, inverse = np.unique(blocks, return_inverse=True)
    scores = np.zeros((ids.size, p))
    np.add.at(scores, inverse, jac * res[:, None])
    g = ids.size
    meat = scores.T @ scores * (g / max(1, g - 1))
    sandwich = np.diag(bread @ meat @ bread)
    var = np.maximum(classical, sandwich)
    return np.sqrt(np.where(np.isfinite(var) & (var > 0.0), var, np.inf))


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
            dead: float, ps: np.ndarray, p0: float, krt: float, kappa: float, inc_open: float,
            inc_close: float, c_fill: float, c_choked: float, zeta: float, c_dis: float,
            dt: float, alpha: float, keep: float) -> np.ndarray:
    """
    Return the filtered pressure readings of one chamber, as the plant and sensors make them.

    travel[k] = the chamber's piston travel from its own end stop [m] at sample k; the valves
    answer sample k with fill[k], vent[k] over [t_k, t_k+1] (plant.py, steps 2), from the
    supply ps[k] that sample recorded. `keep` < 1 lets the gauge pressure leak by that factor
    per sample (a freedom the plant model lacks, for the model-error check; 1 = no leak).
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
            p = _ADVANCE(p, dt, krt / vol, f_on, v_on, ps[k], p0, c_fill, c_choked, zeta,
                         c_dis)
        p = p0 + (p - p0) * keep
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
    supplies: tuple[np.ndarray, ...]
    area: float
    #: Each bag's replay starts from this pressure [Pa] (its first reading).
    starts: tuple[float, ...]
    #: The std [Pa] of the white noise in the supply inputs (`input_noise`).
    noise: float


def sensor_alpha(base: CylinderParams) -> float:
    """Return the per-sample gain of the base file's pressure filter (1: no sensor model)."""
    return rc_alpha(base.sensors.pressure_filter_hz, base.dt) if base.sensors.enabled else 1.0


def _inverse_rc(p: np.ndarray, alpha: float) -> np.ndarray:
    """Undo the sensor's first-order filter: x[k] = (p[k] - (1 - alpha) p[k-1]) / alpha."""
    x = p.copy()
    x[1:] = (p[1:] - (1.0 - alpha) * p[:-1]) / alpha
    return x


def supply_during_steps(readings: np.ndarray, alpha: float) -> np.ndarray:
    """
    Return the supply pressure [Pa] during each step k -> k+1 from the supply readings.

    The supply sensor sits behind the same RC filter as the chamber sensors, and reading k+1
    is the filter's answer to the supply of step k: undoing the filter and taking the next
    reading gives that supply (a drooping supply read through the lagging filter made the
    choked coefficient absorb the lag, -1 %). The last step repeats the last value.
    """
    steps = _inverse_rc(readings, alpha)
    return np.append(steps[1:], steps[-1]) if steps.size else steps


def _chambers(bags: Sequence[BagData], base: CylinderParams,
              stops: Stops) -> tuple[_Chamber, _Chamber]:
    """Return the replay inputs of chambers A and B, travel from the recorded end stops."""
    geo = base.geometry
    y_a, y_b = stops.y_a, stops.y_b
    alpha = sensor_alpha(base)
    noise = input_noise(bags, alpha)
    out = []
    for side, (fi, vi), area, pick, travel in (
            ('a', (0, 1), geo.area_a, 'pa', lambda y: y - y_a),
            ('b', (2, 3), geo.area_b, 'pb', lambda y: y_b - y)):
        out.append(_Chamber(
            side=side, travels=tuple(travel(b.y) for b in bags),
            fills=tuple(b.u[:, fi].copy() for b in bags),
            vents=tuple(b.u[:, vi].copy() for b in bags),
            measured=tuple(getattr(b, pick) for b in bags),
            supplies=tuple(supply_during_steps(b.ps, alpha) for b in bags), area=area,
            starts=tuple(float(getattr(b, pick)[0]) for b in bags), noise=noise))
    return out[0], out[1]


def input_noise(bags: Sequence[BagData], alpha: float) -> float:
    """
    Return the std [Pa] of the white noise in the replay's supply inputs, from the readings.

    The supply through the inverse filter is the supply plus the transducer's white noise, so
    its sample-to-sample changes are mostly noise (variance 2 s^2) with a few real steps (a
    droop as a valve opens): s = 1.4826 MAD(changes) / sqrt(2), robust to those steps.
    """
    changes = [np.diff(supply_during_steps(b.ps, alpha)[:-1]) for b in bags]
    d = np.concatenate(changes) if changes else np.zeros(0)
    if d.size < 2:
        return 0.0
    return float(1.4826 * np.median(np.abs(d - np.median(d))) / math.sqrt(2.0))


def _residuals(ch: _Chamber, base: CylinderParams, c_fill: float, c_choked: float,
               c_dis: float, dead: float, filter_hz: float, tau_open: float, tau_close: float,
               leak: float = 0.0) -> np.ndarray:
    """
    Return the recorded minus replayed pressure readings [kPa] of a chamber, all bags.

    `filter_hz` is the chamber sensor's RC cut-off (unused where the base has no sensor model).
    """
    gas, dt = base.gas, base.dt
    valve = getattr(base.valves, ch.side)
    alpha = rc_alpha(filter_hz, dt) if base.sensors.enabled else 1.0
    parts = []
    for travel, fill, vent, meas, ps, start in zip(ch.travels, ch.fills, ch.vents, ch.measured,
                                                   ch.supplies, ch.starts, strict=True):
        sim = _replay(travel, fill, vent, start, ch.area, dead, ps, gas.p0,
                      gas.K * gas.R * gas.T, gas.K, dt / tau_open, dt / tau_close, c_fill,
                      c_choked, valve.zeta_choked, c_dis, dt, alpha, math.exp(-leak * dt))
        parts.append((meas - sim) * 1e-3)
    return np.concatenate(parts)


def _delay_interval(cost: Callable[[float], float]) -> tuple[float, float, float]:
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


#: The replay's coefficients in fit order: (field, unit) of each.
_COEFFS = (('c_fill', 'sqrt(m kg)'), ('c_choked_fill', 'm s'), ('c_dis', 'm s'),
           ('dead_volume', 'm^3'))


def _regimes(ch: _Chamber, base: CylinderParams) -> dict[str, int]:
    """Return the samples of each valve regime: unchoked and choked filling, venting."""
    zeta = getattr(base.valves, ch.side).zeta_choked
    p0 = base.gas.p0
    out = {'c_fill': 0, 'c_choked_fill': 0, 'c_dis': 0}
    for fill, vent, meas, ps in zip(ch.fills, ch.vents, ch.measured, ch.supplies, strict=True):
        choked = meas < zeta * ps
        out['c_fill'] += int((fill & ~vent & ~choked).sum())
        out['c_choked_fill'] += int((fill & ~vent & choked).sum())
        out['c_dis'] += int((vent & ~fill & (meas > p0 + 0.05 * (ps - p0))).sum())
    return out


def _input_errors(ch: _Chamber, base: CylinderParams, x: np.ndarray,
                  full: Callable[[np.ndarray], np.ndarray], taus: Sequence[float],
                  alpha: float) -> np.ndarray:
    """
    Return the standard errors [log] the noise in the replay's inputs gives the fitted `x`.

    Errors in variables: the supply inputs carry the transducer's white noise (`ch.noise`)
    and each replay starts from a noisy first reading, and the few samples of a fast
    transient (choked filling) carry that noise into the values while the fit absorbs it
    from their residuals. INPUT_REFITS refits, each with fresh noise of the same level added
    to the inputs, show it: the root mean square of their changes.
    """
    if ch.noise <= 0.0:
        return np.zeros_like(x)
    rng = np.random.default_rng(INPUT_SEED)
    start_noise = ch.noise * math.sqrt(alpha / (2.0 - alpha))    # the RC-filtered noise's
    changes = []
    for _ in range(INPUT_REFITS):
        noisy = replace(ch, supplies=tuple(s + ch.noise * rng.standard_normal(s.size)
                                           for s in ch.supplies),
                        starts=tuple(p + start_noise * float(rng.standard_normal())
                                     for p in ch.starts))
        with np.errstate(over='ignore', invalid='ignore'):
            refit = optimize.least_squares(
                lambda z, noisy=noisy: _residuals(noisy, base, *full(z), *taus), x,
                method='lm', diff_step=1e-4)
        changes.append(refit.x - x)
    return np.sqrt(np.mean(np.square(changes), axis=0))


def _fit_chamber(ch: _Chamber, base: CylinderParams,
                 stops: Stops) -> tuple[list[Estimate], list[Missing]]:
    """Return the identified and missing valve leaves and dead volume of one chamber."""
    side = ch.side
    valve = getattr(base.valves, side)
    dead_field = f'cylinder.dead_volume_{side}'
    fields = [f'valves.{side}.{k}' for k, _ in _COEFFS[:3]] + [dead_field]
    delay_fields = [f'valves.{side}.tau_open', f'valves.{side}.tau_close']
    counts = _regimes(ch, base)
    missing: list[Missing] = []
    free = []
    for i, (key, _) in enumerate(_COEFFS[:3]):
        need = MIN_CHOKED if key == 'c_choked_fill' else MIN_FLOWING
        if counts[key] >= need:
            free.append(i)
        else:
            regime = {'c_fill': 'unchoked filling', 'c_choked_fill': 'choked filling',
                      'c_dis': 'venting'}[key]
            missing.append(Missing(fields[i], f'chamber {side.upper()} has {counts[key]} '
                                   f'samples of {regime} (at least {need} needed)',
                                   RECORD['endstop']))
    if not free:
        missing.append(Missing(dead_field, f'no valve of chamber {side.upper()} flows long '
                               f'enough to replay its pressure', RECORD['endstop']))
        missing += [Missing(f, f'no valve of chamber {side.upper()} flows long enough to '
                            f'replay its pressure', RECORD['endstop']) for f in delay_fields]
        return [], missing
    if stops.source == 'base':
        missing.append(Missing(dead_field, stops.note + '; the dead volume needs the stop '
                               'readings', RECORD['endstop']))
    else:
        free.append(3)
    dead0 = getattr(base.geometry, f'dead_volume_{side}')
    # the sensor's cut-off is fitted with them (RC parts vary, and the base file's value is
    # assumed, not measured): the dead volumes' fast transients are mostly the filter's
    if base.sensors.enabled:
        free.append(4)
    x0_full = np.log([valve.c_fill, valve.c_choked_fill, valve.c_dis, dead0,
                      base.sensors.pressure_filter_hz])
    free_idx = np.array(free)
    taus = [valve.tau_open, valve.tau_close]

    def full(x: np.ndarray) -> np.ndarray:
        v = x0_full.copy()
        v[free_idx] = x
        with np.errstate(over='ignore'):   # a diverged fit: infinite, then 'not determined'
            return np.exp(v)

    def fit(x0: np.ndarray) -> Any:
        with np.errstate(over='ignore', invalid='ignore'):   # trial steps may overshoot
            return optimize.least_squares(
                lambda x: _residuals(ch, base, *full(x), *taus), x0, method='lm',
                diff_step=1e-4)

    # the opening delay acts in whole samples: fit the coefficients for a count of samples,
    # walk downhill in the count from the base file's, then the closing delay, then both
    # delays' intervals; a delay the data do not show keeps the base file's in the fits
    x = x0_full[free_idx]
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
    intervals = {}
    for which in (1, 0):
        coeffs = full(result.x)

        def cost(tau: float, which: int = which, coeffs: np.ndarray = coeffs) -> float:
            trial_taus = list(taus)
            trial_taus[which] = tau
            return float(np.sum(_residuals(ch, base, *coeffs, *trial_taus) ** 2))

        centre, low, high = _delay_interval(cost)
        intervals[which] = (centre, low, high)
        if (high - low) / math.sqrt(12.0) <= MAX_RELATIVE_SE * centre:
            taus[which] = centre
        else:
            taus[which] = (valve.tau_open, valve.tau_close)[which]
        result = fit(result.x)
    coeffs = full(result.x)
    lengths = [m.size for m in ch.measured]
    inflation = max(1.0, 1.0 / (base.dt * 2.0 * base.sensors.pressure_filter_hz))
    se_log = robust_errors(result.jac, result.fun, _blocks(lengths, base.dt), inflation)
    # add the change when the replay may also leak to the atmosphere at a fitted rate [1/s],
    # a freedom the plant model lacks: the model error a fit to perfect data would show
    with np.errstate(over='ignore', invalid='ignore'):
        leaky = optimize.least_squares(
            lambda x: _residuals(ch, base, *full(x[:-1]), *taus, LEAK_SCALE * x[-1]),
            np.append(result.x, 0.0), method='lm', diff_step=1e-4)
    se_log = np.sqrt(se_log ** 2 + (leaky.x[:-1] - result.x) ** 2
                     + _input_errors(ch, base, result.x, full, taus, sensor_alpha(base)) ** 2)
    rms = math.sqrt(2.0 * result.cost / result.fun.size)
    note = (f'pressure replay of chamber {side.upper()}, {result.fun.size} samples, '
            f'rms {rms:.2f} kPa')
    if 4 in free:
        j = free.index(4)
        note += (f', its sensor filter fitted at {coeffs[4]:.1f} Hz (standard error '
                 f'{coeffs[4] * se_log[j]:.1f} Hz; the base file says '
                 f'{base.sensors.pressure_filter_hz:g} Hz)')
    estimates = []
    for j, i in enumerate(free[:len(free) - (4 in free)]):
        unit = _COEFFS[i][1]
        with np.errstate(invalid='ignore', over='ignore'):   # not finite: 'not determined'
            se = float(coeffs[i] * se_log[j])
        estimates.append(Estimate(fields[i], float(coeffs[i]), unit, se, note))
    for which, name in ((0, delay_fields[0]), (1, delay_fields[1])):
        centre, low, high = intervals[which]
        estimates.append(Estimate(
            name, float(centre), 's', (high - low) / math.sqrt(12.0),
            f'{note}; grid search, equal fit over [{low * 1e3:.2f}, {high * 1e3:.2f}] ms'))
    return estimates, missing


def identify_valves(bags: Sequence[BagData], base: CylinderParams,
                    stops: Stops | None = None, bar: Progress | None = None
                    ) -> tuple[list[Estimate], list[Missing]]:
    """
    Return the valve coefficients, delays and dead volumes the bags give, and the rest.

    `bar` counts each chamber's fit as it ends.
    """
    stops = end_stops(bags, base) if stops is None else stops
    estimates: list[Estimate] = []
    missing: list[Missing] = []
    for ch in _chambers(bags, base, stops):
        try:
            est, miss = _fit_chamber(ch, base, stops)
        except (ValueError, FloatingPointError, ZeroDivisionError,
                np.linalg.LinAlgError) as exc:
            why = f'the pressure replay of chamber {ch.side.upper()} failed ({exc})'
            est = []
            miss = [Missing(f'valves.{ch.side}.{k}', why, RECORD['endstop'])
                    for k in ('c_fill', 'c_choked_fill', 'c_dis', 'tau_open', 'tau_close')]
            miss.append(Missing(f'cylinder.dead_volume_{ch.side}', why, RECORD['endstop']))
        estimates += est
        missing += miss
        if bar is not None:
            bar.update()
    return estimates, missing


# ---------------------------------------------------------------------------------------------
# Friction
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class SlidingData:
    """
    The sliding samples of the friction fit: v [m/s], a [m/s^2], dP [Pa], F_p [N].

    `added` [kg] is each sample's bag's added mass, `block` its block of the robust errors.
    """

    v: np.ndarray
    a: np.ndarray
    dp: np.ndarray
    fp: np.ndarray
    added: np.ndarray
    block: np.ndarray


def sliding_data(bags: Sequence[BagData], base: CylinderParams, cutoff_hz: float,
                 v_min: float, stops: Stops | None = None) -> SlidingData:
    """Return the filtered, differentiated samples of all bags where the piston slides."""
    dt, geo, gas = base.dt, base.geometry, base.gas
    b, a = signal.butter(2, cutoff_hz * 2.0 * dt)
    alpha = sensor_alpha(base)
    stops = end_stops(bags, base) if stops is None else stops
    y_a, y_b = stops.y_a, stops.y_b
    # an end-stop contact spreads over the filter's response: leave out 2/f_c around it
    widen = np.ones(2 * math.ceil(2.0 / (cutoff_hz * dt)) + 1)
    block = max(1, round(BLOCK_S / dt))
    parts: list[tuple[np.ndarray, ...]] = []
    for i, bag in enumerate(bags):
        if bag.y.size < max(50, 3 * widen.size):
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
        ids = i * 10 ** 7 + np.flatnonzero(keep) // block
        parts.append((v[keep], acc[keep], (pa - pb)[keep], fp[keep],
                      np.full(int(keep.sum()), bag.added_mass), ids))
    if not parts:
        return SlidingData(*(np.empty(0),) * 6)
    return SlidingData(*(np.concatenate(c) for c in zip(*parts)))


#: Sliding samples above this multiple of the Stribeck velocity feed the linear (Coulomb,
#: viscous, dP-slope) stage; the slower ones then give the static level and the Stribeck velocity.
STRIBECK_FACTOR = 3.0


def _linear_fit(design: np.ndarray, target: np.ndarray, blocks: np.ndarray,
                inflation: float) -> tuple[np.ndarray, np.ndarray]:
    """Return the least-squares solution and its robust standard errors (`robust_errors`)."""
    values = np.linalg.lstsq(design, target, rcond=None)[0]
    return values, robust_errors(design, design @ values - target, blocks, inflation)


def friction_r2(data: SlidingData, law: Any, mass: float) -> dict[str, float | None]:
    """Return R^2 (3.5.6) of a friction law on sliding data, per direction (None if empty)."""
    f_hat = data.fp - (mass + data.added) * data.a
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

    `half_rise` [N] is half the last rise of F_p: the static friction lies within it of `fp`;
    `rate` [N/s] how fast F_p rose towards the breakaway: half its value over the time since
    it was below half of it.
    """

    direction: np.ndarray
    dp: np.ndarray
    fp: np.ndarray
    half_rise: np.ndarray
    rate: np.ndarray

    def select(self, keep: np.ndarray) -> 'Breakaways':
        """Return the breakaways where `keep` is True."""
        return Breakaways(*(getattr(self, k)[keep] for k in
                            ('direction', 'dp', 'fp', 'half_rise', 'rate')))


#: A breakaway counts if the piston rested this many samples and then slid this many counts.
REST_SAMPLES = 30
BREAK_COUNTS = 3
#: How far back [s] the rise of F_p before a breakaway is followed (`Breakaways.rate`) ...
RISE_HORIZON = 1.0
#: ... and the fastest rise [N/s] of a slow breakaway: the pushes of `excite push` rise at
#: 30-70 N/s on the HFC; a random mode's full valve at about 2000 N/s, reading 1-3 N low
#: (the filtered pressures lag the force; the LFC's pushes rise at about 300 N/s).
SLOW_RATE = 150.0


def breakaways(bags: Sequence[BagData], base: CylinderParams,
               stops: Stops | None = None) -> Breakaways:
    """Return every breakaway from rest of all bags, each with its rise rate."""
    geo, gas, dt = base.geometry, base.gas, base.dt
    alpha = sensor_alpha(base)
    res = base.sensors.encoder_resolution
    stops = end_stops(bags, base) if stops is None else stops
    horizon = round(RISE_HORIZON / dt)
    out: list[tuple[float, ...]] = []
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
            if not stops.y_a + END_MARGIN < bag.y[k] < stops.y_b - END_MARGIN:
                continue
            rise = fp[k - 1] - fp[k - 11]
            # how slowly F_p rose: half its breakaway value over the time since it was below it
            back = direction * fp[max(0, k - 1 - horizon):k - 1][::-1]
            below = np.flatnonzero(back < 0.5 * direction * fp[k - 1])
            rise_time = (below[0] + 1 if below.size else back.size) * dt
            rate = 0.5 * abs(fp[k - 1]) / rise_time
            # the piston broke away during the last rise: take the middle of it
            out.append((float(direction), float(pa[k - 1] - pb[k - 1]),
                        float(fp[k - 1] - 0.5 * rise), 0.5 * abs(float(rise)), float(rate)))
    arr = np.array(out, dtype=float).reshape(-1, 5)
    return Breakaways(*(arr[:, i] for i in range(5)))


def _static_error(levels: np.ndarray, half_rise: np.ndarray) -> float:
    """
    Return the standard error of a static level: the mean's, and the bracket's in quadrature.

    Each breakaway places F_s within +-half_rise of its estimate; that bracket, as a uniform
    spread, may be common to all of them (the same pulses), so it does not average out.
    """
    sem = float(levels.std(ddof=1) / math.sqrt(levels.size))
    return math.hypot(sem, float(half_rise.mean()) / math.sqrt(3.0))


#: Fewest slow breakaways per direction for the static friction.
MIN_BREAKAWAYS = 2
#: The low-pass ratio of the second kinetic fit that measures the filtering's bias.
FILTER_CHECK = 0.7


def _kinetic_columns(data: SlidingData, model: str, with_mass: bool,
                     directions: Sequence[str]) -> tuple[list[tuple[str, str]], np.ndarray]:
    """Return the (field, unit) keys and the design matrix of the kinetic fit."""
    sign = np.sign(data.v)
    cols: list[np.ndarray] = []
    keys: list[tuple[str, str]] = []
    if with_mass:
        cols.append(data.a)
        keys.append(('cylinder.mass', 'kg'))
    if model == 'hfc':
        for d in directions:
            sel = data.v > 0 if d == 'p' else data.v < 0
            cols += [sign * sel, data.dp * sel, data.v * sel]
            keys += [(f'friction.fc0_{d}', 'N'), (f'friction.beta_{d}', 'N/Pa'),
                     (f'friction.cv_{d}', 'N s/m')]
    else:
        cols += [sign, data.v]
        keys += [('friction.fc', 'N'), ('friction.cv', 'N s/m')]
    return keys, np.column_stack(cols)


def _kinetic_fit(data: SlidingData, keep: np.ndarray, model: str, with_mass: bool,
                 mass: float, directions: Sequence[str],
                 inflation: float) -> tuple[list[tuple[str, str]], np.ndarray, np.ndarray]:
    """
    Fit (M,) the Coulomb level, dP slope and viscous coefficient to the `keep` samples.

    Returns the (field, unit) keys, the values and their standard errors; linear least squares
    of F_p - dM a (with M) or F_p - (M + dM) a (M known).
    """
    keys, design = _kinetic_columns(data, model, with_mass, directions)
    target = data.fp - (data.added if with_mass else mass + data.added) * data.a
    values, errors = _linear_fit(design[keep], target[keep], data.block[keep], inflation)
    return keys, values, errors


#: The lag [s] of F_p behind the force at a breakaway, per rise rate: a random mode's rise of
#: about 2000 N/s reads up to 4 N low. A fast breakaway's level carries it as an error.
RATE_LAG = 0.002
#: Without enough slow breakaways, those rising at most this many times as fast as the slowest.
SLOWEST_SPREAD = 1.5


def _static_level(levels: np.ndarray, events: Breakaways) -> tuple[float, float, str]:
    """
    Return a static level, its standard error and what it came from.

    The slow breakaways alone where there are MIN_BREAKAWAYS of them; else the slowest there
    are (rising at most SLOWEST_SPREAD times as fast as the MIN_BREAKAWAYS-th slowest), with
    the lag their rise rate makes (RATE_LAG) in quadrature: a fast rise reads low.
    """
    rate = np.abs(events.rate)
    slow = rate <= SLOW_RATE
    if slow.sum() >= MIN_BREAKAWAYS:
        return (float(levels[slow].mean()), _static_error(levels[slow], events.half_rise[slow]),
                f'{int(slow.sum())} slow breakaways used (F_p rising under {SLOW_RATE:g} N/s), '
                f'{int((~slow).sum())} fast ones left out')
    slowest = rate <= SLOWEST_SPREAD * np.sort(rate)[MIN_BREAKAWAYS - 1]
    lag = float(rate[slowest].mean()) * RATE_LAG
    error = math.hypot(_static_error(levels[slowest], events.half_rise[slowest]), lag)
    return (float(levels[slowest].mean()), error,
            f'{int(slowest.sum())} slowest breakaways used (F_p rising at '
            f'{rate[slowest].min():.0f}-{rate[slowest].max():.0f} N/s; {int(slow.sum())} under '
            f'{SLOW_RATE:g} N/s), {int((~slowest).sum())} faster ones left out; their rise '
            f'adds {lag:.2g} N to the standard error')


def _mass_identifiable(bags: Sequence[BagData], base: CylinderParams, model: str) -> str | None:
    """Return why the mass cannot be fitted with this friction model, or None if it can."""
    geo = base.geometry
    if model != 'hfc' or not math.isclose(geo.area_a, geo.area_b):
        return None
    if len({b.added_mass for b in bags}) >= 2:
        return None
    return ("on equal areas F_p = A dP is the dP-dependent friction's own beta dP term, so "
            'any mass fits (beta = A - M a/dP); bags with two or more known added masses '
            'separate them')


def identify_friction(bags: Sequence[BagData], base: CylinderParams, *, model: str,
                      with_mass: bool, cutoff_hz: float, v_min: float,
                      stops: Stops | None = None,
                      ) -> tuple[list[Estimate], list[Missing], dict[str, float], list[str]]:
    """
    Return the friction (and mass) estimates, the missing leaves, R^2 and notes.

    In two stages, as in 3.5: the samples sliding faster than STRIBECK_FACTOR Stribeck
    velocities (the base file's) give the Coulomb level, the dP slope and the viscous
    coefficient by linear least squares (with M when `with_mass` and the bags can separate
    it); the slow breakaways from rest then give the static level, F_s = F_p at the first
    motion. Kept from the base file, as the thesis measured or tuned them by other means: the
    static friction's dP slope (a breakaway fixes one point of the line) and the Stribeck
    velocity (the filtered data around a stick-slip transition cannot resolve it).
    """
    stops = end_stops(bags, base) if stops is None else stops
    law = base.friction.as_hfc()
    notes: list[str] = []
    missing: list[Missing] = []
    if with_mass:
        why = _mass_identifiable(bags, base, model)
        if why is not None:
            missing.append(Missing('cylinder.mass', why, RECORD['mass']))
            with_mass = False
    added = sorted({b.added_mass for b in bags} - {0.0})
    if not with_mass:
        extra = f' (plus {", ".join(f"{m:g}" for m in added)} kg added in some bags)' \
            if added else ''
        notes.append(f"mass: the base file's {base.mass:g} kg is used{extra}; the kinetic "
                     f'friction absorbs any error in it')
    data = sliding_data(bags, base, cutoff_hz, v_min, stops)
    v_fast = STRIBECK_FACTOR * max(law.vs_p, law.vs_n)
    fast = np.abs(data.v) > v_fast
    directions = []
    for d, label, sel in (('p', 'positive', data.v > 0), ('n', 'negative', data.v < 0)):
        count = int((sel & fast).sum())
        if count >= MIN_SLIDING:
            directions.append(d)
            continue
        why = (f'{count} samples slide faster than {v_fast * 1e3:.0f} mm/s in the {label} '
               f'direction (at least {MIN_SLIDING} needed)')
        keys = [f'friction.{k}_{d}' for k in ('fc0', 'beta', 'cv')] if model == 'hfc' \
            else ['friction.fc', 'friction.cv']
        missing += [Missing(k, why, RECORD['random']) for k in keys
                    if k not in {m.field for m in missing}]
    if model == 'classical' and len(directions) < 2:
        directions = []
    if not directions and with_mass:
        missing.append(Missing('cylinder.mass', 'no kinetic friction fit to separate it from',
                               RECORD['random']))
        with_mass = False
    values: dict[str, float] = {}
    errors: dict[str, float] = {}
    units: dict[str, str] = {}
    notes_of: dict[str, str] = {}
    mass = base.mass
    r2: dict[str, float] = {}
    if directions:
        keep = fast & (((data.v > 0) & ('p' in directions)) | ((data.v < 0) & ('n' in directions)))
        inflation = max(1.0, 1.0 / (base.dt * 2.0 * cutoff_hz))
        keys, lin, lin_se = _kinetic_fit(data, keep, model, with_mass, base.mass, directions,
                                         inflation)
        low = sliding_data(bags, base, FILTER_CHECK * cutoff_hz, v_min, stops)
        keep_low = (np.abs(low.v) > v_fast) & (((low.v > 0) & ('p' in directions))
                                               | ((low.v < 0) & ('n' in directions)))
        _, lin_low, _ = _kinetic_fit(low, keep_low, model, with_mass, base.mass, directions,
                                     inflation)
        values.update(zip((k for k, _ in keys), lin))
        errors.update(zip((k for k, _ in keys), np.hypot(lin_se, lin - lin_low)))
        units.update(keys)
        mass = values.get('cylinder.mass', base.mass)
    # stage 2: the static level from the slow breakaways (the slowest there are where too few
    # are slow); its dP slope stays the base file's
    events = breakaways(bags, base, stops)
    groups_ = (('fs0_p', events.direction > 0), ('fs0_n', events.direction < 0)) \
        if model == 'hfc' else (('fs', np.ones(events.direction.size, dtype=bool)),)
    kinds = []
    for key, sel in groups_:
        field_path = f'friction.{key}'
        picked = events.select(sel)
        if picked.direction.size < MIN_BREAKAWAYS:
            missing.append(Missing(field_path, f'{picked.direction.size} breakaways from rest '
                                   f'(at least {MIN_BREAKAWAYS} needed)', RECORD['push']))
            continue
        if model == 'hfc':
            d = key[-1]
            levels = picked.direction * (picked.fp - getattr(law, f'alpha_{d}') * picked.dp)
        else:
            levels = np.abs(picked.fp)
        value, error, kind = _static_level(levels, picked)
        values[field_path], errors[field_path], units[field_path] = value, error, 'N'
        notes_of[field_path] = (f'{kind} (F_s = F_p in the middle of its last rise before the '
                                f'first motion)')
        kinds.append(f'{key} {kind}')
    if kinds:
        notes.append('static friction: ' + '; '.join(kinds))
    if directions:
        fitted = _law_from(model, {**_kept_values(law, model),
                                   **{k.split('.', 1)[1]: v for k, v in values.items()
                                      if k.startswith('friction.')}})
        r2 = {k: v for k, v in friction_r2(data, fitted, mass).items() if v is not None}
    note = (f'friction fit (3.5.1) of {int((data.v > 0).sum())} + {int((data.v < 0).sum())} '
            f'sliding samples, R^2 ' + ' / '.join(f'{v:.2f}' for v in r2.values()))
    estimates = [Estimate(k, float(values[k]), units[k], float(errors[k]),
                          notes_of.get(k, note))
                 for k in sorted(errors, key=lambda k: (k.startswith('friction'), k))]
    return estimates, missing, r2, notes


def _kept_values(law: Any, model: str) -> dict[str, float]:
    """Return the base friction law's values in `model`'s keys (averaged into classical)."""
    if model == 'hfc':
        return {k: getattr(law, k) for k in _HFC_FIELDS}
    return {'fs': 0.5 * (law.fs0_p + law.fs0_n), 'fc': 0.5 * (law.fc0_p + law.fc0_n),
            'cv': 0.5 * (law.cv_p + law.cv_n), 'vs': 0.5 * (law.vs_p + law.vs_n)}


def _law_from(model: str, values: dict[str, float]) -> Any:
    """Return the friction law object of fitted values (keys as in the config file)."""
    from pneumatic_servo.model.params import ClassicalFriction, HfcFriction
    if model == 'hfc':
        return HfcFriction(**{k: values[k] for k in _HFC_FIELDS})
    return ClassicalFriction(**{k: values[k] for k in ('fs', 'fc', 'cv', 'vs')})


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


#: Leaves that may be exactly zero (slopes, viscous coefficients); every other must be > 0.
_MAY_BE_ZERO = ('friction.beta', 'friction.cv')


def plausible(estimates: Sequence[Estimate]) -> tuple[list[Estimate], list[Missing]]:
    """Split estimates into the plausible ones and the rest (sign, finiteness, error)."""
    keep: list[Estimate] = []
    out: list[Missing] = []
    for e in estimates:
        low_ok = e.value >= 0.0 if e.field.startswith(_MAY_BE_ZERO) else e.value > 0.0
        record = RECORD[_experiment_for(e.field)]
        if not (math.isfinite(e.value) and math.isfinite(e.std_error)):
            # no number printed: a non-finite one would say nothing and break --json readers
            out.append(Missing(e.field, 'not determined (the fit gives no finite value or '
                               'standard error)', record))
            continue
        text = f'identified as {e.value:.4g} {e.unit}'
        if not low_ok:
            out.append(Missing(e.field, f'{text}: implausible sign', record))
        elif e.std_error > MAX_RELATIVE_SE * abs(e.value) and e.value != 0.0:
            out.append(Missing(e.field, f'{text}, standard error {e.std_error:.3g} {e.unit} '
                               f'(more than {MAX_RELATIVE_SE:.0%} of it): the bags do not '
                               f'excite it enough', record))
        else:
            keep.append(e)
    return keep, out


def _experiment_for(field_path: str) -> str:
    """Return the excitation experiment that excites a parameter best."""
    if field_path.startswith('friction.fs'):
        return 'push'
    if field_path.startswith(('friction.', 'cylinder.mass')):
        return 'random'
    return 'endstop'


def _bag_summary(bag: BagData, base: CylinderParams, stops: Stops) -> str:
    """Return what one bag shows: valve switching, motion, stop contacts."""
    a, b = stop_contacts(bag, base)
    switches = int(np.count_nonzero(np.diff(bag.u, axis=0)))
    moving = float(np.count_nonzero(np.diff(bag.y))) * base.dt
    stops_text = ', '.join(f'presses the piston on the {s} stop' for s, c in
                           (('A', a), ('B', b)) if c is not None) or 'no end-stop contact'
    extra = f', {bag.added_mass:g} kg added' if bag.added_mass else ''
    return (f'{_label(bag)}: {bag.t.size} samples, {switches} valve switchings, moving '
            f'{moving:.1f} s, {stops_text}{extra}')


def identify(bags: Sequence[BagData], base: CylinderParams, *,
             groups: Sequence[str] = ('friction', 'valves'), friction_model: str = 'hfc',
             cutoff_hz: float = 50.0, v_min: float = 0.005,
             strict: bool = False, progress: str = '') -> Identification:
    """
    Estimate the `groups` of parameters from the bags, starting from the base cylinder.

    What the bags cannot give is in `missing` (the base file's value is kept); with `strict`
    that is an IdentificationError instead, and so is a result with nothing identified. A
    `progress` label draws a bar of the fits (each chamber's, the friction's) on a terminal.
    """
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
    if not bags:
        raise IdentificationError('no bags to identify from')
    names = ', '.join(_label(b) for b in bags)
    stops = end_stops(bags, base)
    out = Identification(bags=tuple(b.name for b in bags), friction_model=friction_model,
                         stops=stops)
    out.notes = [_bag_summary(b, base, stops) for b in bags] + [f'end stops: {stops.note}']
    estimates: list[Estimate] = []
    with_friction = 'friction' in groups or 'mass' in groups
    bar = Progress(2 * ('valves' in groups) + with_friction, progress, unit=' fits') \
        if progress else None
    try:
        if 'valves' in groups:
            est, miss = identify_valves(bags, base, stops, bar)
            estimates += est
            out.missing += miss
        if with_friction:
            try:
                est, miss, out.r2, notes = identify_friction(
                    bags, base, model=friction_model, with_mass='mass' in groups,
                    cutoff_hz=cutoff_hz, v_min=v_min, stops=stops)
            except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
                why = f'the friction fit failed ({exc})'
                keys = _HFC_FIELDS if friction_model == 'hfc' else ('fs', 'fc', 'cv')
                est, notes = [], []
                miss = [Missing(f'friction.{k}', why, RECORD['random']) for k in keys
                        if not k.startswith(('alpha', 'vs'))]
            estimates += est
            out.missing += miss
            out.notes += notes
            if bar is not None:
                bar.update()
    finally:
        if bar is not None:
            bar.close()
    out.estimates, implausible = plausible(estimates)
    out.missing += implausible
    if not out.estimates:
        reasons = list(dict.fromkeys(f'{m.reason}; record {m.record}' for m in out.missing))
        raise IdentificationError(f'{names}: nothing can be identified: ' + '; '.join(reasons))
    if strict and out.missing:
        m = out.missing[0]
        raise IdentificationError(f'{names}: {m.field} is not identified ({m.reason}); '
                                  f'record {m.record} (without --strict the base '
                                  f"file's value is kept)")
    dead = next((e.value for e in out.estimates if e.field == 'cylinder.dead_volume_a'),
                base.geometry.dead_volume_a)
    out.frame_shift = dead / base.geometry.area_a - stops.y_a
    return out


def frame_note(result: Identification, base: CylinderParams) -> str | None:
    """Return what the identified file's frame does to the bags' positions, None if nothing."""
    if result.stops is None or abs(result.frame_shift) < 0.5 * base.sensors.encoder_resolution:
        return None
    shift = result.frame_shift
    return (f'position frame: y_a0 = {(result.stops.y_a + shift) * 1e3:.2f} mm in this file, '
            f'the bags read {result.stops.y_a * 1e3:.2f} mm at the A stop: their positions are '
            f'{shift * 1e3:+.2f} mm in this frame (recalibrate the encoder offset; `validate` '
            f'shifts them)')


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
    units = {'fs': 'N', 'fc': 'N', 'cv': 'N s/m', 'vs': 'm/s', 'alpha': 'N/Pa', 'beta': 'N/Pa'}
    out: dict[str, Any] = {'model': model}
    for key, value in _kept_values(base.friction.as_hfc(), model).items():
        stem = key.split('_')[0]
        out[key] = {'value': float(value), 'unit': units[stem.rstrip('0')],
                    'source': f'not identified: the {base_name} friction law, as {model}'}
    return out


def _node(doc: dict[str, Any], field_path: str) -> tuple[dict[str, Any], str]:
    *parents, key = field_path.split('.')
    node = doc
    for part in parents:
        node = node[part]
    return node, key


def cylinder_document(base_file: str | Path, base: CylinderParams, result: Identification,
                      name: str) -> dict[str, Any]:
    """
    Return the base file's document with every identified leaf replaced (and named `name`).

    The friction takes the identified model; its values that were not identified are the
    base file's, converted if its model differs; a missing leaf's source says why and what to
    record. The description names the bags and any move of the position frame.
    """
    doc = load_yaml(base_file)
    doc['name'] = name
    bags = ', '.join(Path(b).name for b in result.bags)
    doc['description'] = f'identified from {bags} (base {Path(base_file).name})'
    note = frame_note(result, base)
    if note:
        doc['description'] += f'; {note}'
    if any(e.field.startswith('friction.') for e in result.estimates) or \
            any(m.field.startswith('friction.') for m in result.missing):
        doc['friction'] = _kept_friction(doc, base, result.friction_model,
                                         Path(base_file).name)
    for m in result.missing:
        node, key = _node(doc, m.field)
        if key in node:
            node[key] = {**{k: node[key][k] for k in ('value', 'unit')},
                         'source': f'base file (not identifiable from {bags}: {m.reason}; '
                                   f'record {m.record})'}
    for e in result.estimates:
        node, key = _node(doc, e.field)
        node[key] = _leaf(e, bags)
    return doc


_FIELD_IN_ERROR = re.compile(r': ([a-z_]+(?:\.[a-z0-9_]+)+) = ')


def checked_document(base_file: str | Path, base: CylinderParams, result: Identification,
                     name: str) -> tuple[dict[str, Any], Identification]:
    """
    Return `cylinder_document` after the cylinder loader's own checks (ranges, fc <= fs).

    An identified leaf the loader refuses is treated as implausible: it goes to `missing`
    with the loader's words, the base file's value is kept, and the check runs again.
    """
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'check.yaml'
        while True:
            doc = cylinder_document(base_file, base, result, name)
            path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')
            try:
                load_cylinder(path)
                return doc, result
            except ConfigError as exc:
                text = str(exc).split(': ', 1)[-1]
                match = _FIELD_IN_ERROR.search(': ' + text)
                named = match.group(1) if match else None
                if named not in {e.field for e in result.estimates}:
                    raise IdentificationError('the identified values do not make a valid '
                                              f'cylinder file: {text}') from None
                why = f'refused by the cylinder file checks ({text})'
                result = replace(
                    result, estimates=[e for e in result.estimates if e.field != named],
                    missing=[*result.missing,
                             Missing(named, why, RECORD[_experiment_for(named)])])
