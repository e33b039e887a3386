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

"""DVMPC: cost by hand, compiled kernel vs numpy, solvers vs brute force, budget, config."""

import importlib.util
import itertools
import math
import os
import signal

import numpy as np
import pytest

from pneumatic_servo.control.dvmpc.controller import Dvmpc, load_settings
from pneumatic_servo.control.dvmpc.prediction import (
    advance,
    children_step,
    initial_accel,
    integrate,
    NominalModel,
    OPT_A,
    OPT_B,
    ValveTables,
)
from pneumatic_servo.control.dvmpc.search import _mark_best, _rank
from pneumatic_servo.control.dvmpc.solvers import (
    evaluate,
    ExhaustiveSolver,
    NomadCrashed,
    NomadSolver,
    Problem,
    SearchSolver,
)
from pneumatic_servo.errors import ConfigError
from pneumatic_servo.model.params import load_cylinder
from pneumatic_servo.model.valves import valve_state_step
from pneumatic_servo.signals import Reference, Sample

HFC = load_cylinder('hfc')
MODEL = NominalModel.from_cylinder(HFC, 2.14)
H = 0.005


def _problem(rng, n, delays=False, blocks=None, warm=None, w=(2e-6, 5.63e-5, 3e-17),
             substeps=1):
    tables = ValveTables(MODEL, 5, substeps, delays)
    y = rng.uniform(0.15, 0.5)
    v = rng.uniform(-0.3, 0.3) if rng.random() < 0.6 else 0.0
    pa, pb = rng.uniform(1.2e5, 5.5e5, size=2)
    yr = y + rng.choice([0.0003, 0.002, -0.01, 0.05, -0.1])
    return Problem(MODEL, tables, H, y=y, v=v, pa=pa, pb=pb, yd=[yr] * n, vd=[0.0] * n,
                   y_ref=yr, v_ref=0.0, w_v=w[0], w_du=w[1], w_p=w[2], d=1e-3,
                   v_threshold=2.5e-7, prev_mode=int(rng.integers(1, 9)), blocks=blocks,
                   warm=warm)


def _brute_force(p):
    """Evaluate every sequence one at a time (itertools) and apply the documented rule."""
    rows = [evaluate(p, np.array([seq])) + (seq,)
            for seq in itertools.product(range(1, 9), repeat=len(p.blocks))]
    feasible = [r for r in rows if r[1][0] < p.v0 or r[1][0] < p.v_threshold]
    if feasible:
        best = min(feasible, key=lambda r: r[0][0])
        return float(best[0][0]), True
    v_min = min(r[1][0] for r in rows)
    return v_min, False


def test_cost_by_hand_two_steps():
    """At rest at P0, fill A for one step (too little force to break away), then close."""
    tables = ValveTables(MODEL, 5, 1, False)
    y, yr, vd = 0.3, 0.31, 0.02
    w_v, w_du, w_p = 2e-6, 5.63e-5, 3e-17
    p0, ps = HFC.gas.p0, HFC.ps
    p = Problem(MODEL, tables, H, y=y, v=0.0, pa=p0, pb=p0, yd=[yr, yr], vd=[vd, vd],
                y_ref=yr, v_ref=vd, w_v=w_v, w_du=w_du, w_p=w_p, d=1e-3, v_threshold=2.5e-7,
                prev_mode=1)
    cost, v_end, pa_end, pb_end = evaluate(p, np.array([[2, 1]]))
    # Euler step of (4.2.3) at v = 0 with the choked fill c*Ps (P0 < 0.29*Ps):
    krt = HFC.gas.K * HFC.gas.R * HFC.gas.T
    area = HFC.geometry.area_a
    pa1 = p0 + H * krt * HFC.valves.a.c_choked_fill * ps / (area * y)
    assert (pa1 - p0) * area < HFC.friction.fs0_p     # stays stuck: y and v do not change
    pd = 0.5 * (p0 + ps)
    itae = 1 * H * abs(y - yr) + 2 * H * abs(y - yr)
    vc = w_v * 2 * vd ** 2
    pc = w_p * ((pa1 - pd) ** 2 + (p0 - pd) ** 2) * 2   # step 2 in M1 keeps pa1
    sc = w_du * (1 + 1)                                 # M1 -> M2 (V1 on), M2 -> M1 (V1 off)
    assert cost[0] == pytest.approx(itae + vc + pc + sc, rel=1e-12)
    assert pa_end[0] == pytest.approx(pa1, rel=1e-12)
    assert pb_end[0] == pytest.approx(p0, rel=1e-12)
    assert v_end[0] == pytest.approx((yr - y) ** 2 + 1e-3 * vd ** 2, rel=1e-12)


