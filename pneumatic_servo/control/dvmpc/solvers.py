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
The DVMPC optimisation problem (4.4.1)-(4.4.7) and its solvers, behind one interface.

`solve(problem) -> Solution(sequence, cost, constraint_ok, nodes, exact, ...)`. The
prediction steps i = 1..N last l_i control periods h each (l_i = 1 in the thesis; a schedule
such as 5 steps of 1 ms then 14 of 5 ms at h = 1 ms sees as far as 15 steps of 5 ms), step i
ending at t_i = h*(l_1 + ... + l_i). The cost of a mode sequence is

    J = sum_i l_i*t_i*|y_i - yd_i| + w_v*sum_i l_i*(v_i - vd_i)^2
        + w_du*sum_i switches(u_{i-1}, u_i)
        + w_p*sum_i l_i*((Pa_i - Pd)^2 + (Pb_i - Pd)^2),        Pd = (P0 + Ps)/2,

(4.4.1) with every stage weighted by its length so that each sum stays the thesis' integral
over the horizon divided by h (with l_i = 1 it is the thesis' i*h*|e_i| sum); the switches are
counted per step as in (4.4.2), u_0 the command applied now, and w_p already replaced by w_ps
when the measured |e| < 2 mm (`pressure_weight`). A sequence satisfies (4.4.7) when
V_N < V_0 or V_N < V_threshold, V = (yd - y)^2 + d*(vd - v)^2, at the horizon's end t_N. When
no evaluated sequence satisfies it, every solver returns the sequence of least V_N (the one
closest to satisfying it) with `constraint_ok=False` (ties of V_N, typically a stuck piston,
go to the largest pneumatic force towards the reference). Move blocking: the N steps are
grouped in decision blocks of given lengths (in steps), one mode per block.

Solvers:
- `ExhaustiveSolver`: all 8^B block sequences as one numpy batch (the reference, B <= ~6).
- `SearchSolver` (default): compiled (numba, `dvmpc_search`) beam search with per-first-mode
  diversity and the warm start (the previous plan shifted by one control period) always kept, then
  a local search (block and suffix changes) and a depth-first branch and bound (each
  `refine_budget` nodes at most) whose lower bound is the partial cost plus the next step's exact
  position term. Exact (`exact=True`) only when proven: no beam level pruned, or the branch and
  bound completed. Its worst case is bounded by a node budget (prediction steps) and an optional
  time budget; past either, the remaining beam levels hold each node's last mode
  (`budget_hit=True`).
- `NomadSolver`: NOMAD's mesh adaptive direct search (PyNomadBBO, optional), set up as the
  thesis did: one integer variable in [1, 8] per decision, (4.4.7) as a progressive-barrier
  constraint. Its default set-up ('lean', `NOMAD_SETUPS`) is how one would run NOMAD on a
  small integer problem with a millisecond budget: the poll alone (orthogonal 2N directions,
  the last success first) plus the cheap speculative search, no quadratic-model, SGTELIB or
  Nelder-Mead searches, whose model building costs seconds per solve at 15 variables.
  'default' is NOMAD 4's own defaults, for comparison.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import multiprocessing
import time
from typing import Protocol, Sequence
import weakref

import numpy as np

from pneumatic_servo.control.dvmpc.prediction import (
    initial_accel,
    integrate,
    N_MODES,
    NominalModel,
    SWITCHES,
    ValveTables,
)
from pneumatic_servo.control.dvmpc.search import search, TIE_TOLERANCE

#: |e| below which w_ps replaces w_p (4.4.1, notes.md) [m].
PRESSURE_WEIGHT_SWITCH = 2e-3


class Problem:
    """One DVMPC optimisation: initial state, horizon references, weights, constraint."""

    __slots__ = ('model', 'tables', 'h', 'y', 'v', 'a', 'pa', 'pb', 'ca', 'cb', 'prev_mode',
                 'yd', 'vd', 'w_v', 'w_du', 'w_p', 'p_des', 'd', 'v_threshold', 'v0',
                 'blocks', 'warm', 'lengths', 'group', 'itae_w')

    def __init__(self, model: NominalModel, tables: ValveTables, h: float, *, y: float,
                 v: float, pa: float, pb: float, yd: Sequence[float], vd: Sequence[float],
                 y_ref: float, v_ref: float, w_v: float, w_du: float, w_p: float, d: float,
                 v_threshold: float, prev_mode: int = 1, ca: int = 0, cb: int = 0,
                 blocks: Sequence[int] | None = None, warm: Sequence[int] | None = None,
                 lengths: Sequence[int] | None = None):
        """
        State (SI), refs yd/vd at steps 1..N, previous mode 1..8, warm plan per block.

        lengths: each prediction step's length in control periods h (default all 1), each one
        of the valve tables' `multiples`.
        """
        self.model, self.tables, self.h = model, tables, float(h)
        self.y, self.v, self.pa, self.pb = float(y), float(v), float(pa), float(pb)
        self.a = initial_accel(model, self.v, self.pa, self.pb)
        self.ca, self.cb = int(ca), int(cb)
        if not 1 <= prev_mode <= N_MODES:
            raise ValueError(f'prev_mode = {prev_mode} must be a mode in 1..{N_MODES}')
        self.prev_mode = int(prev_mode)
        self.yd = np.asarray(yd, dtype=float)
        self.vd = np.asarray(vd, dtype=float)
        n = len(self.yd)
        if n < 1 or len(self.vd) != n:
            raise ValueError('yd and vd must have the same length N_p >= 1')
        self.blocks = tuple(int(b) for b in blocks) if blocks is not None else (1,) * n
        if sum(self.blocks) != n or min(self.blocks) < 1:
            raise ValueError(f'blocks {self.blocks} must be positive and sum to N_p = {n}')
        if warm is not None and (len(warm) != len(self.blocks) or
                                 not all(1 <= m <= N_MODES for m in warm)):
            raise ValueError(f'warm start {warm} must give one mode 1..8 per block')
        self.warm = tuple(int(m) for m in warm) if warm is not None else None
        self.w_v, self.w_du, self.w_p = float(w_v), float(w_du), float(w_p)
        self.p_des = 0.5 * (model.p0 + model.ps)
        self.d, self.v_threshold = float(d), float(v_threshold)
        self.v0 = (y_ref - self.y) ** 2 + self.d * (v_ref - self.v) ** 2
        self.lengths = tuple(int(m) for m in lengths) if lengths is not None else (1,) * n
        if len(self.lengths) != n or not set(self.lengths) <= set(tables.multiples):
            raise ValueError(f'lengths {self.lengths} must give N_p = {n} step lengths, each '
                             f"one of the valve tables' {tables.multiples}")
        #: per step: (valve-table group, 1 if the step is longer than h: the fill flow's
        #: choked/unchoked switch is then placed inside it, `prediction.integrate`), and the
        #: ITAE weights l_i * t_i (shared by the problems of this horizon: read only)
        self.group, self.itae_w = tables.schedule(self.lengths, self.h)

    @property
    def n_steps(self) -> int:
        """Return the prediction horizon N_p [steps]."""
        return len(self.yd)

    def block_starts(self) -> list[int]:
        """Return the first prediction step (0-based) of every decision block."""
        starts, i = [], 0
        for b in self.blocks:
            starts.append(i)
            i += b
        return starts

    def expand_blocks(self, block_modes: Sequence[int]) -> tuple[int, ...]:
        """Return the per-step mode sequence of one mode per block."""
        return tuple(m for m, b in zip(block_modes, self.blocks, strict=True) for _ in range(b))


def pressure_weight(error: float, w_p: float, w_ps: float) -> float:
    """Return the pressure weight: w_ps while the measured |e| < 2 mm, else w_p (4.4.1)."""
    return w_ps if abs(error) < PRESSURE_WEIGHT_SWITCH else w_p


@dataclass(frozen=True, slots=True)
class Solution:
    """A solver's answer: per-step modes 1..8, cost J, (4.4.7) held, nodes, proven optimal."""

    sequence: tuple[int, ...]
    cost: float
    constraint_ok: bool
    nodes: int
    exact: bool
    v_end: float = math.nan
    budget_hit: bool = False

    @property
    def first(self) -> int:
        """Return the mode to apply now."""
        return self.sequence[0]


class Solver(Protocol):
    """Anything with `solve(problem) -> Solution`."""

    name: str

    def solve(self, problem: Problem) -> Solution:
        """Return the best mode sequence found for `problem`."""


def _step_block(p: Problem, state, modes, i0: int, length: int):
    """
    Advance nodes `state` through prediction steps i0..i0+length-1 in mode index `modes`.

    `state` = (y, v, a, pa, pb, ca, cb) broadcastable against `modes`; returns the new state
    and the stage cost of those steps (without switching).
    """
    y, v, a, pa, pb, ca, cb = state
    t = p.tables
    model = p.model
    w_v, w_p, p_des = p.w_v, p.w_p, p.p_des
    cost = 0.0
    for i in range(i0, i0 + length):
        g, split, ell = p.group[i, 0], bool(p.group[i, 1]), p.lengths[i]
        dt = p.h * ell / t.substeps
        fwa, vwa = t.fill_wa[g, ca, modes], t.vent_wa[g, ca, modes]
        fwb, vwb = t.fill_wb[g, cb, modes], t.vent_wb[g, cb, modes]
        for j in range(t.substeps):
            y, v, a, pa, pb = integrate(model, dt, y, v, a, pa, pb, fwa[..., j], vwa[..., j],
                                        fwb[..., j], vwb[..., j], split)
        if t.delays:
            ca, cb = t.trans_a[g, ca, modes], t.trans_b[g, cb, modes]
        stage = p.itae_w[i] * np.abs(y - p.yd[i]) + ell * (w_v * np.square(v - p.vd[i]))
        if w_p:
            stage = stage + ell * (w_p * (np.square(pa - p_des) + np.square(pb - p_des)))
        cost = cost + stage
    return (y, v, a, pa, pb, ca, cb), cost


def predict(p: Problem, mode: int) -> tuple[float, float, float, float]:
    """
    Return the model's (y, v, pa, pb) one control period h after `p`'s state, in `mode`.

    The solver's own prediction of a step of one period (valve tables of multiple 1) from the
    valve switching states (ca, cb) of `p`: the state a solve ahead starts from.
    """
    return predict_state(p.model, p.tables, p.h, p.y, p.v, p.a, p.pa, p.pb, p.ca, p.cb, mode)


def predict_state(model: NominalModel, tables: ValveTables, h: float, y: float, v: float,
                  a: float, pa: float, pb: float, ca: int, cb: int,
                  mode: int) -> tuple[float, float, float, float]:
    """Return `predict`'s (y, v, pa, pb) from a state, without building a Problem."""
    g, m = tables.group(1), int(mode) - 1
    dt = h / tables.substeps
    fwa, vwa = tables.fill_wa[g, ca, m], tables.vent_wa[g, ca, m]
    fwb, vwb = tables.fill_wb[g, cb, m], tables.vent_wb[g, cb, m]
    for j in range(tables.substeps):
        y, v, a, pa, pb = integrate(model, dt, y, v, a, pa, pb, fwa[j], vwa[j], fwb[j],
                                    vwb[j])
    return float(y), float(v), float(pa), float(pb)


def _v_end(p: Problem, y, v):
    return np.square(p.yd[-1] - y) + p.d * np.square(p.vd[-1] - v)


def _choose(p: Problem, cost: np.ndarray, v_end: np.ndarray, pa: np.ndarray,
            pb: np.ndarray) -> tuple[int, bool]:
    """
    Index of the best feasible candidate, else of the least V_N; and whether feasible.

    Ties of the least V_N (typically: no candidate breaks the piston loose within the
    horizon, so all end where they are) go to the largest pneumatic force towards the final
    reference, so that the controller builds up the force that will let V decrease later.
    """
    feasible = (v_end < p.v0) | (v_end < p.v_threshold)
    if feasible.any():
        return int(np.argmin(np.where(feasible, cost, np.inf))), True
    v_min = v_end.min()
    tied = v_end <= v_min + TIE_TOLERANCE * max(v_min, p.v_threshold)
    towards = np.sign(p.yd[-1] - p.y) * (p.model.area_a * pa - p.model.area_b * pb)
    return int(np.argmax(np.where(tied, towards, -np.inf))), False


def evaluate(p: Problem, block_seqs: np.ndarray):
    """Return (J, V_N, Pa_N, Pb_N) of each row of `block_seqs` (modes 1..8 per block), batched."""
    seqs = np.asarray(block_seqs, dtype=np.intp) - 1
    n = seqs.shape[0]
    ca = np.full(n, p.ca, dtype=np.intp)
    cb = np.full(n, p.cb, dtype=np.intp)
    state = (np.full(n, p.y), np.full(n, p.v), np.full(n, p.a), np.full(n, p.pa),
             np.full(n, p.pb), ca, cb)
    prev = np.full(n, p.prev_mode - 1, dtype=np.intp)
    total = np.zeros(n)
    for k, (i0, length) in enumerate(zip(p.block_starts(), p.blocks, strict=True)):
        modes = seqs[:, k]
        total = total + p.w_du * SWITCHES[prev, modes]
        state, stage = _step_block(p, state, modes, i0, length)
        total = total + stage
        prev = modes
    return total, _v_end(p, state[0], state[1]), state[3], state[4]


class ExhaustiveSolver:
    """All 8^B block sequences in one numpy batch: exact, for small horizons only."""

    name = 'exhaustive'

    def __init__(self, max_sequences: int = 8 ** 6):
        self.max_sequences = int(max_sequences)

    def solve(self, p: Problem) -> Solution:
        """Evaluate every sequence and return the best by the rule of the module docstring."""
        nb = len(p.blocks)
        if N_MODES ** nb > self.max_sequences:
            raise ValueError(f'{N_MODES}^{nb} sequences exceed max_sequences = '
                             f'{self.max_sequences}')
        grids = np.meshgrid(*([np.arange(1, N_MODES + 1)] * nb), indexing='ij')
        seqs = np.stack([g.ravel() for g in grids], axis=1)
        cost, v_end, pa, pb = evaluate(p, seqs)
        best, ok = _choose(p, cost, v_end, pa, pb)
        return Solution(p.expand_blocks(seqs[best]), float(cost[best]), ok, len(seqs), True,
                        float(v_end[best]))


class SearchSolver:
    """
    The default solver: compiled beam search, local search and branch and bound.

    See `dvmpc_search` for the algorithm. width: beam nodes kept per level (exact while no
    level prunes); per_first_mode: children of every first-step mode kept besides; polish:
    run the local search; refine_budget: nodes of the local search and of the branch and
    bound, each, at most; node_budget: prediction steps evaluated at most per solve (a block
    child of length L counts L), all phases together (past it the beam completes by holding
    each node's last mode, `budget_hit=True`; the later phases get what is left);
    time_budget [s]: wall time after which the same happens (inf = none, deterministic);
    beam_decel [m/s^2]: > 0 ranks the beam's children by partial cost plus the ITAE of their
    rest if braked at it (`dvmpc_search._rank`), 0 by partial cost and the next position term.
    `exact=True` only when proven: no level pruned, or the branch and bound completed. The
    answer is never worse than the warm start (the previous plan shifted), which the beam
    always keeps, unless the budget stops the beam first.
    """

    name = 'search'

    def __init__(self, width: int = 16, node_budget: int = 6000,
                 time_budget: float = math.inf, per_first_mode: int = 2, polish: bool = True,
                 refine_budget: int = 2000, beam_decel: float = 0.0):
        if width < 1 or node_budget < 1 or per_first_mode < 0 or refine_budget < 0 or \
                not time_budget > 0.0 or not beam_decel >= 0.0:
            raise ValueError('width, node_budget must be >= 1, per_first_mode, refine_budget, '
                             'beam_decel >= 0 and time_budget > 0')
        self.width = int(width)
        self.node_budget = int(node_budget)
        self.time_budget = float(time_budget)
        self.per_first_mode = int(per_first_mode)
        self.polish = bool(polish)
        self.refine_budget = int(refine_budget)
        self.beam_decel = float(beam_decel)
        self._arrays: dict[tuple[NominalModel, int], tuple] = {}

    def _model_arrays(self, p: Problem) -> tuple:
        """Kernel parameters and valve tables of the problem's model (cached per model)."""
        key = (p.model, id(p.tables))
        hit = self._arrays.get(key)
        if hit is None or hit[0]() is not p.tables:
            hit = self._arrays[key] = (weakref.ref(p.tables), p.model.kernel_params(),
                                       p.tables.kernel_tables())
        return hit[1], hit[2]

    def solve(self, p: Problem) -> Solution:
        """Run the compiled search on `p`; see the class docstring."""
        deadline = time.perf_counter() + self.time_budget if self.time_budget < math.inf \
            else math.inf
        par, (trans, flow, opt) = self._model_arrays(p)
        nb = len(p.blocks)
        seq = np.empty(nb, dtype=np.int64)
        warm = np.full(nb, -1, dtype=np.int64) if p.warm is None else \
            np.array(p.warm, dtype=np.int64) - 1
        blocks = np.array(p.blocks, dtype=np.int64)
        starts = np.array(p.block_starts(), dtype=np.int64)
        root = np.array((p.y, p.v, p.a, p.pa, p.pb))
        sign = float(np.sign(p.yd[-1] - p.y))
        ns = p.tables.substeps
        nodes, ok, cost, v_end, exact, hit = search(
            par, p.h / ns * np.array(p.lengths, dtype=float), p.group, ns, trans, flow, opt,
            np.array((p.yd, p.vd, p.itae_w, p.lengths)),
            (p.w_v, p.w_p, p.p_des), p.w_du * SWITCHES, root, p.ca, p.cb, p.prev_mode - 1,
            blocks, starts, p.v0, p.v_threshold, p.d, sign, self.width, self.per_first_mode,
            self.node_budget, self.refine_budget, self.polish, warm, deadline, seq,
            self.beam_decel)
        return Solution(p.expand_blocks((seq + 1).tolist()), float(cost), bool(ok), int(nodes),
                        bool(exact), float(v_end), bool(hit))


def warm_up(model: NominalModel, tables: ValveTables, h: float) -> float:
    """
    Compile (or load from numba's cache) the search for this model; return the seconds.

    Solves one small problem so that the first control step does not pay the compilation.
    """
    t0 = time.perf_counter()
    y = 0.5 * (model.y_min + model.y_max)
    p = Problem(model, tables, h, y=y, v=0.0, pa=model.p0, pb=model.p0, yd=[y + 0.01] * 3,
                vd=[0.0] * 3, y_ref=y + 0.01, v_ref=0.0, w_v=1e-6, w_du=1e-5, w_p=0.0, d=1e-3,
                v_threshold=1e-7, blocks=(1, 2), warm=(1, 1))
    SearchSolver(width=2, time_budget=10.0, beam_decel=10.0).solve(p)
    return time.perf_counter() - t0


#: NOMAD parameters added to the problem's own, per set-up (see the module docstring).
NOMAD_SETUPS = {
    'lean': ('QUAD_MODEL_SEARCH no', 'SGTELIB_MODEL_SEARCH no', 'NM_SEARCH no',
             'SPECULATIVE_SEARCH yes', 'DIRECTION_TYPE ORTHO 2N',
             'EVAL_QUEUE_SORT DIR_LAST_SUCCESS'),
    'default': (),
}


class NomadCrashed(RuntimeError):
    """NOMAD died (a signal or an abort inside PyNomad) while solving one problem."""


class NomadSolver:
    """
    NOMAD (PyNomadBBO) as in the thesis: one integer in [1, 8] per decision.

    The objective is J, (4.4.7) is a progressive-barrier constraint
    g = min(V_N - V_0, V_N - V_threshold) < 0; x0 is the warm start (else all M1). Among all
    points NOMAD evaluated, the rule of the module docstring picks the answer. `max_bb_eval`
    bounds the evaluations per solve; `seed` makes runs repeatable; `setup` names the search
    options (`NOMAD_SETUPS`). NOMAD 4.6 segfaults on some problems ("ArrayOfDouble: Array is
    not defined", whatever its search options); so where the platform can fork, each solve
    runs in a forked child and a crash raises `NomadCrashed` for that problem instead of
    killing the caller. `last_time` is the last solve's time (s), the fork left out, and
    `last_blackbox_time` the part of it spent in our cost evaluations (numpy), so that NOMAD's
    own share can be told apart.
    """

    name = 'nomad'

    def __init__(self, max_bb_eval: int = 200, seed: int = 0, setup: str = 'lean'):
        import PyNomad  # noqa: F401 - optional dependency: fail here, at construction
        if setup not in NOMAD_SETUPS:
            raise ValueError(f'setup = {setup!r} is unknown; choose one of '
                             f'{", ".join(NOMAD_SETUPS)}')
        self.max_bb_eval = int(max_bb_eval)
        self.seed = int(seed)
        self.setup = setup
        self.last_time = self.last_blackbox_time = math.nan
        methods = multiprocessing.get_all_start_methods()
        self._fork = multiprocessing.get_context('fork') if 'fork' in methods else None

    def solve(self, p: Problem) -> Solution:
        """Run one NOMAD optimisation of problem `p` (in a forked child where possible)."""
        if self._fork is None:
            return self._solve_here(p)
        receive, send = self._fork.Pipe(duplex=False)
        child = self._fork.Process(target=self._child, args=(p, send), daemon=True)
        child.start()
        send.close()
        try:
            sol, self.last_time, self.last_blackbox_time = receive.recv()
        except EOFError:
            sol = None
        finally:
            receive.close()
            child.join()
        if sol is None:
            raise NomadCrashed(f'NOMAD died on this problem (exit code {child.exitcode})')
        return sol

    def _child(self, p: Problem, send) -> None:
        sol = self._solve_here(p)
        send.send((sol, self.last_time, self.last_blackbox_time))
        send.close()

    def _solve_here(self, p: Problem) -> Solution:
        import PyNomad
        start = time.perf_counter()
        nb = len(p.blocks)
        seen: dict[tuple[int, ...], tuple[float, float, float, float]] = {}
        in_blackbox = [0.0]

        def blackbox(x) -> int:
            t0 = time.perf_counter()
            seq = tuple(min(N_MODES, max(1, int(round(x.get_coord(i))))) for i in range(nb))
            if seq not in seen:
                seen[seq] = tuple(float(r[0]) for r in evaluate(p, np.array([seq])))
            cost, v_end = seen[seq][:2]
            g = min(v_end - p.v0, v_end - p.v_threshold)
            x.setBBO(f'{cost!r} {g!r}'.encode())
            in_blackbox[0] += time.perf_counter() - t0
            return 1

        x0 = [float(m) for m in (p.warm if p.warm is not None else (1,) * nb)]
        params = ['BB_OUTPUT_TYPE OBJ PB', 'BB_INPUT_TYPE * I', f'MAX_BB_EVAL {self.max_bb_eval}',
                  f'MAX_EVAL {4 * self.max_bb_eval}', 'DISPLAY_DEGREE 0', f'SEED {self.seed}',
                  'INITIAL_FRAME_SIZE * 2',   # NOMAD 4.6 aborts on some x0 with its default
                  *NOMAD_SETUPS[self.setup]]
        PyNomad.optimize(blackbox, x0, [1.0] * nb, [float(N_MODES)] * nb, params)
        keys = list(seen)
        cost, v_end, pa, pb = np.array([seen[s] for s in keys]).T
        best, ok = _choose(p, cost, v_end, pa, pb)
        self.last_time = time.perf_counter() - start
        self.last_blackbox_time = in_blackbox[0]
        return Solution(p.expand_blocks(keys[best]), float(cost[best]), ok, len(keys), False,
                        float(v_end[best]))
