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

"""The DVMPC optimisation problem (4.4.1)-(4.4.7) and its solvers, behind one interface.

`solve(problem) -> Solution(sequence, cost, constraint_ok, nodes, exact, ...)`. The cost of a
mode sequence over the horizon of N prediction steps of length h is

    J = sum_i i*h*|y_i - yd_i| + w_v*sum_i (v_i - vd_i)^2 + w_du*sum_i switches(u_{i-1}, u_i)
        + w_p*sum_i ((Pa_i - Pd)^2 + (Pb_i - Pd)^2),        i = 1..N, Pd = (P0 + Ps)/2,

with u_0 the command applied now (4.4.2) and w_p already replaced by w_ps when the measured
|e| < 2 mm (`Problem.pressure_weight`). A sequence satisfies (4.4.7) when V_N < V_0 or
V_N < V_threshold, V = (yd - y)^2 + d*(vd - v)^2. When no evaluated sequence satisfies it, every
solver returns the sequence of least V_N (the one closest to satisfying it) with
`constraint_ok=False` (ties of V_N, typically a stuck piston, go to the largest pneumatic
force towards the reference). Move blocking: the N steps are grouped in decision blocks of given
lengths, one mode per block.

Solvers:
- `ExhaustiveSolver`: all 8^B block sequences as one numpy batch (the reference, B <= ~6).
- `BeamSolver` (default): a vectorised tree search; each level expands every kept node into its
  8 children at once, keeps the `width` best by partial cost plus the next step's exact
  position term (admissible), and always keeps the warm start (the previous plan shifted by
  one), so the answer is never worse than the warm start. Exact (`exact=True`) when no level
  had to prune. Its worst case is bounded by a node budget and a time budget; past either, the
  remaining levels hold each node's last mode (`budget_hit=True`).
- `NomadSolver`: NOMAD's mesh adaptive direct search (PyNomadBBO, optional), set up as the
  thesis did: one integer variable in [1, 8] per decision, (4.4.7) as a progressive-barrier
  constraint.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import time
from typing import Protocol, Sequence

import numpy as np

from pneumatic_servo.control.prediction import (
    ChildKernel,
    initial_accel,
    integrate,
    N_MODES,
    NominalModel,
    OPT_A,
    OPT_B,
    SWITCHES,
    ValveTables,
)

#: Relative tolerance within which two V_N count as equal when no candidate satisfies (4.4.7).
TIE_TOLERANCE = 1e-6

#: |e| below which w_ps replaces w_p (4.4.1, notes.md) [m].
PRESSURE_WEIGHT_SWITCH = 2e-3


class Problem:
    """One DVMPC optimisation: initial state, horizon references, weights, constraint."""

    __slots__ = ('model', 'tables', 'h', 'y', 'v', 'a', 'pa', 'pb', 'ca', 'cb', 'prev_mode',
                 'yd', 'vd', 'w_v', 'w_du', 'w_p', 'p_des', 'd', 'v_threshold', 'v0',
                 'blocks', 'warm', 'itae_w')

    def __init__(self, model: NominalModel, tables: ValveTables, h: float, *, y: float,
                 v: float, pa: float, pb: float, yd: Sequence[float], vd: Sequence[float],
                 y_ref: float, v_ref: float, w_v: float, w_du: float, w_p: float, d: float,
                 v_threshold: float, prev_mode: int = 1, ca: int = 0, cb: int = 0,
                 blocks: Sequence[int] | None = None, warm: Sequence[int] | None = None):
        """State (SI), refs yd/vd at steps 1..N, previous mode 1..8, warm plan per block."""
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
        self.itae_w = self.h * np.arange(1, n + 1)

    @property
    def n_steps(self) -> int:
        """The prediction horizon N_p [steps]."""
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
        """The mode to apply now."""
        return self.sequence[0]


class Solver(Protocol):
    """Anything with `solve(problem) -> Solution`."""

    name: str

    def solve(self, problem: Problem) -> Solution:
        """Return the best mode sequence found for `problem`."""


def _step_block(p: Problem, state, modes, i0: int, length: int):
    """Advance nodes `state` through prediction steps i0..i0+length-1 in mode index `modes`.

    `state` = (y, v, a, pa, pb, ca, cb) broadcastable against `modes`; returns the new state
    and the stage cost of those steps (without switching).
    """
    y, v, a, pa, pb, ca, cb = state
    t = p.tables
    model = p.model
    dt = p.h / t.substeps
    w_v, w_p, p_des = p.w_v, p.w_p, p.p_des
    cost = 0.0
    for i in range(i0, i0 + length):
        fwa, vwa = t.fill_wa[ca, modes], t.vent_wa[ca, modes]
        fwb, vwb = t.fill_wb[cb, modes], t.vent_wb[cb, modes]
        for j in range(t.substeps):
            y, v, a, pa, pb = integrate(model, dt, y, v, a, pa, pb, fwa[..., j], vwa[..., j],
                                        fwb[..., j], vwb[..., j])
        if t.delays:
            ca, cb = t.trans_a[ca, modes], t.trans_b[cb, modes]
        stage = p.itae_w[i] * np.abs(y - p.yd[i]) + w_v * np.square(v - p.vd[i])
        if w_p:
            stage = stage + w_p * (np.square(pa - p_des) + np.square(pb - p_des))
        cost = cost + stage
    return (y, v, a, pa, pb, ca, cb), cost


def _v_end(p: Problem, y, v):
    return np.square(p.yd[-1] - y) + p.d * np.square(p.vd[-1] - v)


def _choose(p: Problem, cost: np.ndarray, v_end: np.ndarray, pa: np.ndarray,
            pb: np.ndarray) -> tuple[int, bool]:
    """Index of the best feasible candidate, else of the least V_N; and whether feasible.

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