def test_compiled_kernel_matches_integrate():
    """The compiled advance and children_step against the numpy integrate, both delay modes."""
    rng = np.random.default_rng(3)
    n = 60
    y = rng.uniform(0.05, 0.6, n)
    v = rng.uniform(-0.5, 0.5, n) * (rng.random(n) < 0.6)
    pa, pb = rng.uniform(1.05e5, 5.95e5, (2, n))
    a = np.array([initial_accel(MODEL, *s) for s in zip(v, pa, pb, strict=True)])
    par = MODEL.kernel_params()
    out = np.empty((8, 5))
    moved = 0
    for delays, split in itertools.product((False, True), (False, True)):
        t = ValveTables(MODEL, 5, 1, delays)
        _, flow, opt = t.kernel_tables()
        ca = rng.integers(0, len(t.states_a), n)
        cb = rng.integers(0, len(t.states_b), n)
        modes = np.arange(8)[None, :]
        col = (slice(None), None)
        ref = integrate(MODEL, H, y[col], v[col], a[col], pa[col], pb[col],
                        t.fill_wa[0, ca[:, None], modes, 0], t.vent_wa[0, ca[:, None], modes, 0],
                        t.fill_wb[0, cb[:, None], modes, 0], t.vent_wb[0, cb[:, None], modes, 0],
                        split)
        want = np.stack([np.broadcast_to(x, (n, 8)) for x in ref], axis=-1)
        for i in range(n):
            children_step(par, H, y[i], v[i], a[i], pa[i], pb[i], flow, 0, split, ca[i], cb[i],
                          0, opt, out, 0)
            np.testing.assert_allclose(out, want[i], rtol=1e-9, atol=1e-9)
            for m in range(8):
                one = advance(par, H, y[i], v[i], a[i], pa[i], pb[i], t.fill_wa[0, ca[i], m, 0],
                              t.vent_wa[0, ca[i], m, 0], t.fill_wb[0, cb[i], m, 0],
                              t.vent_wb[0, cb[i], m, 0], split)
                np.testing.assert_allclose(one, want[i, m], rtol=1e-9, atol=1e-9)
            moved += np.count_nonzero(want[i, :, 1])
    assert moved > 200                                  # moving and stuck nodes both covered
    assert list(OPT_A) == [0, 1, 2, 0, 0, 1, 2, 2] and list(OPT_B) == [0, 0, 0, 2, 1, 2, 1, 2]


@pytest.mark.parametrize('delays', [False, True])
@pytest.mark.parametrize('substeps', [1, 5])
def test_compiled_sequence_cost_matches_numpy(delays, substeps):
    """The default solver's cost of its plan equals the numpy evaluation of that plan."""
    rng = np.random.default_rng(20 + substeps + delays)
    for _ in range(6):
        warm = tuple(int(m) for m in rng.integers(1, 9, size=10))
        p = _problem(rng, 10, delays=delays, warm=warm, substeps=substeps)
        for solver in (SearchSolver(width=16, node_budget=3000), SearchSolver(node_budget=1)):
            sol = solver.solve(p)
            cost, v_end, *_ = evaluate(p, np.array([sol.sequence]))
            assert sol.cost == pytest.approx(cost[0], rel=1e-9)
            assert sol.v_end == pytest.approx(v_end[0], rel=1e-9, abs=1e-15)


def test_valve_tables_follow_the_plant_valve_model():
    """With delays, a valve opened from closed flows in the samples the plant's valve flows."""
    t = ValveTables(MODEL, 5, 5, True)
    va = HFC.valves.a
    inc_o, inc_c = HFC.dt / va.tau_open, HFC.dt / va.tau_close
    s, open_samples = 0.0, []
    for _ in range(5):
        s = valve_state_step(s, True, inc_o, inc_c)
        open_samples.append(float(s == 1.0))
    fill_mode = 2 - 1                                   # M2: A fills
    np.testing.assert_array_equal(t.fill_wa[0, 0, fill_mode], open_samples)
    after = t.trans_a[0, 0, fill_mode]
    np.testing.assert_array_equal(t.fill_wa[0, after, fill_mode], np.ones(5))
    np.testing.assert_array_equal(t.fill_wa[0, after, 0], np.zeros(5))  # closing stops at once
    assert ValveTables(MODEL, 5, 1, True).fill_wa[0, 0, fill_mode, 0] == pytest.approx(2 / 5)


