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
Discrete-valued model predictive control, DVMPC (thesis 4.4), as a `Controller`.

At every control instant (the first sample of each hold period) it builds the problem of
`dvmpc_solvers` from the measured sample and solves it: modes M1-M8, cost (4.4.1)-(4.4.2),
constraint (4.4.7), prediction with the controller's own nominal model (`prediction`).
Choices where the thesis is silent (each a parameter in config/dvmpc.yaml):

- velocity of the initial state: backward difference of the encoder over `velocity_window`
  (thesis step 3); the initial acceleration is the model's at the measured pressures;
- the reference over the horizon: the current reference extrapolated with its own velocity and
  acceleration (the controller interface gives no preview; on the multistep both are zero);
- valve delay states in the prediction (default on): the controller replays its own commands
  through the valve model (3.6.7) to know each valve's switching state, so that a valve it
  opens is predicted to flow only once fully open (4 ms), as the plant's does;
- the prediction schedule: `fine_steps` steps of one control period, then steps of
  `coarse_step` (a whole multiple of the period) up to N_p steps, so that a 1 ms DVMPC can see
  as far ahead as the published 5 ms one at about the same cost (uniform steps: the thesis);
- the warm start is the previous plan shifted by one control period (its last mode repeated),
  whatever the prediction steps' lengths.
