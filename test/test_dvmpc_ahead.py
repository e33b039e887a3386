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
DVMPC's solve ahead (`solve_ahead`): the next hold's problem from the predicted state.

Hand-checkable: at rest with every valve closed the model predicts no change, so the solve
ahead starts from the measured state itself; in general it starts from `solvers.predict` of
the instant's problem and equals a synchronous solve of that problem. The first instant of a
run or a swap solves nothing in its sample: it holds the command applied (closed, or the one
a swap hands over) and solves ahead for the next. A solve not done at its instant (a solver
held back by the test, in a real worker thread) applies the previous plan's next move, or
with no plan yet holds the command, and is counted, without waiting.
"""

from __future__ import annotations

import bisect
import threading
import time

import pytest

from pneumatic_servo.control.dvmpc.ahead import Worker
from pneumatic_servo.control.dvmpc.controller import Dvmpc, load_settings, make_solver
from pneumatic_servo.control.dvmpc.solvers import predict, Solution
from pneumatic_servo.control.modes import DVMPC_ALLOWED, mode_of
from pneumatic_servo.errors import ConfigError
from pneumatic_servo.model.params import load_cylinder
from pneumatic_servo.signals import Reference, Sample

HFC = load_cylinder('hfc')
HOLD = 5


def _settings(**overrides):
    return load_settings('hfc', HOLD, overrides={'solve_ahead': True, **overrides})


class Fixed:
    """A solver that returns a fixed plan and keeps each problem; `gate` can hold it back."""

    name = 'fixed'

    def __init__(self, plan, gate=None, free=1):
        self.plan = tuple(plan)
        self.gate = gate
        self.free = free           # solves that pass before the gate holds the others back
        self.problems = []

    def solve(self, p):
        self.problems.append(p)
        if self.gate is not None and len(self.problems) > self.free:
            assert self.gate.wait(60.0), 'the test never released the solver'
        return Solution(self.plan, 1.0, True, 1, True)


def _wait_done(job, what):
    """Wait (at most 60 s) until the worker has finished `job`."""
    end = time.monotonic() + 60.0
    while not job.done:
        assert time.monotonic() < end, f'the worker never {what}'
        time.sleep(1e-3)


def _sample(t, y=0.2, pa=4e5, pb=4e5):
    return Sample(t, y, pa, pb, HFC.ps)


def test_the_setting_is_validated_and_taken_from_gain_floats():
    assert load_settings('hfc', HOLD).solve_ahead is False   # the thesis' synchronous solve
    assert load_settings('hfc', HOLD, overrides={'solve_ahead': 1.0}).solve_ahead is True
    with pytest.raises(ConfigError, match=r'solve_ahead = 0\.5 must be true or false'):
        load_settings('hfc', HOLD, overrides={'solve_ahead': 0.5})


def test_at_rest_with_the_valves_closed_the_solve_ahead_starts_from_the_measured_state():
    n = _settings().n_p
    solver = Fixed([1] * n)      # M1: every valve closed, held
    c = Dvmpc(HFC, _settings(), hold_steps=HOLD, solver=solver)
    ref = Reference(0.0, 0.2)    # at the reference, both chambers at atmosphere: no force
    p0 = HFC.gas.p0
    assert c.step(_sample(0.0, 0.2, p0, p0), ref) == DVMPC_ALLOWED[0]   # held, not solved
    (ahead,) = solver.problems          # no solve for the instant itself: only the one ahead
    # the model predicts no change: no flow with closed valves, the piston held by friction
    assert (ahead.y, ahead.v, ahead.pa, ahead.pb) == (0.2, 0.0, p0, p0)
    assert (ahead.ca, ahead.cb, ahead.prev_mode) == (0, 0, 1)
    assert c.ahead_solves == 0 and c._jobs[-1][1].done   # inline: done at once
    assert c.internals()['mode'] == 1.0 and c.internals()['solve_late'] == 0.0


def test_a_solve_ahead_starts_from_the_predicted_state_and_equals_a_synchronous_solve():
    settings = _settings()
    c = Dvmpc(HFC, settings, hold_steps=HOLD)
    ref = Reference(0.0, 0.25, 0.05, 0.0)   # 50 mm away and moving: valves open
    first = _sample(0.0, 0.2, 3e5, 5e5)
    push = DVMPC_ALLOWED[5]                  # M6, handed over by a swap
    sync = Dvmpc(HFC, load_settings('hfc', HOLD), hold_steps=HOLD)
    sync.applied(push)
    sync._track(first)
    now = sync.problem(first, ref)           # the instant's state, as the controller sees it
    c.applied(push)
    u = c.step(first, ref)
    assert u == push                         # the first instant holds the command handed over
    for k in range(1, HOLD):                 # the rest of its hold
        c.observe(_sample(k * 1e-3, 0.2 + 1e-4 * k, 3e5 + 1e4 * k, 5e5 - 1e4 * k), ref)
    job = c._jobs[-1][1]
    prob, sol = job.value
    y, v, pa, pb = predict(now, mode_of(DVMPC_ALLOWED, u))
    assert (prob.y, prob.v, prob.pa, prob.pb) == (y, v, pa, pb)
    assert (prob.pa, prob.pb) != (now.pa, now.pb)   # a prediction, not the sample
    h = HOLD * 1e-3
    assert prob.yd[-1] == pytest.approx(0.25 + 0.05 * (h + h * settings.n_p))  # ref extrapolated
    # the valves it starts from are those the controller replays over the hold
    assert (prob.ca, prob.cb) == (c.tables.state_index('a', *c._valves[:2]),
                                  c.tables.state_index('b', *c._valves[2:]))
    again = make_solver(settings).solve(prob)   # a synchronous solve from that state
    assert (again.sequence, again.cost) == (sol.sequence, sol.cost)
    # taken at the next instant: its first mode is what the controller applies
    nxt = c.step(_sample(HOLD * 1e-3, 0.2006), ref)
    assert nxt == DVMPC_ALLOWED[sol.first - 1] and c.ahead_solves == 1
    assert c.internals()['solve_late'] == 0.0


def test_a_solve_not_done_at_its_instant_applies_the_last_plans_next_move_without_waiting():
    n = _settings().n_p
    gate = threading.Event()
    plan = [2, 3, 4, 5, 6, 7, 8] + [8] * (n - 7)
    solver = Fixed(plan, gate)    # the first solve ahead passes, the next ones wait
    worker = Worker()
    worker.start()
    c = Dvmpc(HFC, _settings(), hold_steps=HOLD, solver=solver)
    c.solves = worker
    try:
        assert c.step(_sample(0.0), Reference(0.0, 0.25)) == DVMPC_ALLOWED[0]   # held
        _wait_done(c._jobs[-1][1], 'solved')   # the worker solves the next instant meanwhile
        assert c.step(_sample(HOLD * 1e-3), Reference(0.0, 0.25)) == DVMPC_ALLOWED[1]
        assert c.ahead_solves == 1
        late = c.step(_sample(2 * HOLD * 1e-3), Reference(0.0, 0.25))   # solve held back
        assert late == DVMPC_ALLOWED[2]   # the plan's move one hold on (M3), not waited for
        assert c.late_solves == 1 and c.ahead_solves == 1
        assert c.internals()['solve_late'] == 1.0
        late = c.step(_sample(3 * HOLD * 1e-3), Reference(0.0, 0.25))
        assert late == DVMPC_ALLOWED[3] and c.late_solves == 2   # and on along it
    finally:
        gate.set()
        worker.stop()


def test_a_first_solve_not_done_at_the_next_instant_holds_the_command():
    gate = threading.Event()
    solver = Fixed([2] * _settings().n_p, gate, free=0)   # every solve waits for the test
    worker = Worker()
    worker.start()
    c = Dvmpc(HFC, _settings(), hold_steps=HOLD, solver=solver)
    c.solves = worker
    try:
        c.applied(DVMPC_ALLOWED[6])                      # M7 handed over by a swap
        assert c.step(_sample(0.0), Reference(0.0, 0.25)) == DVMPC_ALLOWED[6]
        late = c.step(_sample(HOLD * 1e-3), Reference(0.0, 0.25))
        assert late == DVMPC_ALLOWED[6] and c.late_solves == 1   # no plan yet: held
        assert c.internals()['solve_late'] == 1.0 and c.internals()['mode'] == 7.0
    finally:
        gate.set()
        worker.stop()


class Manual:
    """Runs the solves ahead when the test says: a worker whose timing the test controls."""

    def __init__(self):
        self.jobs = []

    def submit(self, job):
        self.jobs.append(job)


def test_a_late_solve_done_by_a_later_instant_is_taken_there_with_its_plan_shifted_on():
    n = _settings().n_p
    solver = Fixed([2, 3, 4] + [5] * (n - 3))
    solves = Manual()
    c = Dvmpc(HFC, _settings(), hold_steps=HOLD, solver=solver)
    c.solves = solves
    ref = Reference(0.0, 0.25)
    assert c.step(_sample(0.0), ref) == DVMPC_ALLOWED[0]            # instant 1: held
    assert c.step(_sample(5e-3), ref) == DVMPC_ALLOWED[0]           # 2: its solve not run
    assert (c.late_solves, c.stale_takes) == (1, 0)
    solves.jobs[0].run()                  # the solve for instant 2 ends during instant 2
    # instant 3: its own solve is not done, instant 2's is: its plan one period on (M3)
    assert c.step(_sample(10e-3), ref) == DVMPC_ALLOWED[2]
    assert (c.late_solves, c.stale_takes, c.ahead_solves) == (2, 1, 0)
    assert c.internals()['solve_late'] == 1.0 and c.internals()['mode'] == 3.0
    solves.jobs[2].run()                  # instant 4's in time (instant 3's never ran)
    assert c.step(_sample(15e-3), ref) == DVMPC_ALLOWED[1]          # its own plan's M2
    assert (c.late_solves, c.stale_takes, c.ahead_solves) == (2, 1, 1)
    assert c.internals()['solve_late'] == 0.0
    solves.jobs[1].run()                  # instant 3's ends now: older than what was taken
    solves.jobs[3].run()
    assert c.step(_sample(20e-3), ref) == DVMPC_ALLOWED[1]          # instant 5's, not 3's
    assert (c.late_solves, c.stale_takes, c.ahead_solves) == (2, 1, 2)


def test_a_solve_slower_than_the_pending_limit_is_still_taken_shifted_by_its_age():
    from pneumatic_servo.control.dvmpc.controller import MAX_PENDING
    n = _settings().n_p
    plan = list(range(2, 9)) + [8] * (n - 7)           # M2, M3, ... M8: each step its own
    solves = Manual()
    c = Dvmpc(HFC, _settings(), hold_steps=HOLD, solver=Fixed(plan))
    c.solves = solves
    ref = Reference(0.0, 0.25)
    slow = MAX_PENDING + 2
    for k in range(slow):                               # instants 1 .. slow: nothing done
        assert c.step(_sample(k * 5e-3), ref) == DVMPC_ALLOWED[0]
    assert len(c._jobs) == MAX_PENDING and c._jobs[0][0] == 2   # the oldest is kept
    solves.jobs[0].run()                                # instant 2's, done during instant slow
    # taken at instant slow + 1: its plan's move for slow - 1 periods after its instant
    assert c.step(_sample(slow * 5e-3), ref) == DVMPC_ALLOWED[plan[slow - 1] - 1]
    assert c.stale_takes == 1 and c.late_solves == slow


def test_a_missed_instant_applies_the_plans_move_for_its_age_across_longer_steps():
    settings = load_settings('hfc', 1, overrides={'solve_ahead': True})
    lengths = Dvmpc(HFC, settings, hold_steps=1).lengths
    starts = [sum(lengths[:i]) for i in range(len(lengths))]
    assert max(lengths) > 1                             # the 1 ms schedule's coarse steps
    plan = list(range(1, 9)) * 3
    plan = plan[:settings.n_p]
    solves = Manual()
    c = Dvmpc(HFC, settings, hold_steps=1, solver=Fixed(plan))
    c.solves = solves
    ref = Reference(0.0, 0.25)
    c.step(_sample(0.0), ref)
    solves.jobs[0].run()
    got = [c.step(_sample(1e-3), ref)]                  # instant 2: the plan taken, age 0
    for k in range(2, 30):                              # then no solve is ever done
        got.append(c.step(_sample(k * 1e-3), ref))
    want = [DVMPC_ALLOWED[plan[bisect.bisect_right(starts, age) - 1] - 1] for age in range(29)]
    assert got == want
    assert len(set(got[6:])) > 1            # it moves on past the first long step


def test_a_worker_that_is_always_in_time_decides_what_the_runner_decides():
    settings = _settings()
    inline = Dvmpc(HFC, settings, hold_steps=HOLD)
    threaded = Dvmpc(HFC, settings, hold_steps=HOLD)
    worker = Worker()
    worker.start()
    threaded.solves = worker
    ref = Reference(0.0, 0.25, 0.02, 0.0)
    try:
        for k in range(12):
            s = _sample(k * 5e-3, 0.2 + 2e-4 * k, 3e5 + 1e4 * k, 5e5 - 1e4 * k)
            assert threaded.step(s, ref) == inline.step(s, ref)
            _wait_done(threaded._jobs[-1][1], 'solved')   # in time: before the next instant
        assert (threaded.ahead_solves, threaded.late_solves) == (11, 0)
        assert inline.internals()['cost'] == threaded.internals()['cost']
    finally:
        worker.stop()


def test_a_saturated_worker_rests_after_a_solve_and_an_idle_one_does_not():
    from pneumatic_servo.control.dvmpc.ahead import Job, REST
    rests = []
    worker = Worker(sleep=rests.append)
    worker.start()
    release, started = threading.Event(), threading.Event()

    def slow():
        started.set()
        assert release.wait(60.0)
        time.sleep(0.02)
    try:
        first = Job(slow)
        worker.submit(first)
        assert started.wait(60.0)
        second = Job(lambda: None)
        worker.submit(second)              # the next job waits while the first still runs
        release.set()
        _wait_done(second, 'ran the second job')
        # one rest, after the first (saturated), of REST of its time; none after the second
        assert worker.rests == 1 and len(rests) == 1
        assert REST * 0.02 <= rests[0] < REST * 1.0
    finally:
        worker.stop()