def test_the_valve_tables_remember_a_state_index_and_a_schedule_as_first_computed():
    """A memo must not change an answer: a warm table agrees with a fresh one everywhere."""
    warm, rng = ValveTables(MODEL, 1, 1, True), np.random.default_rng(3)
    keys = [(side, float(f), float(v)) for side in 'ab' for f, v in rng.random((40, 2))]
    keys += [(side, *st) for side, states in (('a', warm.states_a), ('b', warm.states_b))
             for st in states]
    first = [warm.state_index(*k) for k in keys]
    assert [warm.state_index(*k) for k in keys] == first          # from the memo
    fresh = ValveTables(MODEL, 1, 1, True)
    assert [fresh.state_index(*k) for k in reversed(keys)] == first[::-1]
    assert [warm.state_index('a', *st) for st in warm.states_a] == list(range(len(warm.states_a)))
    t = ValveTables(MODEL, 1, 1, True, multiples=(1, 6))
    group, itae = t.schedule((1, 1, 6, 6), 1e-3)
    assert t.schedule((1, 1, 6, 6), 1e-3)[0] is group                 # shared, not rebuilt
    np.testing.assert_array_equal(group, [[0, 0], [0, 0], [1, 1], [1, 1]])
    np.testing.assert_allclose(itae, [1e-3, 2e-3, 6 * 8e-3, 6 * 14e-3])   # l_i * t_i


@pytest.mark.parametrize('n', [1, 2, 3])
def test_exhaustive_equals_brute_force(n):
    rng = np.random.default_rng(10 + n)
    for _ in range(4):
        p = _problem(rng, n)
        sol = ExhaustiveSolver().solve(p)
        want, ok = _brute_force(p)
        assert sol.constraint_ok == ok and sol.exact
        assert (sol.cost if ok else sol.v_end) == pytest.approx(want, rel=1e-12)


@pytest.mark.parametrize('blocks', [None, (1, 2, 2)])
def test_default_solver_equals_exhaustive_on_small_instances(blocks):
    """
    Default settings: mostly proven optimal, else within 1 % of exhaustive (documented).

    Without blocking 8^4 leaves exceed the beam width, so the proof is the branch and bound's.
    """
    rng = np.random.default_rng(5 if blocks is None else 7)
    ex, default = ExhaustiveSolver(), SearchSolver()
    feasible = proven = 0
    for k in range(30):
        p = _problem(rng, 5, delays=bool(k % 2), blocks=blocks)
        ref = ex.solve(p)
        sol = default.solve(p)
        assert not sol.budget_hit and sol.constraint_ok == ref.constraint_ok
        if ref.constraint_ok:
            feasible += 1
            proven += sol.exact
            if sol.exact:
                assert sol.cost == pytest.approx(ref.cost, rel=1e-9)
            else:                   # the documented bound: within 1 % of the optimum
                assert ref.cost * (1 - 1e-12) <= sol.cost <= ref.cost * 1.01
        else:                       # no bound prunes without a feasible incumbent: the proof
            assert sol.v_end == pytest.approx(ref.v_end, rel=1e-6)   # would need all 8^B
        again, *_ = evaluate(p, np.array([sol.sequence]))
        assert again[0] == pytest.approx(sol.cost, rel=1e-9)
    print(f'proven optimal in {proven} of {feasible} feasible instances')
    assert feasible >= 10 and proven >= 0.5 * feasible


def test_beam_selection_keeps_the_lowest_scores_ties_to_the_lower_index():
    rng = np.random.default_rng(7)
    for trial in range(500):
        n = int(rng.integers(1, 800))
        width = int(rng.integers(1, n + 1))
        score = rng.random(n) if trial % 2 else rng.integers(0, 20, n).astype(float)  # ties
        keep = np.zeros(n, dtype=bool)
        _mark_best(score, n, width, np.empty(width, dtype=np.int64), keep)
        expected = np.zeros(n, dtype=bool)
        expected[np.lexsort((np.arange(n), score))[:width]] = True
        assert np.array_equal(keep, expected), (n, width)


def test_narrow_beam_is_flagged_inexact_and_never_better_than_optimal():
    rng = np.random.default_rng(15)
    ex = ExhaustiveSolver()
    for k in range(12):
        p = _problem(rng, 4, delays=bool(k % 2))
        ref = ex.solve(p)
        sol = SearchSolver(width=4, node_budget=200).solve(p)   # no room for the proof
        assert not sol.exact
        if ref.constraint_ok and sol.constraint_ok:
            assert sol.cost >= ref.cost * (1 - 1e-12)