"""

from __future__ import annotations

import bisect
from collections import deque
import copy
from dataclasses import dataclass
from functools import partial
import math
import time
from typing import Any, Mapping

from pneumatic_servo.control.base import Controller, Gain
from pneumatic_servo.control.dvmpc.ahead import INLINE, Job
from pneumatic_servo.control.dvmpc.prediction import initial_accel, NominalModel, ValveTables
from pneumatic_servo.control.dvmpc.solvers import (
    ExhaustiveSolver,
    NomadSolver,
    predict_state,
    Problem,
    SearchSolver,
    Solution,
    Solver,
    warm_up,
)
from pneumatic_servo.control.modes import DVMPC_ALLOWED, mode_of
from pneumatic_servo.errors import ConfigError
from pneumatic_servo.model.params import (
    check_keys,
    ClassicalFriction,
    CylinderParams,
    load_yaml,
    read_bool,
    read_choice,
    read_int,
    read_quantity,
)
from pneumatic_servo.model.valves import valve_state_step
from pneumatic_servo.resources import config_path
from pneumatic_servo.signals import Reference, Sample, ValveCommand

SOLVERS = ('search', 'exhaustive', 'nomad')
_COMMON_NUM = {
    'd': ('s^2', 0.0, 10.0), 'v_threshold': ('m^2', 0.0, 1.0),
    'pressure_switch': ('m', 0.0, 1.0), 'velocity_window': ('s', 0.0, 1.0),
    'time_budget': ('s', 0.0, 10.0), 'beam_decel': ('m/s^2', 0.0, 1.0e3),
}
_COMMON_INT = {'beam_width': (1, 1 << 16), 'per_first_mode': (0, 64),
               'node_budget': (1, 1 << 30), 'refine_budget': (0, 1 << 30),
               'nomad_max_bb_eval': (1, 1 << 20), 'substeps': (1, 100)}
_COMMON_BOOL = ('valve_delays', 'local_search', 'solve_ahead')
#: Solves ahead kept until taken: the oldest (the one a worker that fell behind is running)
#: and the newest; one between them is dropped past this many (the worker never runs it).
MAX_PENDING = 4
#: Settings whose 0 is allowed (it means off, or no threshold).
_CLOSED_AT_ZERO = ('time_budget', 'v_threshold', 'beam_decel')
_WEIGHTS = {'w_v': 's^3/m', 'w_du': 's m', 'w_p': 's^5 m^3 kg^-2', 'w_ps': 's^5 m^3 kg^-2'}
#: The prediction schedule's bounds (reasons in config/dvmpc.yaml): the longest step and the
#: longest horizon [s], and the most prediction steps.
MAX_STEP, MAX_HORIZON, MAX_N_P = 0.02, 0.25, 200


def setting_unit(name: str) -> str | None:
    """Return the SI unit of numeric setting `name` ('1' for integers), None if not numeric."""
    if name in _WEIGHTS:
        return _WEIGHTS[name]
    if name in _COMMON_NUM:
        return _COMMON_NUM[name][0]
    if name == 'coarse_step':
        return 's'
    return '1' if name in _COMMON_INT or name in ('n_p', 'fine_steps') else None


@dataclass(frozen=True, slots=True)
class DvmpcSettings:
    """Validated DVMPC parameters for one (cylinder, hold) pair, SI units."""

    n_p: int
    w_v: float
    w_du: float
    w_p: float
    w_ps: float
    blocks: tuple[int, ...] | None
    fine_steps: int         # prediction steps of one control period, first
    coarse_step: float      # s, the length of every later step (a multiple of the period)
    d: float
    v_threshold: float
    pressure_switch: float
    velocity_window: float
    beam_width: int
    per_first_mode: int
    node_budget: int
    refine_budget: int
    time_budget: float      # s, 0 = no time budget
    beam_decel: float       # m/s^2, the beam's rest estimate (search.py `_rank`); 0 = off
    nomad_max_bb_eval: int
    substeps: int
    valve_delays: bool
    local_search: bool
    solver: str
    solve_ahead: bool = False


def load_settings(cylinder: str, hold_ms: int, path: str | None = None,
                  overrides: Mapping[str, Any] | None = None) -> DvmpcSettings:
    """
    Read config/dvmpc.yaml (or `path`) for `cylinder` at ZOH `hold_ms`; ConfigError if bad.

    `overrides` maps any DvmpcSettings field to a replacement value. They replace the values
    in the file's tree, which is then read again by the same checks (the errors then name
    "dvmpc overrides"); a whole float sets an integer field and 0.0 or 1.0 a boolean one (the
    CLI's --gain gives floats),
    and a new n_p drops the file's blocks when they no longer sum to it.
    """
    file = path or config_path('dvmpc')
    doc = load_yaml(file)
    settings = _read_settings(doc, cylinder, hold_ms, file)
    if overrides:
        unknown = sorted(set(overrides) - set(DvmpcSettings.__slots__))
        if unknown:
            raise ConfigError(f'dvmpc overrides: unknown key(s) {", ".join(unknown)}; '
                              f'allowed: {", ".join(DvmpcSettings.__slots__)}')
        settings = _read_settings(_with_overrides(doc, cylinder, hold_ms, overrides),
                                  cylinder, hold_ms, 'dvmpc overrides')
    return settings


def gain_table(cylinder: str, hold_ms: int) -> tuple[Gain, ...]:
    """
    Return DVMPC's scalar settings for (cylinder weights, hold) with their units and ranges.

    If dvmpc.yaml publishes no table for this hold, the smallest published hold's table gives
    the defaults (DVMPC itself refuses that hold when selected); `blocks` is not a scalar.
    """
    doc = load_yaml(config_path('dvmpc'))
    holds = sorted(doc['weights'][cylinder], key=int)
    key = _hold_key(hold_ms)
    settings = load_settings(cylinder, int(key if key in holds else holds[0]))
    period = int(key if key in holds else holds[0]) * 1e-3
    out = [Gain('n_p', settings.n_p, '', 1, MAX_N_P),
           Gain('fine_steps', settings.fine_steps, '', 0, MAX_N_P),
           Gain('coarse_step', settings.coarse_step, 's', period, MAX_STEP)]
    out += [Gain(w, getattr(settings, w), unit, 0.0, 1.0) for w, unit in _WEIGHTS.items()]
    out += [Gain(k, getattr(settings, k), unit, low, high,
                 low_open=k not in _CLOSED_AT_ZERO)
            for k, (unit, low, high) in _COMMON_NUM.items()]
    out += [Gain(k, getattr(settings, k), '', low, high) for k, (low, high) in _COMMON_INT.items()]
    out += [Gain(k, getattr(settings, k)) for k in _COMMON_BOOL]
    out += [Gain('solver', settings.solver, choices=SOLVERS)]
    return tuple(out)


def _hold_key(hold_ms: int) -> str:
    """Return the weights table's key for a hold: no hold runs at the 1 ms sample period."""
    return str(max(int(hold_ms), 1))


def _read_settings(doc: Mapping[str, Any], cylinder: str, hold_ms: int,
                   file: str) -> DvmpcSettings:
    check_keys(doc, '', ('common', 'weights'), file)
    check_keys(doc, 'common', tuple(_COMMON_NUM) + tuple(_COMMON_INT) +
               _COMMON_BOOL + ('solver',), file)
    values: dict[str, Any] = {}
    for key, (unit, low, high) in _COMMON_NUM.items():
        values[key] = read_quantity(doc, f'common.{key}', unit, low, high, file,
                                    low_open=key not in _CLOSED_AT_ZERO)
    for key, (low, high) in _COMMON_INT.items():
        values[key] = read_int(doc, f'common.{key}', low, high, file)
    for key in _COMMON_BOOL:
        values[key] = read_bool(doc, f'common.{key}', file)
    values['solver'] = read_choice(doc, 'common.solver', SOLVERS, file)
    table = check_keys(doc, 'weights', ('hfc', 'lfc'), file)
    if cylinder not in table:
        raise ConfigError(f'{file}: weights has no cylinder {cylinder!r}; known: '
                          f'{", ".join(table)}')
    holds = check_keys(doc, f'weights.{cylinder}', tuple(table[cylinder]), file)
    key = _hold_key(hold_ms)
    if key not in holds:
        raise ConfigError(f'{file}: weights.{cylinder} has no entry for a {hold_ms} ms hold; '
                          f'published: {", ".join(sorted(holds, key=int))} ms')
    base = f'weights.{cylinder}.{key}'
    check_keys(doc, base, ('n_p', 'blocks', 'fine_steps', 'coarse_step') + tuple(_WEIGHTS),
               file)
    values['n_p'] = read_int(doc, f'{base}.n_p', 1, MAX_N_P, file)
    values.update(_read_schedule(doc, base, holds[key], values['n_p'], int(key) * 1e-3, file))
    for name, unit in _WEIGHTS.items():
        values[name] = read_quantity(doc, f'{base}.{name}', unit, 0.0, 1.0, file)
    blocks = holds[key].get('blocks')
    if blocks is not None:
        if not (isinstance(blocks, list) and blocks and
                all(isinstance(b, int) and not isinstance(b, bool) and b >= 1 for b in blocks)
                and sum(blocks) == values['n_p']):
            raise ConfigError(f'{file}: {base}.blocks = {blocks!r} must be positive integers '
                              f'summing to n_p = {values["n_p"]}')
        blocks = tuple(blocks)
    values['blocks'] = blocks
    return DvmpcSettings(**values)


def _read_schedule(doc: Mapping[str, Any], base: str, entry: Mapping[str, Any], n_p: int,
                   period: float, file: str) -> dict[str, Any]:
    """
    Read the prediction schedule of one weights entry: fine_steps, coarse_step.

    Absent, the schedule is the thesis' (every step one control period). ConfigError unless
    coarse_step is a whole multiple of the period within [period, MAX_STEP] and the horizon
    fine_steps*period + (n_p - fine_steps)*coarse_step is at most MAX_HORIZON.
    """
    fine = read_int(doc, f'{base}.fine_steps', 0, n_p, file) if 'fine_steps' in entry else 0
    coarse = read_quantity(doc, f'{base}.coarse_step', 's', period, MAX_STEP, file) \
        if 'coarse_step' in entry else period
    multiple = round(coarse / period)
    if abs(multiple * period - coarse) > 1e-9 * period:
        raise ConfigError(f'{file}: {base}.coarse_step = {coarse!r} s must be a whole multiple '
                          f'of the {period * 1e3:g} ms control period, in [{period:g}, '
                          f'{MAX_STEP:g}] s')
    horizon = fine * period + (n_p - fine) * multiple * period
    if horizon > MAX_HORIZON * (1 + 1e-9):
        raise ConfigError(f'{file}: {base}: horizon = fine_steps*{period:g} s + (n_p - '
                          f'fine_steps)*coarse_step = {horizon:g} s is out of range (0, '
                          f'{MAX_HORIZON:g}] s')
    return {'fine_steps': fine, 'coarse_step': multiple * period}


def step_lengths(settings: DvmpcSettings, period: float) -> tuple[int, ...]:
    """Return each prediction step's length in control periods of `period` seconds."""
    multiple = round(settings.coarse_step / period)
    return (1,) * settings.fine_steps + (multiple,) * (settings.n_p - settings.fine_steps)


def _with_overrides(doc: Mapping[str, Any], cylinder: str, hold_ms: int,
                    overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Return a copy of the settings tree with the override values in place of the file's."""
    doc = copy.deepcopy(dict(doc))
    common = doc['common']
    weights = doc['weights'][cylinder][_hold_key(hold_ms)]
    for k, v in overrides.items():
        if (k in _COMMON_INT or k in ('n_p', 'fine_steps')) and isinstance(v, float) and \
                v.is_integer():
            v = int(v)                                          # --gain values are floats
        if k in _COMMON_BOOL and isinstance(v, float) and v in (0.0, 1.0):
            v = bool(v)                                         # --gain solve_ahead=1
        if k == 'blocks':
            weights.pop('blocks', None)
            if v is not None:
                weights['blocks'] = list(v) if isinstance(v, (list, tuple)) else v
        elif k in ('n_p', *_WEIGHTS):
            weights[k] = {**weights[k], 'value': v}
        elif k in ('fine_steps', 'coarse_step'):
            weights[k] = {**weights.get(k, {'unit': setting_unit(k), 'source': 'override'}),
                          'value': v}
        elif k in _COMMON_BOOL or k == 'solver':
            common[k] = v
        else:
            common[k] = {**common[k], 'value': v}
    blocks = weights.get('blocks')
    if 'n_p' in overrides and 'blocks' not in overrides and isinstance(blocks, list) and \
            sum(blocks) != weights['n_p']['value']:
        del weights['blocks']
    return doc


def make_solver(settings: DvmpcSettings, seed: int = 0) -> Solver:
    """Build the solver named in `settings`."""
    if settings.solver == 'search':
        return SearchSolver(settings.beam_width, settings.node_budget,
                            settings.time_budget or math.inf, settings.per_first_mode,
                            settings.local_search, settings.refine_budget,
                            settings.beam_decel)
    if settings.solver == 'exhaustive':
        return ExhaustiveSolver()
    return NomadSolver(settings.nomad_max_bb_eval, seed)


class Dvmpc(Controller):
    """
    DVMPC; `step` solves at each control instant, `observe` tracks the held samples.

    With `solve_ahead`, the solve of a control instant starts one control period h earlier:
    at the instant where the previous command is applied, from the state the model predicts
    at this instant under that command (`solvers.predict`; the valve switching states
    replayed, the reference extrapolated with its velocity and acceleration), run by `solves`
    (`ahead.Inline` at once, by default; the real-time process gives it a worker thread), and
    taken at this instant. The first instant of a run or of a swap has nothing solved for it:
    it holds the command applied (all valves closed at a run's start; the previous
    controller's last at a swap, `applied`) and solves ahead for the next, so that a solve
    never runs inside a sample and the runner's `Inline` and the real-time process's worker
    decide the same commands. A solve not done at its instant is a deadline miss
    (`late_solves`, internal 'solve_late'), never waited for: the newest solve done since,
    one made for an earlier instant, is taken with its plan shifted on to now (`stale_takes`;
    a solve a little longer than the period then still steers, one period old, instead of
    every later one starting late and the loop replaying one plan open loop; not one older
    than the horizon); with none, the previous plan's move for now, the one it predicted
    (with no plan yet, the command held).
    """

    INTERNALS = ('e', 'v_est', 'mode', 'cost', 'constraint_ok', 'lyapunov', 'solve_time',
                 'nodes', 'exact', 'budget_hit', 'solve_late')

    __slots__ = ('cylinder', 'settings', 'model', 'tables', 'solver', 'hold_steps', 'h',
                 'lengths', '_starts', 'warm_up_time', '_window', '_ys', '_valves', '_inc',
                 '_cmd', '_plan', '_age', '_horizon', '_last', 'solves', '_jobs', '_instant',
                 'late_solves', 'ahead_solves', 'stale_takes')

    def __init__(self, cylinder: CylinderParams, settings: DvmpcSettings, *,
                 model_mass: float | None = None, hold_steps: int = 1,
                 solver: Solver | None = None):
        super().__init__('dvmpc', self.INTERNALS)
        self.cylinder = cylinder
        self.settings = settings
        self.hold_steps = max(1, int(hold_steps))
        self.h = self.hold_steps * cylinder.dt
        self.model = NominalModel.from_cylinder(
            cylinder, cylinder.mass if model_mass is None else model_mass)
        self.lengths = step_lengths(settings, self.h)
        self.tables = ValveTables(self.model, self.hold_steps, settings.substeps,
                                  settings.valve_delays, tuple(sorted(set(self.lengths) | {1})))
        #: each prediction step's start, in control periods from now (the warm start's clock)
        self._starts = tuple(sum(self.lengths[:i]) for i in range(settings.n_p))
        #: the horizon in control periods: a plan older than this has no move left for now
        self._horizon = sum(self.lengths)
        self.solver = solver if solver is not None else make_solver(settings)
        #: seconds spent compiling (or loading from numba's cache) the search at construction
        self.warm_up_time = warm_up(self.model, self.tables, self.h) \
            if isinstance(self.solver, SearchSolver) else 0.0
        self._window = max(1, round(settings.velocity_window / cylinder.dt))
        va, vb = cylinder.valves.a, cylinder.valves.b
        dt = cylinder.dt
        self._inc = ((dt / va.tau_open, dt / va.tau_close), (dt / va.tau_open, dt / va.tau_close),
                     (dt / vb.tau_open, dt / vb.tau_close), (dt / vb.tau_open, dt / vb.tau_close))
        #: where the solves ahead run (`ahead.INLINE`: at once; a `Worker` in real time)
        self.solves = INLINE
        self.reset()

    def reset(self) -> None:
        """Forget the position history, valve states, the previous plan and any solve ahead."""
        self._ys: deque[float] = deque(maxlen=self._window + 1)
        self._valves = [0.0, 0.0, 0.0, 0.0]
        self._cmd: ValveCommand = DVMPC_ALLOWED[0]
        #: the last plan taken, as solved (its step 0 at its own instant), and its age: the
        #: control periods since that instant (a miss applies the plan's move for its age)
        self._plan: tuple[int, ...] | None = None
        self._age = 0
        self._last = dict.fromkeys(self.INTERNALS, 0.0)
        self._last['mode'] = 1.0
        #: the solves ahead not yet taken, newest last, each with the instant it is for
        self._jobs: deque[tuple[int, Job]] = deque()
        self._instant = 0
        #: solves ahead taken at their instant, those not done by then (deadline misses), and
        #: late ones taken at a later instant, shifted
        self.ahead_solves = self.late_solves = self.stale_takes = 0

    def _track(self, sample: Sample) -> None:
        self._ys.append(sample.y)

    def _apply(self, cmd: ValveCommand) -> None:
        """Advance the replayed valve switching states (3.6.7) by one sample under `cmd`."""
        _replay(self._valves, cmd, self._inc)

    def applied(self, command: ValveCommand) -> None:
        """Take the command another controller applied as this one's (a swap's warm-up)."""
        if command in DVMPC_ALLOWED:      # every sliding-mode command is one of M1-M8
            self._cmd = command

    def observe(self, sample: Sample, ref: Reference) -> None:
        """Track a held sample: the position, and the valves under the held command."""
        self._track(sample)
        self._apply(self._cmd)

    def velocity(self) -> float:
        """Backward-difference velocity over the window (fewer samples at the start)."""
        ys = self._ys
        n = len(ys) - 1
        return 0.0 if n < 1 else (ys[-1] - ys[0]) / (n * self.cylinder.dt)

    def _move(self, plan: tuple[int, ...], age: int) -> int:
        """Return the mode `plan` chose for `age` control periods after its instant."""
        return plan[bisect.bisect_right(self._starts, age) - 1]

    def _shifted(self, plan: tuple[int, ...] | None, k: int) -> tuple[int, ...] | None:
        """Return a per-step plan `k` control periods on (its last mode repeated)."""
        if plan is None:
            return None
        return tuple(self._move(plan, s + k) for s in self._starts)

    def problem(self, sample: Sample, ref: Reference) -> Problem:
        """Build the optimisation problem of this control instant (the sample is tracked)."""
        return self._problem(sample.y, self.velocity(), sample.pa, sample.pb, ref.y, ref.v,
                             ref.a, tuple(self._valves), self._cmd, self._plan, self._age)

    def _problem(self, y: float, v: float, pa: float, pb: float, y_ref: float, v_ref: float,
                 a_ref: float, valves: tuple[float, ...], cmd: ValveCommand,
                 plan: tuple[int, ...] | None, age: int) -> Problem:
        """Build the problem from a state, the reference now, the valves, command and plan."""
        s = self.settings
        h, n = self.h, s.n_p
        ts = [h * (t + ell) for t, ell in zip(self._starts, self.lengths, strict=True)]
        yd = [y_ref + v_ref * t + 0.5 * a_ref * t * t for t in ts]
        vd = [v_ref + a_ref * t for t in ts]
        w_p = s.w_ps if abs(y - y_ref) < s.pressure_switch else s.w_p
        blocks = s.blocks or (1,) * n
        shifted = self._shifted(plan, age + 1)  # the warm start: the plan one period on
        warm = None if shifted is None else [shifted[i] for i in _block_starts(blocks)]
        ca = self.tables.state_index('a', valves[0], valves[1])
        cb = self.tables.state_index('b', valves[2], valves[3])
        return Problem(self.model, self.tables, h, y=y, v=v, pa=pa, pb=pb, yd=yd, vd=vd,
                       y_ref=y_ref, v_ref=v_ref, w_v=s.w_v, w_du=s.w_du, w_p=w_p, d=s.d,
                       v_threshold=s.v_threshold, prev_mode=mode_of(DVMPC_ALLOWED, cmd),
                       ca=ca, cb=cb, blocks=blocks, warm=warm, lengths=self.lengths)

    def _solve_next(self, y: float, v: float, pa: float, pb: float, ref: Reference,
                    valves: tuple[float, ...], cmd: ValveCommand,
                    plan: tuple[int, ...] | None, age: int) -> tuple[Problem, Solution]:
        """
        Solve the next control instant's problem: from the state predicted there under `cmd`.

        (y, v, pa, pb) and `valves` are this instant's measured state and replayed valve
        states, `cmd` what it applies, `plan` and `age` the plan it comes from. Runs in the
        solves' thread: it reads only what is passed in and what never changes, and the valve
        tables' memos (one dict get or set at a time, atomic under the GIL).
        """
        y, v, pa, pb = float(y), float(v), float(pa), float(pb)
        y, v, pa, pb = predict_state(
            self.model, self.tables, self.h, y, v, initial_accel(self.model, v, pa, pb), pa, pb,
            self.tables.state_index('a', valves[0], valves[1]),
            self.tables.state_index('b', valves[2], valves[3]), mode_of(DVMPC_ALLOWED, cmd))
        after = list(valves)
        for _ in range(self.hold_steps):         # the valves over the hold, as `observe` will
            _replay(after, cmd, self._inc)
        h = self.h
        prob = self._problem(y, v, pa, pb, ref.y + ref.v * h + 0.5 * ref.a * h * h,
                             ref.v + ref.a * h, ref.a, tuple(after), cmd, plan, age)
        return prob, self.solver.solve(prob)

    def step(self, sample: Sample, ref: Reference) -> ValveCommand:
        """Solve at this control instant (or take the solve ahead) and return the command."""
        self._track(sample)
        e = sample.y - ref.y
        if not self.settings.solve_ahead:
            t0 = time.perf_counter()
            prob = self.problem(sample, ref)
            self._take(prob, self.solver.solve(prob), time.perf_counter() - t0, e)
        else:
            self._step_ahead(sample, ref, e)
        self._apply(self._cmd)
        return self._cmd

    def _step_ahead(self, sample: Sample, ref: Reference, e: float) -> None:
        self._instant += 1
        now, jobs = self._instant, self._jobs
        valves, v = tuple(self._valves), self.velocity()
        # the newest done (each `done` read once: the worker may set it meanwhile), unless it
        # is older than a horizon
        done = next((k for k in range(len(jobs) - 1, -1, -1) if jobs[k][1].done
                     and now - jobs[k][0] < self._horizon), None)
        late = bool(jobs) and (done is None or jobs[done][0] != now)
        if done is not None:
            target, job = jobs[done]
            for _ in range(done + 1):            # it, and the older ones: never taken now
                jobs.popleft()
            prob, sol = job.value
            self._take(prob, sol, job.elapsed, e)
            if target == now:
                self.ahead_solves += 1
            else:                                # made for an earlier instant: its move now
                self.stale_takes += 1
                self._age = now - target
                mode = self._move(self._plan, self._age)
                self._cmd = DVMPC_ALLOWED[mode - 1]
                self._last['mode'] = float(mode)
        elif self._plan is not None:             # nothing done since: the plan's next move
            self._age += 1
            self._cmd = DVMPC_ALLOWED[self._move(self._plan, self._age) - 1]
        if late:
            self.late_solves += 1
        if done is None:       # the first instant (the command held) or a miss with no result
            self._last = {**self._last, 'e': e, 'v_est': v,
                          'mode': float(mode_of(DVMPC_ALLOWED, self._cmd))}
        self._last['solve_late'] = float(late)
        # the loop's share: a snapshot; the prediction, the problem and the solve are the job's
        job = Job(partial(self._solve_next, sample.y, v, sample.pa, sample.pb, ref, valves,
                          self._cmd, self._plan, self._age))
        if len(jobs) >= MAX_PENDING:
            del jobs[1]          # keep the oldest (it may be running) and the newer ones
        jobs.append((now + 1, job))
        self.solves.submit(job)

    def _take(self, prob: Problem, sol: Solution, elapsed: float, e: float) -> None:
        """Apply a solution: its plan, its first mode, its figures as internals."""
        self._plan, self._age = sol.sequence, 0
        self._cmd = DVMPC_ALLOWED[sol.first - 1]
        self._last = {
            'e': e, 'v_est': prob.v, 'mode': float(sol.first), 'cost': sol.cost,
            'constraint_ok': float(sol.constraint_ok), 'lyapunov': prob.v0,
            'solve_time': elapsed, 'nodes': float(sol.nodes), 'exact': float(sol.exact),
            'budget_hit': float(sol.budget_hit), 'solve_late': 0.0}

    def internals(self) -> dict[str, float]:
        """Signals of the last solve (solve time in s, cost J, (4.4.7) held, mode, nodes)."""
        return dict(self._last)


def _block_starts(blocks: tuple[int, ...]) -> list[int]:
    """Return the first prediction step of every decision block."""
    return [sum(blocks[:i]) for i in range(len(blocks))]


def _replay(valves: list[float], cmd: ValveCommand, inc: tuple) -> None:
    """Advance valve switching states (3.6.7) in place by one sample under `cmd`."""
    for i, u in enumerate(cmd):
        inc_open, inc_close = inc[i]
        valves[i] = valve_state_step(valves[i], u, inc_open, inc_close)


def weights_for(cylinder: CylinderParams) -> str:
    """
    Return the weights table of dvmpc.yaml for a cylinder: its own name if published.

    Another cylinder (a user's file) takes the table of the preset with its kind of friction:
    'lfc' for the classical law, 'hfc' for the pressure-dependent one; `--gain` tunes it.
    """
    if cylinder.name in ('hfc', 'lfc'):
        return cylinder.name
    return 'lfc' if isinstance(cylinder.friction, ClassicalFriction) else 'hfc'


def build(cylinder: CylinderParams, *, model_mass: float | None = None,
          estimator: str = 'filtered',
          overrides: Mapping[str, Any] | None = None, hold_steps: int = 1) -> Dvmpc:
    """
    Registry builder: DVMPC for `cylinder` with its published weights at this hold.

    `estimator` is accepted for the common builder signature; DVMPC uses the encoder's
    backward difference (thesis step 3) whatever it is. The prediction step is the hold.
    """
    hold_ms = round(max(1, hold_steps) * cylinder.dt * 1e3)
    settings = load_settings(weights_for(cylinder), hold_ms, overrides=overrides)
    return Dvmpc(cylinder, settings, model_mass=model_mass, hold_steps=hold_steps)


#: The registry passes the hold length (samples) to builders that declare they need it.
build.needs_hold = True
