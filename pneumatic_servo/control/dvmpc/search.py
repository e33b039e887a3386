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
The default DVMPC solver's compiled search (numba): beam, local search, branch and bound.

One call of `search` solves one problem in three phases that share one node budget:

1. beam search: each level expands every kept node into its 8 children and keeps the `width`
   best by score = partial cost + the next step's position term (fixed by the child's own state,
   Verlet), plus the best `per_first` children of every first-step mode (the decision applied
   now) and the warm start; the best leaf by the solvers' rule is the incumbent;
2. local search: steepest descent from the incumbent over one-block and suffix mode changes;
3. depth-first branch and bound from the root, children in increasing score, a subtree pruned
   when its score (a lower bound of every completion: all cost terms are non-negative, and with
   one internal step per period the next position term is exact) reaches the incumbent's cost.
   Completed within its budget, it proves the incumbent optimal (`exact`).

Nodes are prediction steps evaluated: a block child of length L counts L, a local-search move
the steps it re-evaluates; so the node budget bounds the work, hence the time, whatever the
blocking. When the budget (or the deadline) stops the beam, the remaining levels hold each kept
node's last mode (`budget_hit`); phases 2 and 3 run only on what is left of the budget, each on
at most `refine_budget` nodes.

Arrays: `par` the kernel parameters, `dts` each prediction step's internal step length [s]
(steps may differ in length), `grp` its (valve-table group, split) with split = 1 where the
fill flow's choked/unchoked switch is placed inside the step (`prediction.k_chamber`), (trans,
flow, opt) the valve tables (`ValveTables.kernel_tables`), `ref` rows (yd, vd, ITAE weight,
length weight) per step, `w` = (w_v, w_p, p_des), `sw` the switching cost w_du*SWITCHES; modes
are 0-based. Hot functions take arrays, never tuples of arrays, and index them in place (no
views per child): numba's reference counting of unpacked arrays costs more than the physics.
"""

from __future__ import annotations

import math
import time

import numba
import numpy as np

from pneumatic_servo.control.dvmpc.prediction import (
    advance,
    children_step,
    K_AA,
    K_AB,
    K_YMAX,
    K_YMIN,
    N_MODES,
)

#: nogil: a compiled call releases the interpreter lock, so that a solve in a worker thread
#: (`dvmpc.ahead`) leaves the loop's thread running. numba's IR-level inlining
#: (inline='always') is kept for the small helpers and the physics (prediction.py), not for
#: `_block`, `_expand` and `_rollout`, whose copies at every call site (and in the functions
#: they are inlined into) made the compilation cost 122 s of CPU against 59 s, for about 10 %
#: of solve time (docs/benchmarks.md).
_JIT = {'cache': True, 'error_model': 'numpy', 'nogil': True}

#: Relative tolerance within which two V_N count as equal when no candidate satisfies (4.4.7).
TIE_TOLERANCE = 1e-6


@numba.njit(cache=True)
def _now() -> float:
    """
    Return time.perf_counter() from compiled code.

    Without nogil: the object-mode block takes the interpreter lock itself, and nogil on a
    function holding one only makes numba warn (the callers keep theirs).
    """
    with numba.objmode(t='float64'):
        t = time.perf_counter()
    return t


@numba.njit(inline='always', **_JIT)
def _stage(wt, wl, yd, vd, w_v, w_p, p_des, y, v, pa, pb) -> float:
    """
    Stage cost of one prediction step (4.4.1), from scalars only (no array references).

    wt: the step's ITAE weight t_i * wl; wl: its length in control periods (the weight that
    keeps the sums the thesis' integrals when steps differ; 1 for the thesis' uniform steps).
    """
    return wt * abs(y - yd) + wl * (w_v * (v - vd) ** 2) + \
        wl * (w_p * ((pa - p_des) ** 2 + (pb - p_des) ** 2))


@numba.njit(**_JIT)
def _block(par, dts, grp, ns, trans, flow, opt, ref, w, s, si, ca, cb, m, i0, length):
    """
    Advance state s[si] = (y, v, a, pa, pb) over prediction steps i0.. in mode m, in place.

    Returns the new chamber pair states and the stage cost of those steps.
    """
    w_v, w_p, p_des = w
    y, v, a, pa, pb = s[si, 0], s[si, 1], s[si, 2], s[si, 3], s[si, 4]
    oam, obm = opt[0, m], opt[1, m]
    stage = 0.0
    for i in range(i0, i0 + length):
        dt, g, split = dts[i], grp[i, 0], grp[i, 1] != 0
        for j in range(ns):
            y, v, a, pa, pb = advance(par, dt, y, v, a, pa, pb, flow[g, 0, 0, ca, oam, j],
                                      flow[g, 0, 1, ca, oam, j], flow[g, 1, 0, cb, obm, j],
                                      flow[g, 1, 1, cb, obm, j], split)
        ca, cb = trans[g, 0, ca, oam], trans[g, 1, cb, obm]
        stage += _stage(ref[2, i], ref[3, i], ref[0, i], ref[1, i], w_v, w_p, p_des, y, v, pa,
                        pb)
    s[si, 0], s[si, 1], s[si, 2], s[si, 3], s[si, 4] = y, v, a, pa, pb
    return ca, cb, stage


@numba.njit(**_JIT)
def _expand(par, dts, grp, ns, trans, flow, opt, ref, w, s, si, ca, cb, i0, length, out, outc, ob,
            stage):
    """Expand node s[si] over one block: children into rows ob.. of out / outc, stage cost."""
    w_v, w_p, p_des = w
    if ns == 1:
        g = grp[i0, 0]
        children_step(par, dts[i0], s[si, 0], s[si, 1], s[si, 2], s[si, 3], s[si, 4], flow, g,
                      grp[i0, 1] != 0, ca, cb, 0, opt, out, ob)
        for m in range(N_MODES):
            r = ob + m
            c_a, c_b = trans[g, 0, ca, opt[0, m]], trans[g, 1, cb, opt[1, m]]
            stage[m] = _stage(ref[2, i0], ref[3, i0], ref[0, i0], ref[1, i0], w_v, w_p, p_des,
                              out[r, 0], out[r, 1], out[r, 3], out[r, 4])
            if length > 1:
                c_a, c_b, more = _block(par, dts, grp, ns, trans, flow, opt, ref, w, out, r, c_a,
                                        c_b, m, i0 + 1, length - 1)
                stage[m] += more
            outc[r, 0], outc[r, 1] = c_a, c_b
    else:
        for m in range(N_MODES):
            r = ob + m
            for q in range(5):
                out[r, q] = s[si, q]
            c_a, c_b, stage[m] = _block(par, dts, grp, ns, trans, flow, opt, ref, w, out, r, ca,
                                        cb, m, i0, length)
            outc[r, 0], outc[r, 1] = c_a, c_b


@numba.njit(inline='always', **_JIT)
def _score(par, dts, ns, ref, cost, y, v, a, i_next) -> float:
    """Partial cost plus the exact position term of step i_next (one internal step only)."""
    if i_next < 0 or ns != 1:
        return cost
    dt = dts[i_next]
    y = min(max(y + v * dt + (0.5 * dt * dt) * a, par[K_YMIN]), par[K_YMAX])
    return cost + ref[2, i_next] * abs(y - ref[0, i_next])


@numba.njit(inline='always', **_JIT)
def _rank(par, ref, cost, y, v, i_next, decel) -> float:
    """
    Beam rank of a child: partial cost plus the ITAE of its estimated rest for the steps left.

    The rest is where the piston would stop if braked at `decel` [m/s^2] from now, y + v|v|/
    (2 decel); every remaining step is charged its ITAE weight times the distance from there to
    its reference. Unlike the partial cost, it sees a plan's payoff before it comes: a child
    that has not moved yet pays the error it keeps, one running past the reference the overshoot
    it cannot avoid. A ranking only (never a bound): the plans kept are still costed exactly.
    """
    if i_next < 0:
        return cost
    y_rest = min(max(y + v * abs(v) / (2.0 * decel), par[K_YMIN]), par[K_YMAX])
    for i in range(i_next, ref.shape[1]):
        cost += ref[2, i] * abs(y_rest - ref[0, i])
    return cost


@numba.njit(inline='always', **_JIT)
def _better(ok, cost, vn, tw, b_ok, b_cost, b_vn, b_tw, vth) -> bool:
    """Apply the solvers' rule, pairwise: feasible first, then J; else V_N, ties to the force."""
    if ok != b_ok:
        return ok
    if ok:
        return cost < b_cost
    tie = TIE_TOLERANCE * max(min(vn, b_vn), vth)
    if vn < b_vn - tie:
        return True
    return vn <= b_vn + tie and tw > b_tw