def test_search_never_worse_than_its_warm_start():
    rng = np.random.default_rng(8)
    for _ in range(10):
        warm = tuple(int(m) for m in rng.integers(1, 9, size=15))
        p = _problem(rng, 15, warm=warm)
        sol = SearchSolver(width=8, node_budget=5000).solve(p)
        cost, v_end, *_ = evaluate(p, np.array([warm]))
        warm_ok = v_end[0] < p.v0 or v_end[0] < p.v_threshold
        if warm_ok:
            assert sol.constraint_ok and sol.cost <= cost[0] * (1 + 1e-12)


def test_search_is_deterministic():
    rng = np.random.default_rng(12)
    p = _problem(rng, 15, delays=True, warm=(3,) * 15)
    a = SearchSolver().solve(p)
    b = SearchSolver().solve(p)
    assert a == b


def test_constraint_holds_when_it_can():
    rng = np.random.default_rng(2)
    seen_ok = seen_fallback = 0
    for _ in range(20):
        p = _problem(rng, 3)
        sol = ExhaustiveSolver().solve(p)
        beam = SearchSolver(width=8).solve(p)
        for s in (sol, beam):
            cost, v_end, *_ = evaluate(p, np.array([s.sequence]))
            assert v_end[0] == pytest.approx(s.v_end, rel=1e-12)
        if sol.constraint_ok:
            seen_ok += 1
            assert sol.v_end < p.v0 or sol.v_end < p.v_threshold
            assert beam.constraint_ok
        else:
            seen_fallback += 1
            _, v_all, *_ = evaluate(p, np.array(list(itertools.product(range(1, 9), repeat=3))))
            assert sol.v_end == pytest.approx(v_all.min(), rel=1e-6)
    assert seen_ok and seen_fallback


def test_node_budget_returns_a_valid_flagged_plan():
    rng = np.random.default_rng(4)
    p = _problem(rng, 15)
    for budget in (1, 8, 100):
        sol = SearchSolver(width=64, node_budget=budget).solve(p)
        assert sol.budget_hit and not sol.exact
        assert len(sol.sequence) == 15 and all(1 <= m <= 8 for m in sol.sequence)
        assert sol.nodes <= budget + 15 * max(1, budget)
        cost, *_ = evaluate(p, np.array([sol.sequence]))
        assert cost[0] == pytest.approx(sol.cost, rel=1e-9)
    tiny = SearchSolver(node_budget=1).solve(p)
    assert set(tiny.sequence) == {p.prev_mode}        # nothing expanded: hold the applied mode
    timed = SearchSolver(width=64, time_budget=1e-9).solve(p)
    assert timed.budget_hit and len(timed.sequence) == 15
    full = SearchSolver(width=64, node_budget=20_000).solve(p)
    assert not full.budget_hit and full.nodes <= 20_000


def test_move_blocking_holds_the_mode_over_each_block():
    rng = np.random.default_rng(6)
    blocks = (1, 2, 3)
    p = _problem(rng, 6, blocks=blocks)
    sol = ExhaustiveSolver().solve(p)
    search = SearchSolver(width=8).solve(p)
    for s in (sol, search):
        seq = s.sequence
        assert seq[1] == seq[2] and seq[3] == seq[4] == seq[5]
    assert search.exact and search.cost == pytest.approx(sol.cost, rel=1e-9)


@pytest.mark.skipif(importlib.util.find_spec('PyNomad') is None, reason='PyNomadBBO missing')
def test_nomad_is_repeatable_and_not_better_than_exhaustive():
    rng = np.random.default_rng(9)
    p = _problem(rng, 3)
    a = NomadSolver(max_bb_eval=60, seed=1).solve(p)
    b = NomadSolver(max_bb_eval=60, seed=1).solve(p)
    assert a == b
    ref = ExhaustiveSolver().solve(p)
    if a.constraint_ok:
        assert ref.constraint_ok and a.cost >= ref.cost * (1 - 1e-12)


@pytest.mark.skipif(importlib.util.find_spec('PyNomad') is None, reason='PyNomadBBO missing')
def test_nomad_runs_lean_by_default_within_its_budget_and_splits_its_time():
    p = _problem(np.random.default_rng(4), 3)
    lean = NomadSolver(max_bb_eval=40, seed=1)
    assert lean.setup == 'lean'
    sol = lean.solve(p)
    assert 0 < sol.nodes <= 40
    assert 0.0 < lean.last_blackbox_time <= lean.last_time
    with pytest.raises(ValueError, match="setup = 'fast' is unknown; choose one of lean, "
                                         'default'):
        NomadSolver(setup='fast')