_ALL = np.arange(N_MODES, dtype=np.intp)[None, :]


class BeamSolver:
    """Vectorised tree search with a kept warm start and node/time budgets (the default).

    width: nodes kept per level (the search is exact while 8^(level) <= width); node_budget:
    children evaluated at most per solve (plus one per kept node and remaining level when it
    runs out); time_budget [s]: wall time after which the remaining levels are completed by
    holding each kept node's last mode. The ranking score of a child is its partial cost plus
    the next step's position term, which its own state already fixes (Verlet), so with one
    internal step per period the score is a lower bound of every completion's cost.
    per_first_mode > 0 also keeps, at every level, the best that many children of each
    first-step mode (diversity for the decision applied now; off by default: on the benchmark
    it roughly doubles the time for a mixed gain).
    """

    name = 'beam'

    def __init__(self, width: int = 64, node_budget: int = 100_000,
                 time_budget: float = math.inf, per_first_mode: int = 0):
        if width < 1 or node_budget < 1 or not time_budget > 0.0:
            raise ValueError('width and node_budget must be >= 1 and time_budget > 0')
        self.width = int(width)
        self.node_budget = int(node_budget)
        self.time_budget = float(time_budget)
        self.per_first_mode = int(per_first_mode)
        self._kernels: dict[tuple[NominalModel, float], ChildKernel] = {}

    def _kernel(self, p: Problem) -> ChildKernel:
        key = (p.model, p.h)
        kern = self._kernels.get(key)
        if kern is None:
            kern = self._kernels[key] = ChildKernel(p.model, p.h)
        return kern

    def _expand(self, p: Problem, kern: ChildKernel, st: np.ndarray, ca, cb, i0: int,
                length: int):
        """Children (5, n, 8) of nodes `st` over one block, their stage cost and pair states."""
        t = p.tables
        if t.substeps == 1:
            fw = vw = None
            if t.delays:
                fw = np.array((t.fill_opt[0][ca, :, 0], t.fill_opt[1][cb, :, 0]))
                vw = np.array((t.vent_opt[0][ca, :, 0], t.vent_opt[1][cb, :, 0]))
            ch, p3 = kern.children(st, fw, vw)
            y1 = ch[0, :, 0]
            stage = (p.itae_w[i0] * np.abs(y1 - p.yd[i0]))[:, None] + \
                p.w_v * np.square(ch[1] - p.vd[i0])
            if p.w_p:
                pc = np.square(p3 - p.p_des)
                stage = stage + p.w_p * (pc[0].take(OPT_A, axis=1) + pc[1].take(OPT_B, axis=1))
            if t.delays:
                ca, cb = t.trans_a[ca], t.trans_b[cb]
            else:
                ca = cb = np.zeros_like(ch[0], dtype=np.intp)
            if length == 1:
                return ch, stage, ca, cb
            rest = (ch[0], ch[1], ch[2], ch[3], ch[4], ca, cb)
            new, more = _step_block(p, rest, _ALL, i0 + 1, length - 1)
        else:
            col = (slice(None), None)
            rest = (st[0][col], st[1][col], st[2][col], st[3][col], st[4][col], ca[col],
                    cb[col])
            new, stage = _step_block(p, rest, _ALL, i0, length)
            more = 0.0
        shape = (len(st[0]), N_MODES)
        ch = np.array([np.broadcast_to(x, shape) for x in new[:5]])
        return ch, stage + more, np.broadcast_to(new[5], shape), np.broadcast_to(new[6], shape)

    def _hold(self, p: Problem, st: np.ndarray, ca, cb, mode, i0: int, length: int):
        """Each node continues its last mode over one block: (5, n) states, cost, pair states."""
        state = (st[0], st[1], st[2], st[3], st[4], ca, cb)
        new, stage = _step_block(p, state, mode, i0, length)
        n = len(st[0])
        out = np.array([np.broadcast_to(x, (n,)) for x in new[:5]])
        return out, stage, np.broadcast_to(new[5], (n,)), np.broadcast_to(new[6], (n,))

    def solve(self, p: Problem) -> Solution:
        """Search the tree level by level; see the class and module docstrings."""
        t0 = time.perf_counter()
        kern = self._kernel(p)
        st = np.array([[p.y], [p.v], [p.a], [p.pa], [p.pb]])
        ca = np.array([p.ca], dtype=np.intp)
        cb = np.array([p.cb], dtype=np.intp)
        mode = np.array([p.prev_mode - 1], dtype=np.intp)
        root = mode
        cost = np.zeros(1)
        warm = None if p.warm is None else [m - 1 for m in p.warm]
        warm_pos = 0 if warm is not None else -1
        parents: list[np.ndarray] = []
        chosen: list[np.ndarray] = []
        nodes, pruned, budget_hit = 0, False, False
        starts, blocks = p.block_starts(), p.blocks
        last = len(blocks) - 1
        h, hh, width = p.h, 0.5 * p.h * p.h, self.width
        sw = p.w_du * SWITCHES
        for k in range(len(blocks)):
            n = len(cost)
            if budget_hit or nodes + n * N_MODES > self.node_budget or \
                    time.perf_counter() - t0 > self.time_budget:
                if not budget_hit and k:
                    keep = max(1, min(n, self.node_budget - nodes))
                    order = np.argsort(cost)[:keep]
                    st, ca, cb = st[:, order], ca[order], cb[order]
                    mode, cost = mode[order], cost[order]
                    parents[-1], chosen[-1] = parents[-1][order], chosen[-1][order]
                budget_hit = True
                warm_pos = -1
                st, stage, ca, cb = self._hold(p, st, ca, cb, mode, starts[k], blocks[k])
                nodes += len(cost)
                cost = cost + stage
                parents.append(np.arange(len(cost)))
                chosen.append(mode)
                if k == last:
                    best, ok = _choose(p, cost, _v_end(p, st[0], st[1]), st[3], st[4])
                    return self._solution(p, parents, chosen, best, best, cost[best], ok,
                                          nodes, False, st[0][best], st[1][best], True)
                continue
            ch, stage, ca8, cb8 = self._expand(p, kern, st, ca, cb, starts[k], blocks[k])
            nodes += n * N_MODES
            c = (cost[:, None] + sw.take(mode, axis=0) + stage).ravel()
            flat = ch.reshape(5, -1)
            if k == last:
                best, ok = _choose(p, c, _v_end(p, flat[0], flat[1]), flat[3], flat[4])
                return self._solution(p, parents, chosen, best // N_MODES, best % N_MODES,
                                      c[best], ok, nodes, not pruned, flat[0, best],
                                      flat[1, best], False)
            if len(c) > width:
                pruned = True
                i1 = starts[k + 1]
                y_next = flat[0] + h * flat[1] + hh * flat[2]
                score = c + p.itae_w[i1] * np.abs(y_next - p.yd[i1])
                sel = np.argpartition(score, width - 1)[:width]
                if self.per_first_mode and k:
                    sel = self._diverse(sel, score, root.take(np.arange(len(c)) // N_MODES))
                if warm_pos >= 0:
                    wc = warm_pos * N_MODES + warm[k]
                    hit = np.flatnonzero(sel == wc)
                    if hit.size:
                        warm_pos = int(hit[0])
                    else:
                        sel = np.append(sel, wc)
                        warm_pos = len(sel) - 1
            else:
                sel = np.arange(len(c))
                if warm_pos >= 0:
                    warm_pos = warm_pos * N_MODES + warm[k]
            root = sel % N_MODES if k == 0 else root.take(sel // N_MODES)
            st = flat.take(sel, axis=1)
            cost = c.take(sel)
            ca, cb = ca8.ravel().take(sel), cb8.ravel().take(sel)
            parents.append(sel // N_MODES)
            mode = sel % N_MODES
            chosen.append(mode)
        raise AssertionError('unreachable: the last level returns')

    def _diverse(self, sel: np.ndarray, score: np.ndarray, bucket: np.ndarray) -> np.ndarray:
        """Add the best `per_first_mode` children of every first-step mode to the selection.

        The first mode is the decision applied now; keeping each one alive until its
        consequences show later in the horizon protects it from myopic early pruning.
        """
        order = np.argsort(score, kind='stable')
        grouped = order[np.argsort(bucket.take(order), kind='stable')]
        counts = np.bincount(bucket, minlength=N_MODES)
        rank = np.arange(len(grouped)) - np.repeat(np.cumsum(counts) - counts, counts)
        return np.union1d(sel, grouped[rank < self.per_first_mode])

    @staticmethod
    def _solution(p: Problem, parents, chosen, idx: int, last_mode: int, cost, ok: bool,
                  nodes: int, exact: bool, y_end, v_end_v, budget_hit: bool) -> Solution:
        """Backtrack the plan of the chosen leaf (parent index idx, last mode) into a Solution.

        With a hold-completed last level, idx is the leaf's own index and last_mode is unused.
        """
        nb = len(p.blocks)
        seq = [0] * nb
        lvl = nb - 1
        if budget_hit:
            seq[lvl] = int(chosen[lvl][idx])
            idx = int(parents[lvl][idx])
        else:
            seq[lvl] = int(last_mode)
        for lvl in range(nb - 2, -1, -1):
            seq[lvl] = int(chosen[lvl][idx])
            idx = int(parents[lvl][idx])
        v_end = float(np.square(p.yd[-1] - y_end) + p.d * np.square(p.vd[-1] - v_end_v))
        return Solution(p.expand_blocks([m + 1 for m in seq]), float(cost), ok, nodes, exact,
                        v_end, budget_hit)


class NomadSolver:
    """NOMAD (PyNomadBBO) as in the thesis: one integer in [1, 8] per decision.

    The objective is J, (4.4.7) is a progressive-barrier constraint
    g = min(V_N - V_0, V_N - V_threshold) < 0; x0 is the warm start (else all M1). Among all
    points NOMAD evaluated, the rule of the module docstring picks the answer. `max_bb_eval`
    bounds the evaluations per solve; `seed` makes runs repeatable.
    """

    name = 'nomad'

    def __init__(self, max_bb_eval: int = 200, seed: int = 0):
        import PyNomad  # noqa: F401 - optional dependency: fail here, at construction
        self.max_bb_eval = int(max_bb_eval)
        self.seed = int(seed)

    def solve(self, p: Problem) -> Solution:
        """Run one NOMAD optimisation of problem `p`."""
        import PyNomad
        nb = len(p.blocks)
        seen: dict[tuple[int, ...], tuple[float, float, float, float]] = {}

        def blackbox(x) -> int:
            seq = tuple(min(N_MODES, max(1, int(round(x.get_coord(i))))) for i in range(nb))
            if seq not in seen:
                seen[seq] = tuple(float(r[0]) for r in evaluate(p, np.array([seq])))
            cost, v_end = seen[seq][:2]
            g = min(v_end - p.v0, v_end - p.v_threshold)
            x.setBBO(f'{cost!r} {g!r}'.encode())
            return 1

        x0 = [float(m) for m in (p.warm if p.warm is not None else (1,) * nb)]
        params = ['BB_OUTPUT_TYPE OBJ PB', 'BB_INPUT_TYPE * I', f'MAX_BB_EVAL {self.max_bb_eval}',
                  f'MAX_EVAL {4 * self.max_bb_eval}', 'DISPLAY_DEGREE 0', f'SEED {self.seed}']
        PyNomad.optimize(blackbox, x0, [1.0] * nb, [float(N_MODES)] * nb, params)
        keys = list(seen)
        cost, v_end, pa, pb = np.array([seen[s] for s in keys]).T
        best, ok = _choose(p, cost, v_end, pa, pb)
        return Solution(p.expand_blocks(keys[best]), float(cost[best]), ok, len(keys), False,
                        float(v_end[best]))