@numba.njit(inline='always', **_JIT)
def _leaf(par, ref, s, i, v0, vth, d, sign):
    """(feasible, V_N, towards-force) of the leaf state s[i]."""
    n = ref.shape[1] - 1
    vn = (ref[0, n] - s[i, 0]) ** 2 + d * (ref[1, n] - s[i, 1]) ** 2
    return vn < v0 or vn < vth, vn, sign * (par[K_AA] * s[i, 3] - par[K_AB] * s[i, 4])


@numba.njit(inline='always', **_JIT)
def _worse(score, i, j) -> bool:
    """Child i ranks after child j: a higher score, or an equal one and a later index."""
    return score[i] > score[j] or (score[i] == score[j] and i > j)


@numba.njit(**_JIT)
def _mark_best(score, n, width, heap, keep):
    """
    Set keep[j] for the `width` lowest scores among score[:n], ties to the lower index.

    A bounded max-heap of indices (worst on top) in one pass: once it is full, a child enters
    only if it scores strictly below the worst kept one, which most children do not.
    """
    size = 0
    for j in range(n):
        if size < width:
            pos = size
            heap[pos] = j
            size += 1
            while pos > 0:
                up = (pos - 1) >> 1
                if not _worse(score, heap[pos], heap[up]):
                    break
                heap[pos], heap[up] = heap[up], heap[pos]
                pos = up
        elif score[j] < score[heap[0]]:
            heap[0] = j
            pos = 0
            while True:
                c = 2 * pos + 1
                if c >= width:
                    break
                if c + 1 < width and _worse(score, heap[c + 1], heap[c]):
                    c += 1
                if not _worse(score, heap[c], heap[pos]):
                    break
                heap[pos], heap[c] = heap[c], heap[pos]
                pos = c
    for r in range(size):
        keep[heap[r]] = True