@pytest.mark.skipif(importlib.util.find_spec('PyNomad') is None, reason='PyNomadBBO missing')
def test_a_nomad_crash_is_reported_and_the_caller_survives(monkeypatch):
    solver = NomadSolver(max_bb_eval=20)
    if solver._fork is None:
        pytest.skip('no fork on this platform: NOMAD runs in-process')
    monkeypatch.setattr(solver, '_solve_here', lambda p: os.kill(os.getpid(), signal.SIGKILL))
    with pytest.raises(NomadCrashed, match='exit code -9'):
        solver.solve(_problem(np.random.default_rng(2), 3))
    monkeypatch.undo()
    assert solver.solve(_problem(np.random.default_rng(2), 3)).nodes > 0   # still usable


def test_settings_published_and_errors(tmp_path):
    s = load_settings('hfc', 5)
    assert (s.n_p, s.w_v, s.w_du, s.w_p, s.w_ps) == (15, 2e-6, 5.63e-5, 3e-17, 1.5e-16)
    s = load_settings('lfc', 20)
    assert (s.n_p, s.w_p, s.w_ps) == (6, 0.0, 1.5e-17)
    assert load_settings('lfc', 10).n_p == 10 and load_settings('hfc', 10).n_p == 10
    with pytest.raises(ConfigError, match='no entry for a 20 ms hold'):
        load_settings('hfc', 20)
    with pytest.raises(ConfigError, match='unknown key'):
        load_settings('hfc', 5, overrides={'gain': 1.0})
    bad = tmp_path / 'dvmpc.yaml'
    from pneumatic_servo.resources import config_path
    bad.write_text(config_path('dvmpc').read_text().replace(
        'd: {value: 1.0e-3', 'd: {value: -1.0'))
    with pytest.raises(ConfigError, match='common.d = -1.0'):
        load_settings('hfc', 5, path=str(bad))
    assert math.isfinite(load_settings('hfc', 5, overrides={'d': 2e-3}).d)


def test_overrides_take_cli_floats_for_integers_and_name_the_range():
    # overrides pass the file's own checks; the CLI's --gain gives floats: a whole one sets an int
    s = load_settings('hfc', 5, overrides={'node_budget': 8000.0, 'n_p': 10.0})
    assert (s.node_budget, s.n_p) == (8000, 10) and isinstance(s.node_budget, int)
    for key, value, message in (('node_budget', 0.0, r'node_budget = 0 .* \[1, '),
                                ('beam_width', 2.5, r'beam_width = 2.5 .* integer in \[1, '),
                                ('n_p', 0.0, r'n_p = 0 .* \[1, '),
                                ('d', -1.0, r'common\.d = -1.0 s\^2 .* \(0, 10\]'),
                                ('w_v', math.nan, r'w_v = nan s\^3/m .* \[0, 1\]'),
                                ('solver', 'fast', 'one of search, exhaustive, nomad')):
        with pytest.raises(ConfigError, match=message):
            load_settings('hfc', 5, overrides={key: value})


# --- prediction steps of their own length (fine_steps, coarse_step) ---------------------------

H1 = 1e-3


def test_steps_of_five_periods_predict_what_a_five_ms_hold_predicts():
    """At a 1 ms period, 5 ms steps give the 5 ms hold's states; the stage sums are 5 times."""
    rng = np.random.default_rng(11)
    for delays in (False, True):
        five = ValveTables(MODEL, 5, 1, delays)
        mixed = ValveTables(MODEL, 1, 1, delays, (1, 5))
        for _ in range(5):
            p5 = _problem(rng, 4, delays=delays, w=(2e-6, 0.0, 3e-17))
            # above the choke knee zeta*Ps, where only steps longer than the period differ
            p5.pa, p5.pb = rng.uniform(1.8e5, 5.5e5, size=2)
            p1 = Problem(MODEL, mixed, H1, y=p5.y, v=p5.v, pa=p5.pa, pb=p5.pb, yd=p5.yd,
                         vd=p5.vd, y_ref=p5.yd[0], v_ref=0.0, w_v=p5.w_v, w_du=0.0, w_p=p5.w_p,
                         d=1e-3, v_threshold=2.5e-7, prev_mode=p5.prev_mode, lengths=(5,) * 4)
            p5 = Problem(MODEL, five, H, y=p5.y, v=p5.v, pa=p5.pa, pb=p5.pb, yd=p5.yd, vd=p5.vd,
                         y_ref=p5.yd[0], v_ref=0.0, w_v=p5.w_v, w_du=0.0, w_p=p5.w_p, d=1e-3,
                         v_threshold=2.5e-7, prev_mode=p5.prev_mode)
            seqs = rng.integers(1, 9, size=(30, 4))
            c5, v5, pa5, pb5 = evaluate(p5, seqs)
            c1, v1, pa1, pb1 = evaluate(p1, seqs)
            np.testing.assert_allclose((v1, pa1, pb1), (v5, pa5, pb5), rtol=1e-12, atol=1e-15)
            # sum_i l_i t_i |e_i| at h = 1 ms is the 5 ms sum x 5: both are integral / h
            np.testing.assert_allclose(c1, 5.0 * c5, rtol=1e-9)
            sol = SearchSolver(node_budget=50_000, refine_budget=50_000).solve(p1)
            assert sol.cost == pytest.approx(evaluate(p1, np.array([sol.sequence]))[0][0],
                                             rel=1e-9)