@numba.njit(**_JIT)
def _beam(par, dts, grp, ns, trans, flow, opt, ref, w, sw, root, ca0, cb0, prev0, blocks, starts,
          v0, vth, d, sign, width, per_first, node_budget, warm, deadline, seq, decel):
    """
    Phase 1; writes the chosen block modes into seq.

    Returns (nodes, feasible, cost, V_N, towards, pruned, budget_hit).
    """
    nb = len(blocks)
    keep_max = width + N_MODES * per_first + 1
    st = np.empty((keep_max, 5))
    cc = np.empty((keep_max, 2), dtype=np.int64)
    cost = np.empty(keep_max)
    mode = np.empty(keep_max, dtype=np.int64)
    first = np.empty(keep_max, dtype=np.int64)
    first_new = np.empty(keep_max, dtype=np.int64)
    n_ch = keep_max * N_MODES
    ch = np.empty((n_ch, 5))
    chc = np.empty((n_ch, 2), dtype=np.int64)
    chcost = np.empty(n_ch)
    score = np.empty(n_ch)
    rank = np.empty(n_ch)
    keep = np.zeros(n_ch, dtype=np.bool_)
    heap = np.empty(width, dtype=np.int64)
    parent = np.zeros((nb, keep_max), dtype=np.int64)
    chosen = np.zeros((nb, keep_max), dtype=np.int64)
    stage = np.empty(N_MODES)
    best_k = np.empty((N_MODES, max(per_first, 1)), dtype=np.int64)
    n_best = np.empty(N_MODES, dtype=np.int64)
    st[0, :] = root
    cc[0, 0], cc[0, 1] = ca0, cb0
    cost[0], mode[0], first[0] = 0.0, prev0, 0
    n, nodes, pruned, warm_at = 1, 0, False, 0 if warm[0] >= 0 else -1
    timed, ranked = deadline < math.inf, decel > 0.0
    for k in range(nb):
        i0, length = starts[k], blocks[k]
        if nodes + n * N_MODES * length > node_budget or (timed and _now() > deadline):
            if k > 0:
                rest = ref.shape[1] - i0                       # steps left per node
                n_keep = max(1, min(n, (node_budget - nodes) // rest))
                if n_keep < n:                                 # the best by partial cost
                    order = np.argsort(cost[:n], kind='mergesort')[:n_keep]
                    st[:n_keep] = st[order].copy()
                    cc[:n_keep] = cc[order].copy()
                    mode[:n_keep] = mode[order].copy()
                    cost[:n_keep] = cost[order].copy()
                    sel = parent[k - 1, order].copy()
                    parent[k - 1, :n_keep] = sel
                    sel = chosen[k - 1, order].copy()
                    chosen[k - 1, :n_keep] = sel
                    n = n_keep
            for kk in range(k, nb):
                for i in range(n):
                    c_a, c_b, more = _block(par, dts, grp, ns, trans, flow, opt, ref, w, st, i,
                                            cc[i, 0], cc[i, 1], mode[i], starts[kk], blocks[kk])
                    cc[i, 0], cc[i, 1] = c_a, c_b
                    cost[i] += more
                    parent[kk, i], chosen[kk, i] = i, mode[i]
                nodes += n * blocks[kk]
            bi, b_ok, b_cost, b_vn, b_tw = 0, False, math.inf, math.inf, -math.inf
            for i in range(n):
                ok, vn, tw = _leaf(par, ref, st, i, v0, vth, d, sign)
                if i == 0 or _better(ok, cost[i], vn, tw, b_ok, b_cost, b_vn, b_tw, vth):
                    bi, b_ok, b_cost, b_vn, b_tw = i, ok, cost[i], vn, tw
            for kk in range(nb - 1, -1, -1):
                seq[kk] = chosen[kk, bi]
                bi = parent[kk, bi]
            return nodes, b_ok, b_cost, b_vn, b_tw, True, True
        i_next = starts[k + 1] if k + 1 < nb else -1
        for i in range(n):
            base = i * N_MODES
            _expand(par, dts, grp, ns, trans, flow, opt, ref, w, st, i, cc[i, 0], cc[i, 1], i0,
                    length, ch, chc, base, stage)
            for m in range(N_MODES):
                c = cost[i] + sw[mode[i], m] + stage[m]
                chcost[base + m] = c
                score[base + m] = _score(par, dts, ns, ref, c, ch[base + m, 0], ch[base + m, 1],
                                         ch[base + m, 2], i_next)
                if ranked:                                  # else the rank is the score
                    rank[base + m] = _rank(par, ref, c, ch[base + m, 0], ch[base + m, 1], i_next,
                                           decel)
        nodes += n * N_MODES * length
        n_all = n * N_MODES
        if k == nb - 1:
            bi, b_ok, b_cost, b_vn, b_tw = 0, False, math.inf, math.inf, -math.inf
            for j in range(n_all):                              # feasible: least J
                ok, vn, tw = _leaf(par, ref, ch, j, v0, vth, d, sign)
                if ok and chcost[j] < b_cost:
                    bi, b_ok, b_cost, b_vn, b_tw = j, True, chcost[j], vn, tw
            if not b_ok:                                        # else least V_N, ties: force
                v_min = math.inf
                for j in range(n_all):
                    v_min = min(v_min, _leaf(par, ref, ch, j, v0, vth, d, sign)[1])
                tol = v_min + TIE_TOLERANCE * max(v_min, vth)
                for j in range(n_all):
                    ok, vn, tw = _leaf(par, ref, ch, j, v0, vth, d, sign)
                    if vn <= tol and tw > b_tw:
                        bi, b_cost, b_vn, b_tw = j, chcost[j], vn, tw
            seq[nb - 1] = bi % N_MODES
            bi //= N_MODES
            for kk in range(nb - 2, -1, -1):
                seq[kk] = chosen[kk, bi]
                bi = parent[kk, bi]
            return nodes, b_ok, b_cost, b_vn, b_tw, pruned, False
        warm_child = warm_at * N_MODES + warm[k] if warm_at >= 0 else -1
        if n_all <= width:
            keep[:n_all] = True
        else:
            pruned = True
            _mark_best(rank if ranked else score, n_all, width, heap, keep)
            if per_first > 0 and k > 0:
                n_best[:] = 0
                for j in range(n_all):
                    b = first[j // N_MODES]
                    r = n_best[b]
                    while r > 0 and score[best_k[b, r - 1]] > score[j]:
                        if r < per_first:
                            best_k[b, r] = best_k[b, r - 1]
                        r -= 1
                    if r < per_first:
                        best_k[b, r] = j
                        n_best[b] = min(n_best[b] + 1, per_first)
                for b in range(N_MODES):
                    for r in range(n_best[b]):
                        keep[best_k[b, r]] = True
            if warm_child >= 0:
                keep[warm_child] = True
        n_new = 0
        new_warm = -1
        for j in range(n_all):
            if not keep[j]:
                continue
            keep[j] = False
            p, m = j // N_MODES, j % N_MODES
            parent[k, n_new], chosen[k, n_new] = p, m
            if j == warm_child:
                new_warm = n_new
            for q in range(5):
                ch[n_new, q] = ch[j, q]
            chc[n_new, 0], chc[n_new, 1] = chc[j, 0], chc[j, 1]
            chcost[n_new] = chcost[j]
            first_new[n_new] = first[p] if k > 0 else m
            n_new += 1
        st[:n_new] = ch[:n_new]
        cc[:n_new] = chc[:n_new]
        cost[:n_new] = chcost[:n_new]
        mode[:n_new] = chosen[k, :n_new]
        first[:n_new] = first_new[:n_new]
        n, warm_at = n_new, new_warm
    return nodes, False, math.inf, math.inf, -math.inf, pruned, False


@numba.njit(**_JIT)
def _rollout(par, dts, grp, ns, trans, flow, opt, ref, w, sw, seq, k0, pre_s, pre_c, pre_j, prev0,
             blocks, starts,
             out_s, out_c, out_j):
    """Re-evaluate blocks k0.. of seq from the prefix state before block k0 into out_*."""
    nb = len(blocks)
    out_s[k0] = pre_s[k0]
    out_c[k0] = pre_c[k0]
    out_j[k0] = pre_j[k0]
    for k in range(k0, nb):
        prev = seq[k - 1] if k > 0 else prev0
        for q in range(5):
            out_s[k + 1, q] = out_s[k, q]
        c_a, c_b, stage = _block(par, dts, grp, ns, trans, flow, opt, ref, w, out_s, k + 1,
                                 out_c[k, 0], out_c[k, 1], seq[k], starts[k], blocks[k])
        out_c[k + 1, 0], out_c[k + 1, 1] = c_a, c_b
        out_j[k + 1] = out_j[k] + sw[prev, seq[k]] + stage


@numba.njit(**_JIT)
def _local(par, dts, grp, ns, trans, flow, opt, ref, w, sw, root, ca0, cb0, prev0, blocks, starts,
           v0, vth, d, sign, seq, budget, deadline):
    """
    Phase 2: steepest descent over block and suffix changes of seq (in place).

    A move sets block k to mode m, or every block from k on to m (a suffix: "brake from
    here", which one-block changes reach only through worse plans). Each pass tries every
    move, the later blocks first, and applies the best one if it improves the plan: a first
    improving move taken early in the horizon can lead the greedy walk away from the plan a
    late change would have found. Returns (nodes, feasible, cost, V_N, towards) of the seq.
    """
    nb, n_steps = len(blocks), ref.shape[1]
    pre_s = np.empty((nb + 1, 5))
    pre_c = np.empty((nb + 1, 2), dtype=np.int64)
    pre_j = np.empty(nb + 1)
    tmp_s, tmp_c, tmp_j = pre_s.copy(), pre_c.copy(), pre_j.copy()
    saved = seq.copy()
    pre_s[0], pre_c[0, 0], pre_c[0, 1], pre_j[0] = root, ca0, cb0, 0.0
    _rollout(par, dts, grp, ns, trans, flow, opt, ref, w, sw, seq, 0, pre_s, pre_c, pre_j, prev0,
             blocks, starts, pre_s, pre_c, pre_j)
    nodes = n_steps
    b_ok, b_vn, b_tw = _leaf(par, ref, pre_s, nb, v0, vth, d, sign)
    b_cost = pre_j[nb]
    timed = deadline < math.inf
    improved = True
    while improved:
        improved = False
        mk, mm, m_last = -1, -1, -1
        m_ok, m_cost, m_vn, m_tw = b_ok, b_cost, b_vn, b_tw
        for k in range(nb - 1, -1, -1):
            steps = n_steps - starts[k]
            if nodes + steps > budget or (timed and _now() > deadline):
                break
            for last in (nb, k + 1):                            # the suffix, then block k
                if last == nb and k == nb - 1:
                    continue
                for m in range(N_MODES):
                    if nodes + steps > budget:
                        break
                    same = True
                    for kk in range(k, last):                   # loops, not slices: views
                        same = same and seq[kk] == m            # cost reference counting
                        saved[kk] = seq[kk]
                        seq[kk] = m
                    if not same:
                        _rollout(par, dts, grp, ns, trans, flow, opt, ref, w, sw, seq, k, pre_s,
                                 pre_c, pre_j, prev0, blocks, starts, tmp_s, tmp_c, tmp_j)
                    for kk in range(k, last):
                        seq[kk] = saved[kk]
                    if same:
                        continue
                    nodes += steps
                    ok, vn, tw = _leaf(par, ref, tmp_s, nb, v0, vth, d, sign)
                    if _better(ok, tmp_j[nb], vn, tw, m_ok, m_cost, m_vn, m_tw, vth):
                        m_ok, m_cost, m_vn, m_tw = ok, tmp_j[nb], vn, tw
                        mk, mm, m_last = k, m, last
        if mk >= 0:                                             # apply the best move
            for kk in range(mk, m_last):
                seq[kk] = mm
            b_ok, b_cost, b_vn, b_tw = m_ok, m_cost, m_vn, m_tw
            steps = n_steps - starts[mk]
            if nodes + steps > budget:
                break
            _rollout(par, dts, grp, ns, trans, flow, opt, ref, w, sw, seq, mk, pre_s, pre_c, pre_j,
                     prev0, blocks, starts, pre_s, pre_c, pre_j)
            nodes += steps
            improved = True
    return nodes, b_ok, b_cost, b_vn, b_tw


@numba.njit(**_JIT)
def _branch_and_bound(par, dts, grp, ns, trans, flow, opt, ref, w, sw, root, ca0, cb0, prev0,
                      blocks, starts, v0, vth, d, sign, seq, inc, budget, deadline):
    """
    Phase 3: depth-first branch and bound; improves seq/inc = (ok, J, V_N, towards).

    Returns (nodes, completed, ok, cost, V_N, towards).
    """
    nb = len(blocks)
    b_ok, b_cost, b_vn, b_tw = inc
    s = np.empty((nb + 1, 5))
    c = np.empty((nb + 1, 2), dtype=np.int64)
    j = np.empty(nb + 1)
    pm = np.empty(nb + 1, dtype=np.int64)
    ch = np.empty((nb * N_MODES, 5))                           # children of depth k: rows 8k..
    chc = np.empty((nb * N_MODES, 2), dtype=np.int64)
    chj = np.empty((nb, N_MODES))
    sc = np.empty((nb, N_MODES))
    order = np.empty((nb, N_MODES), dtype=np.int64)
    ptr = np.zeros(nb + 1, dtype=np.int64)
    path = np.empty(nb, dtype=np.int64)
    stage = np.empty(N_MODES)
    s[0], c[0, 0], c[0, 1], j[0], pm[0] = root, ca0, cb0, 0.0, prev0
    nodes, depth, timed, expansions = 0, 0, deadline < math.inf, 0
    expand = True
    while depth >= 0:
        if expand:
            expand = False
            expansions += 1
            if nodes + N_MODES * blocks[depth] > budget or (timed and (expansions & 127) == 0
                                                            and _now() > deadline):
                return nodes, False, b_ok, b_cost, b_vn, b_tw
            base = depth * N_MODES
            _expand(par, dts, grp, ns, trans, flow, opt, ref, w, s, depth, c[depth, 0],
                    c[depth, 1], starts[depth], blocks[depth], ch, chc, base, stage)
            nodes += N_MODES * blocks[depth]
            i_next = starts[depth + 1] if depth + 1 < nb else -1
            for m in range(N_MODES):
                chj[depth, m] = j[depth] + sw[pm[depth], m] + stage[m]
                sc[depth, m] = _score(par, dts, ns, ref, chj[depth, m], ch[base + m, 0],
                                      ch[base + m, 1], ch[base + m, 2], i_next)
                r = m                                           # insertion sort by score
                while r > 0 and sc[depth, order[depth, r - 1]] > sc[depth, m]:
                    order[depth, r] = order[depth, r - 1]
                    r -= 1
                order[depth, r] = m
            ptr[depth] = 0
        if ptr[depth] == N_MODES:
            depth -= 1
            continue
        m = order[depth, ptr[depth]]
        ptr[depth] += 1
        if b_ok and sc[depth, m] >= b_cost:                     # the rest score higher still
            ptr[depth] = N_MODES
            continue
        path[depth] = m
        if depth == nb - 1:
            ok, vn, tw = _leaf(par, ref, ch, depth * N_MODES + m, v0, vth, d, sign)
            if _better(ok, chj[depth, m], vn, tw, b_ok, b_cost, b_vn, b_tw, vth):
                b_ok, b_cost, b_vn, b_tw = ok, chj[depth, m], vn, tw
                seq[:] = path
            continue
        r = depth * N_MODES + m
        for q in range(5):
            s[depth + 1, q] = ch[r, q]
        c[depth + 1, 0], c[depth + 1, 1] = chc[r, 0], chc[r, 1]
        j[depth + 1], pm[depth + 1] = chj[depth, m], m
        depth += 1
        expand = True
    return nodes, True, b_ok, b_cost, b_vn, b_tw


@numba.njit(**_JIT)
def search(par, dts, grp, ns, trans, flow, opt, ref, w, sw, root, ca0, cb0, prev0, blocks, starts,
           v0, vth, d, sign, width, per_first, node_budget, refine_budget, polish, warm, deadline,
           seq, decel):
    """
    Solve one problem (module docstring); writes the block modes into seq.

    Returns (nodes, feasible, cost, V_N, exact, budget_hit).
    """
    nodes, ok, cost, vn, tw, pruned, hit = _beam(
        par, dts, grp, ns, trans, flow, opt, ref, w, sw, root, ca0, cb0, prev0, blocks, starts, v0,
        vth, d, sign, width, per_first, node_budget, warm, deadline, seq, decel)
    if not pruned or hit:
        return nodes, ok, cost, vn, not pruned, hit
    if polish:
        more, ok, cost, vn, tw = _local(par, dts, grp, ns, trans, flow, opt, ref, w, sw, root, ca0,
                                        cb0, prev0, blocks, starts, v0, vth, d, sign, seq,
                                        min(refine_budget, node_budget - nodes), deadline)
        nodes += more
    more, done, ok, cost, vn, tw = _branch_and_bound(
        par, dts, grp, ns, trans, flow, opt, ref, w, sw, root, ca0, cb0, prev0, blocks, starts, v0,
        vth, d, sign, seq, (ok, cost, vn, tw), min(refine_budget, node_budget - nodes), deadline)
    return nodes + more, ok, cost, vn, done, False