def test_uniform_schedule_is_the_thesis_prediction():
    """All steps one period (lengths 1, tables with a coarse group too) change nothing."""
    rng = np.random.default_rng(12)
    for delays in (False, True):
        plain = ValveTables(MODEL, 5, 1, delays)
        extra = ValveTables(MODEL, 5, 1, delays, (1, 3))
        for _ in range(4):
            p = _problem(rng, 6, delays=delays, warm=(1, 2, 3, 4, 5, 6))
            q = Problem(MODEL, extra, H, y=p.y, v=p.v, pa=p.pa, pb=p.pb, yd=p.yd, vd=p.vd,
                        y_ref=p.yd[0], v_ref=0.0, w_v=p.w_v, w_du=p.w_du, w_p=p.w_p, d=p.d,
                        v_threshold=p.v_threshold, prev_mode=p.prev_mode, warm=p.warm,
                        lengths=(1,) * 6)
            p = Problem(MODEL, plain, H, y=p.y, v=p.v, pa=p.pa, pb=p.pb, yd=p.yd, vd=p.vd,
                        y_ref=p.yd[0], v_ref=0.0, w_v=p.w_v, w_du=p.w_du, w_p=p.w_p, d=p.d,
                        v_threshold=p.v_threshold, prev_mode=p.prev_mode, warm=p.warm)
            seqs = rng.integers(1, 9, size=(20, 6))
            for x, y in zip(evaluate(p, seqs), evaluate(q, seqs), strict=True):
                np.testing.assert_array_equal(x, y)
            a, b = SearchSolver().solve(p), SearchSolver().solve(q)
            assert (a.sequence, a.cost, a.nodes) == (b.sequence, b.cost, b.nodes)


@pytest.mark.parametrize('delays', [False, True])
def test_non_uniform_search_matches_numpy_and_exhaustive(delays):
    """Mixed 1 ms / 5 ms steps: the compiled cost is numpy's; unpruned it is the optimum."""
    rng = np.random.default_rng(13 + delays)
    tables = ValveTables(MODEL, 1, 1, delays, (1, 5))
    for _ in range(4):
        base = _problem(rng, 6, delays=delays)
        p = Problem(MODEL, tables, H1, y=base.y, v=base.v, pa=base.pa, pb=base.pb, yd=base.yd,
                    vd=base.vd, y_ref=base.yd[0], v_ref=0.0, w_v=2e-6, w_du=2.8e-4, w_p=3e-17,
                    d=1e-3, v_threshold=2.5e-7, prev_mode=base.prev_mode,
                    blocks=(1, 2, 1, 2), lengths=(1, 1, 1, 5, 5, 5))
        exact = ExhaustiveSolver().solve(p)
        sol = SearchSolver(width=8 ** 4, node_budget=10 ** 7).solve(p)
        assert sol.exact and sol.cost == pytest.approx(exact.cost, rel=1e-9)
        narrow = SearchSolver(width=4).solve(p)
        cost, *_ = evaluate(p, np.array([[narrow.sequence[i] for i in (0, 1, 3, 4)]]))
        assert narrow.cost == pytest.approx(cost[0], rel=1e-9)


def test_step_length_weighted_cost_by_hand():
    """Fill A for one 1 ms step, then hold closed for one 3 ms step: (4.4.1) weighted by length."""
    tables = ValveTables(MODEL, 1, 1, False, (1, 3))
    y, yr, vd = 0.3, 0.31, 0.02
    w_v, w_du, w_p = 2e-6, 2.8e-4, 3e-17
    p0, ps = HFC.gas.p0, HFC.ps
    p = Problem(MODEL, tables, H1, y=y, v=0.0, pa=p0, pb=p0, yd=[yr, yr], vd=[vd, vd],
                y_ref=yr, v_ref=vd, w_v=w_v, w_du=w_du, w_p=w_p, d=1e-3, v_threshold=2.5e-7,
                prev_mode=1, lengths=(1, 3))
    cost, v_end, pa_end, _ = evaluate(p, np.array([[2, 1]]))
    krt = HFC.gas.K * HFC.gas.R * HFC.gas.T
    area = HFC.geometry.area_a
    pa1 = p0 + H1 * krt * HFC.valves.a.c_choked_fill * ps / (area * y)
    assert (pa1 - p0) * area < HFC.friction.fs0_p     # stays stuck: y and v do not change
    pd = 0.5 * (p0 + ps)
    # step 1: l = 1, ends at t = 1 ms; step 2: l = 3, ends at t = 4 ms
    itae = 1 * 1e-3 * abs(y - yr) + 3 * 4e-3 * abs(y - yr)
    vc = w_v * (1 + 3) * vd ** 2
    pc = w_p * (1 + 3) * ((pa1 - pd) ** 2 + (p0 - pd) ** 2)
    sc = w_du * (1 + 1)                                 # switches are counted, not weighted
    assert cost[0] == pytest.approx(itae + vc + pc + sc, rel=1e-12)
    assert pa_end[0] == pytest.approx(pa1, rel=1e-12)
    assert v_end[0] == pytest.approx((yr - y) ** 2 + 1e-3 * vd ** 2, rel=1e-12)


def test_warm_start_is_the_plan_one_control_period_on():
    """With 1 ms then 5 ms steps, block k's warm mode is the old plan's mode 1 ms later."""
    from pneumatic_servo.control.dvmpc.controller import Dvmpc
    from pneumatic_servo.signals import Reference, Sample
    s = load_settings('hfc', 1, overrides={'n_p': 5, 'fine_steps': 2, 'coarse_step': 0.005,
                                           'blocks': (1, 1, 1, 1, 1)})
    c = Dvmpc(HFC, s, hold_steps=1)
    assert c.lengths == (1, 1, 5, 5, 5)
    sample = Sample(t=0.0, y=0.3, pa=2e5, pb=2e5, ps=HFC.ps)
    c._plan = (2, 3, 4, 5, 6)           # steps start at 0, 1, 2, 7, 12 ms
    # one period on, the steps start at 1, 2, 3, 8, 13 ms of the old plan: steps 1, 2, 2, 3, 4
    assert c.problem(sample, Reference(0.0, 0.31, 0.0, 0.0)).warm == (3, 4, 4, 5, 6)
    p = c.problem(sample, Reference(0.0, 0.31, 0.1, 0.0))
    np.testing.assert_allclose(p.vd, [0.1] * 5)
    np.testing.assert_allclose(p.yd, 0.31 + 0.1 * np.array([1, 2, 7, 12, 17]) * 1e-3)


@pytest.mark.parametrize('overrides, message', [
    ({'coarse_step': 0.0025}, r'coarse_step = 0\.0025 s must be a whole multiple of the 1 ms '
                              r'control period, in \[0\.001, 0\.02\] s'),
    ({'coarse_step': 0.03}, r'coarse_step = 0\.03 s is out of range \[0\.001, 0\.02\]'),
    ({'coarse_step': 0.0}, r'coarse_step = 0\.0 s is out of range \[0\.001, 0\.02\]'),
    ({'fine_steps': 21.0}, r'fine_steps = 21 must be an integer in \[0, 20\]'),
    ({'fine_steps': -1.0}, r'fine_steps = -1 must be an integer in \[0, 20\]'),
    ({'n_p': 60.0, 'coarse_step': 0.005}, r'horizon = .* = 0\.284 s is out of range '
                                          r'\(0, 0\.25\] s'),
])
def test_schedule_validation_errors(overrides, message):
    with pytest.raises(ConfigError, match=message) as err:
        load_settings('hfc', 1, overrides=overrides)
    assert '\n' not in str(err.value)


def test_schedule_at_a_hold_and_its_default():
    """Without a schedule every step is the hold; coarse steps are multiples of the hold."""
    s = load_settings('hfc', 5)
    assert (s.fine_steps, s.coarse_step) == (0, 0.005)
    s = load_settings('hfc', 5, overrides={'fine_steps': 3.0, 'coarse_step': 0.01})
    assert (s.fine_steps, s.coarse_step) == (3, 0.01)
    with pytest.raises(ConfigError, match=r'coarse_step = 0\.007 s must be a whole multiple of '
                                          r'the 5 ms control period'):
        load_settings('hfc', 5, overrides={'coarse_step': 0.007})
    s = load_settings('hfc', 1)
    assert (s.n_p, s.fine_steps, s.coarse_step) == (20, 4, 0.006)   # 4 x 1 ms + 16 x 6 ms


def test_long_step_places_the_choke_knee_inside_the_step():
    """A 5 ms fill from P0 at a 1 ms period: choked up to zeta*Ps, unchoked after (3.6.8)."""
    tables = ValveTables(MODEL, 1, 1, False, (1, 5))
    y, p0, ps = 0.3, HFC.gas.p0, HFC.ps
    va = HFC.valves.a
    pa = 1.6e5                                          # just below the knee 0.29 * 6 bar
    p = Problem(MODEL, tables, H1, y=y, v=0.0, pa=pa, pb=4e5, yd=[y], vd=[0.0], y_ref=y,
                v_ref=0.0, w_v=0.0, w_du=0.0, w_p=0.0, d=1e-3, v_threshold=2.5e-7,
                lengths=(5,))
    *_, pa_end, _ = evaluate(p, np.array([[2]]))        # M2: A fills, B closed
    gain = HFC.gas.K * HFC.gas.R * HFC.gas.T / (HFC.geometry.area_a * y)
    knee = va.zeta_choked * ps
    fast, slow = gain * va.c_choked_fill * ps, gain * va.c_fill * math.sqrt(ps - knee)
    assert pa + 5e-3 * fast > knee                      # plain Euler would cross it choked
    want = knee + (5e-3 - (knee - pa) / fast) * slow
    assert pa_end[0] == pytest.approx(want, rel=1e-12)
    assert p0 < pa < knee


def test_beam_rank_charges_the_rest_by_hand():
    """The beam's rank: partial cost + sum of ITAE weights x |rest - yd| over the steps left."""
    rank = getattr(_rank, 'py_func', _rank)             # its Python function (or no JIT)
    par = MODEL.kernel_params()
    yd = np.array([0.3005, 0.3005, 0.3005])
    itae_w = np.array([1e-3, 6e-3 * 10e-3, 6e-3 * 16e-3])
    ref = np.array((yd, np.zeros(3), itae_w, np.ones(3)))
    # moving at +0.2 m/s, braked at 20 m/s^2: rests 0.04/40 = 1 mm on, 0.5 mm past yd
    got = rank(par, ref, 0.01, 0.3, 0.2, 1, 20.0)
    assert got == pytest.approx(0.01 + (itae_w[1] + itae_w[2]) * 0.0005, rel=1e-12)
    # at rest the error it keeps is charged; moving away (v < 0) the rest is further still
    assert rank(par, ref, 0.0, 0.3, 0.0, 0, 20.0) == \
        pytest.approx(itae_w.sum() * 0.0005, rel=1e-12)
    assert rank(par, ref, 0.0, 0.3, -0.2, 2, 20.0) == \
        pytest.approx(itae_w[2] * 0.0015, rel=1e-12)
    assert rank(par, ref, 0.5, 0.3, 0.2, -1, 20.0) == 0.5    # the leaf: its cost


def test_rest_aware_beam_corrects_a_stuck_piston():
    """
    HFC 1 ms schedule, model 2.14 kg, piston stuck 3.58 mm above 222 mm (0.95 kg closed loop).

    Ranked by partial cost (beam_decel 0, the default) the beam keeps the plans that wait
    (they switch least): its plan breaks away at the horizon's end. Ranked with the rest
    estimate (5 m/s^2) it keeps a plan that moves and brakes, which costs under half and ends
    near the target (V_N well under V_0).
    """
    settings = load_settings('hfc', 1)
    ctl = Dvmpc(HFC, settings, model_mass=2.14)
    sample = Sample(t=1.7, y=0.22558, pa=220859.19, pb=335428.09, ps=HFC.ps)
    ref = Reference(t=1.7, y=0.222)
    for _ in range(8):
        ctl.observe(sample, ref)                        # at rest, valves closed, M1
    p = ctl.problem(sample, ref)
    assert p.v == 0.0 and p.a == 0.0
    kw = {'width': settings.beam_width, 'node_budget': settings.node_budget,
          'per_first_mode': settings.per_first_mode, 'refine_budget': settings.refine_budget}
    waits = SearchSolver(**kw, beam_decel=0.0).solve(p)
    moves = SearchSolver(**kw, beam_decel=5.0).solve(p)
    assert waits.constraint_ok and moves.constraint_ok
    assert moves.cost < 0.5 * waits.cost
    assert moves.v_end < 0.01 * p.v0 < waits.v_end
