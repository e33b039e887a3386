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

"""The one control loop, its pacer, recording queue, remote stand-in and trajectory player."""

from dataclasses import replace
import threading

import pytest

from pneumatic_servo.control.registry import make_controller
from pneumatic_servo.experiment.evaluation import score_run
from pneumatic_servo.experiment.runner import build, RunConfig, simulate
from pneumatic_servo.graph import node_params as npar
from pneumatic_servo.graph import params as gparams
from pneumatic_servo.graph.scorer import RunScorer
from pneumatic_servo.hardware.mock import PlantHardware
from pneumatic_servo.loop.control_loop import ArrayReference, ControlLoop, Pacer, SPIN_S
from pneumatic_servo.loop.recording import Forwarder, Histogram
from pneumatic_servo.loop.reference import decode_status, State, TrajectoryPlayer
from pneumatic_servo.loop.remote import FreeRunning, Offer, RemoteController
from pneumatic_servo.loop.switching import ControllerCore
from pneumatic_servo.model.params import load_cylinder
from pneumatic_servo.signals import ALL_CLOSED, Reference, Sample
from pneumatic_servo.wire import interface as itf
from pneumatic_servo.wire.bag import MESSAGES

HFC = load_cylinder('hfc')
MS = 1_000_000  # ns
PUSH = (True, False, False, True)
BRAKE = (False, True, True, False)


class FakeClock:
    """A clock that moves only when told."""

    def __init__(self):
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class LogHardware:
    """Hardware that logs every read and write; sample k is stamped k ms."""

    def __init__(self, clock: FakeClock, read_cost: float = 0.0):
        self.clock, self.read_cost, self.k, self.log = clock, read_cost, -1, []

    def read(self) -> Sample:
        self.k += 1
        self.clock.t += self.read_cost
        self.log.append(('read', self.k))
        return Sample(self.k * 1e-3, 0.3, 3e5, 3e5, 6e5)

    def write(self, command) -> None:
        self.log.append(('write', command))

    @property
    def truth(self):
        return None


class Scripted:
    """A controller stand-in: answers sample k with script[k], taking cost[k] s of the clock."""

    def __init__(self, clock: FakeClock, script, cost=None):
        self.clock, self.script, self.cost = clock, script, cost or {}

    def step(self, sample, ref, truth=None):
        k = round(sample.t * 1e3)
        self.clock.t += self.cost.get(k, 0.0)
        return self.script[k]

    def internals(self):
        return {'k': 0.0}


class Always:
    def reference(self, sample):
        return Reference(sample.t, 0.3)


def test_each_command_is_written_before_the_next_sample_is_read():
    clock = FakeClock()
    hw = LogHardware(clock)
    loop = ControlLoop(hw, Always(), Scripted(clock, [PUSH, BRAKE, ALL_CLOSED]), dt=1e-3,
                       clock=clock)
    loop.run(3)
    assert hw.log == [('read', 0), ('write', PUSH), ('read', 1), ('write', BRAKE),
                      ('read', 2), ('write', ALL_CLOSED)]


def test_an_update_over_budget_is_counted_and_the_last_command_held():
    clock = FakeClock()
    hw = LogHardware(clock)
    run = []

    class Keep:
        def record(self, sample, ref, command, internals, truth):
            run.append(command)

    loop = ControlLoop(hw, Always(), Scripted(clock, [PUSH, BRAKE, ALL_CLOSED],
                                              cost={1: 2e-3}),
                       [Keep()], dt=1e-3, budget=1e-3, clock=clock)
    loop.run(3)
    assert [e for e in hw.log if e[0] == 'write'] == [('write', PUSH), ('write', None),
                                                      ('write', ALL_CLOSED)]
    assert loop.late_updates == 1
    assert run == [PUSH, PUSH, ALL_CLOSED]      # the recorder sees what the hardware holds
    assert loop.stats().update_max == pytest.approx(2e-3)


def test_a_late_first_update_is_recorded_with_what_the_hardware_holds():
    # a rig's loop has no idle command (it holds its safe state): a first update over budget
    # (DVMPC's first solve, found on the hosted rig) left its sample out of the record
    clock = FakeClock()
    hw = LogHardware(clock)
    hw.outputs = ALL_CLOSED
    run = []

    class Keep:
        def record(self, sample, ref, command, internals, truth):
            run.append((sample.t, command))

    loop = ControlLoop(hw, Always(), Scripted(clock, [PUSH, BRAKE], cost={0: 2e-3}),
                       [Keep()], dt=1e-3, budget=1e-3, clock=clock)
    loop.run(2)
    assert [e for e in hw.log if e[0] == 'write'] == [('write', None), ('write', BRAKE)]
    assert loop.late_updates == 1
    assert [c for _, c in run] == [ALL_CLOSED, BRAKE] and len({t for t, _ in run}) == 2


def test_long_periods_count_as_overruns_and_consecutive_ones_are_tracked():
    clock = FakeClock()
    hw = LogHardware(clock, read_cost=1e-3)
    loop = ControlLoop(hw, Always(), Scripted(clock, [PUSH] * 6, cost={2: 1e-3, 3: 1e-3}),
                       dt=1e-3, clock=clock)
    loop.run(3)
    assert (loop.overruns, loop.consecutive_overruns) == (0, 0)
    loop.run(1)                               # update 2 took a period: read 3 came 2 ms on
    assert (loop.overruns, loop.consecutive_overruns) == (1, 1)
    loop.run(1)
    assert (loop.overruns, loop.consecutive_overruns) == (2, 2)
    loop.run(1)
    assert (loop.overruns, loop.consecutive_overruns) == (2, 0)
    assert loop.stats().period_max == pytest.approx(2e-3)
    assert loop.report()['stalls_over_5ms'] == 0 and loop.report()['stalls_ms_at_s'] == ''


def test_a_stall_is_counted_with_the_time_it_ended_and_only_the_last_ones_are_kept():
    from pneumatic_servo.loop.control_loop import STALLS_KEPT
    clock = FakeClock()
    hw = LogHardware(clock, read_cost=1e-3)
    n = STALLS_KEPT + 3
    loop = ControlLoop(hw, Always(), Scripted(clock, [PUSH] * (2 * n + 2),
                                              cost={2 * k: 5e-3 for k in range(n)}),
                       dt=1e-3, clock=clock)
    loop.run(2 * n + 1)                # every even update takes 5 ms: its next period is 6 ms
    report = loop.report()
    assert report['stalls_over_5ms'] == n == loop.stall_count
    kept = report['stalls_ms_at_s'].split()
    assert len(kept) == STALLS_KEPT
    period, at = kept[-1].split('@')   # the last: it ended one 1 ms period before the last read
    assert float(period) == pytest.approx(6.0)
    assert float(at) == pytest.approx(loop._last_start - 1e-3, abs=1e-4)


def test_a_rig_measures_the_periods_once_and_the_loop_counts_its_measurement():
    from pneumatic_servo.hardware.config import load_rig
    from pneumatic_servo.hardware.rig import RigHardware
    from pneumatic_servo.hardware.sim import SimBackend
    rig_clock, loop_clock = FakeClock(), FakeClock()   # two clocks: which one counts shows
    cfg = load_rig('rig_sim')
    rig = RigHardware(cfg, SimBackend(cfg, clock=rig_clock), clock=rig_clock)
    rig.start()
    loop = ControlLoop(rig, Always(), Scripted(loop_clock, [PUSH] * 4), dt=1e-3,
                       clock=loop_clock)
    for gap in (0.0, 1e-3, 3e-3, 1e-3):   # the third period took 3 ms on the rig's clock
        rig_clock.t += gap
        loop.cycle()
    values = rig.status().values
    assert loop.stats().period_max == pytest.approx(3e-3) == values['period_max_s']
    assert loop.overruns == values['overruns'] == 1 and loop.periods.count == 3


def test_no_reference_means_the_idle_command_and_no_controller_call():
    clock = FakeClock()
    hw = LogHardware(clock)

    class Never:
        def reference(self, sample):
            return None

    loop = ControlLoop(hw, Never(), Scripted(clock, []), dt=1e-3, idle=BRAKE, clock=clock)
    loop.run(2)
    assert [e for e in hw.log if e[0] == 'write'] == [('write', BRAKE)] * 2


def test_a_swap_lands_at_a_sample_boundary():
    clock = FakeClock()
    hw = LogHardware(clock)
    scripts = {'a': Scripted(clock, [PUSH] * 5), 'b': Scripted(clock, [BRAKE] * 5)}
    core = ControllerCore('a', lambda name: _Wrap(scripts[name], name), lambda _: 0)
    loop = ControlLoop(hw, Always(), core, dt=1e-3, clock=clock)
    loop.run(2)
    core.request('b')                          # from another thread, between two periods
    loop.run(2)
    assert [e[1] for e in hw.log if e[0] == 'write'] == [PUSH, PUSH, BRAKE, BRAKE]
    assert core.switches[-1].t == pytest.approx(2e-3)
    # a recorder that lags the loop names each period's controller, not the active one
    assert core.controller.name == 'b'
    assert [core.controller_at(t) for t in (0.0, 1e-3, 2e-3, 3e-3)] == ['a', 'a', 'b', 'b']
    core.request('a')
    loop.run(1)
    assert [core.controller_at(t) for t in (1e-3, 2e-3, 3e-3, 4e-3)] == ['a', 'b', 'b', 'a']


class _Wrap:
    """A Controller-like object around Scripted, for ControllerCore."""

    needs_truth = False

    def __init__(self, scripted, name):
        self.scripted, self.name = scripted, name

    def reset(self):
        pass

    def observe(self, sample, ref):
        pass

    def applied(self, command):
        pass

    def step(self, sample, ref):
        return self.scripted.step(sample, ref)

    def internals(self):
        return {}


def test_pacer_holds_the_grid_and_restarts_it_after_a_long_stall():
    clock = FakeClock()
    slept = []

    def sleep(s):
        slept.append(s)
        clock.t += s

    def tick():                                 # every reading advances the clock 10 us
        clock.t += 1e-5
        return clock.t

    pacer = Pacer(1e-3, clock=tick, sleep=sleep)
    pacer.start()
    start = clock.t
    assert pacer.wait() == start
    clock.t += 0.3e-3
    assert pacer.wait() == pytest.approx(start + 1e-3)
    assert 0.0 < slept[-1] <= 0.7e-3 - SPIN_S     # sleeps, then spins the last SPIN_S
    assert clock.t >= start + 1e-3
    clock.t = start + 5.5e-3                    # stalled for 3.5 periods
    assert pacer.wait() == pytest.approx(start + 2e-3)
    assert pacer.skipped == 3
    with pytest.raises(ValueError, match='period'):
        Pacer(0.0)


def test_the_forwarder_sends_each_batch_and_stops_once_the_other_process_is_gone():
    def period(k: int, playing: bool):
        t = k * 1e-3
        ref = Reference(t, 0.3, 0.0, 0.0) if playing else None
        return (Sample(t, 0.3, 2e5, 2e5, 6e5), ref, PUSH, {'s': float(k)}, None,
                'smc3' if t < 2.5e-3 else 'smc7', playing)

    sent, failures, calls = [], [], []

    def send(batch):
        calls.append(len(batch))
        if len(sent) == 2:
            raise BrokenPipeError(32, 'Broken pipe')
        sent.append(batch)

    fwd = Forwarder(send, failures.append)
    fwd([period(0, False), period(1, True)])
    fwd([period(2, True), period(3, True)])
    assert sent == [[period(0, False), period(1, True)], [period(2, True), period(3, True)]]
    fwd([period(4, True)])                      # the other process is gone: reported once
    fwd([period(5, True), period(6, True)])     # and nothing more is tried
    assert calls == [2, 2, 1] and len(failures) == 1 and isinstance(failures[0], BrokenPipeError)
    assert (fwd.sent, fwd.lost) == (4, 3)


def test_the_forwarder_says_how_long_its_send_has_been_blocked():
    now = [10.0]
    seen = []

    def send(batch):   # a reader that takes 3 s
        now[0] += 3.0
        seen.append(fwd.blocked_for())

    fwd = Forwarder(send, lambda exc: None, clock=lambda: now[0])
    assert fwd.blocked_for() == 0.0
    fwd([(Sample(0.0, 0.3, 2e5, 2e5, 6e5), None, PUSH, {}, None, 'smc3', False)])
    assert seen == [3.0] and fwd.blocked_for() == 0.0 and fwd.sent == 1


def test_histogram_percentiles_to_the_bin_and_the_exact_max():
    h = Histogram(resolution=1e-5)
    for v in [1e-4] * 98 + [5e-4, 3.3e-2]:
        h.add(v)
    assert h.percentile(50) == pytest.approx(1.1e-4)    # upper edge of the 0.10 ms bin
    assert h.percentile(99) == pytest.approx(5.1e-4)
    assert h.max == 3.3e-2 and h.count == 100


def test_remote_lockstep_waits_for_the_answer_of_its_sample_and_counts_misses():
    sent = []
    remote = RemoteController(lambda s, t: sent.append(s), wait=1.0, max_age=0.0)

    def answer_later():
        while not sent:
            pass
        assert remote.offer(0, PUSH) is Offer.ACCEPTED

    t = threading.Thread(target=answer_later)
    t.start()
    assert remote.step(Sample(0.0, 0.3, 3e5, 3e5, 6e5), None) == PUSH
    t.join()
    remote.wait = 0.01
    assert remote.step(Sample(1e-3, 0.3, 3e5, 3e5, 6e5), None) == PUSH   # nothing: held
    assert (remote.answered_in_time, remote.missed, remote.consecutive_missed) == (1, 1, 1)
    assert remote.offer(MS, BRAKE) is Offer.ACCEPTED     # late: it answers an old sample
    assert remote.step(Sample(2e-3, 0.3, 3e5, 3e5, 6e5), None) == PUSH   # stale in lockstep
    assert (remote.stale, remote.missed) == (1, 2)
    assert remote.offer(9 * MS, BRAKE) is Offer.UNEXPECTED
    assert remote.latency.count == 2


def test_remote_real_time_uses_the_newest_fresh_command_and_drops_stale_ones():
    remote = RemoteController(lambda s, t: None, wait=0.0, max_age=2e-3)
    s = [Sample(k * 1e-3, 0.3, 3e5, 3e5, 6e5) for k in range(8)]
    remote.step(s[0], None)
    remote.step(s[1], None)
    assert remote.offer(0, PUSH) is Offer.ACCEPTED
    assert remote.offer(MS, BRAKE) is Offer.ACCEPTED     # newer: replaces it
    assert remote.offer(0, ALL_CLOSED) is Offer.STALE
    assert remote.step(s[2], None) == BRAKE              # answers sample 1: 1 ms old
    assert remote.late_used == 1
    remote.step(s[3], None)
    remote.step(s[4], None)
    remote.offer(2 * MS, PUSH)                           # answers sample 2 at sample 5: 3 ms
    assert remote.step(s[5], None) == BRAKE              # too old: dropped, held
    assert (remote.stale, remote.missed) == (2, 5)     # samples 0, 1, 3, 4 and 5
    remote.force(ALL_CLOSED)
    assert remote.offer(5 * MS, PUSH) is Offer.STALE
    assert remote.step(s[6], None) == ALL_CLOSED


def test_player_plays_the_runners_arrays_from_its_start_then_holds_at_rest():
    traj = npar.build_trajectory(replace(RunConfig(), trajectory='sine'))
    t, y, v, a = traj.sample_arrays(HFC.dt)
    player = TrajectoryPlayer(HFC.dt)
    assert player.answer(0, 0.0) is None and player.state_at(0) is State.WAITING
    start = 7 * MS
    player.schedule(traj, start)
    assert player.answer(6 * MS, 0.006) is None          # before the first play: nothing
    refs = [player.answer(start + k * MS, 0.007 + k * 1e-3) for k in range(len(t))]
    assert [r.y for r in refs] == list(y) and [r.v for r in refs] == list(v)
    assert [r.a for r in refs] == list(a)
    assert player.state_at(start + (len(t) - 1) * MS) is State.ENDED
    assert player.in_play(start + (len(t) - 1) * MS) and not player.in_play(start + len(t) * MS)
    assert not player.in_play(start - MS)
    ref = player.answer(start + len(t) * MS, 99.0)
    assert (ref.t, ref.y, ref.v, ref.a) == (99.0, y[-1], 0.0, 0.0)


def test_a_copy_scheduled_from_the_status_plays_the_same_references():
    sq = npar.build_trajectory(replace(RunConfig(), trajectory='square'))
    ms = npar.build_trajectory(RunConfig())
    player = TrajectoryPlayer(HFC.dt)
    player.schedule(ms, 0)
    player.answer(10 * MS, 0.01)
    player.schedule(sq, 110 * MS, '{period: 2.0}')
    status = decode_status(itf.encode_trajectory(MESSAGES, 0.01, player.status()))
    assert status == player.status() and status.generation == 2
    copy = TrajectoryPlayer(HFC.dt)
    copy.schedule(ms, 0, generation=1)
    copy.schedule(sq, status.start_ns, status.params, status.generation)
    for k in (50, 109, 110, 111, 3000, 9000):
        assert copy.answer(k * MS, k * 1e-3) == player.answer(k * MS, k * 1e-3)
    # before the new play starts, the previous play's last position holds
    assert player.answer(109 * MS, 0.109).y == ms.sample_arrays(HFC.dt)[1][-1]


def _distributed_run(config: RunConfig, controller_config):
    """Run the lockstep hardware loop, its remote controller answered through messages."""
    m = MESSAGES
    cylinder, plant, trajectory, _ = build(config)
    replica = TrajectoryPlayer(cylinder.dt)
    replica.schedule(trajectory, 0)
    core = ControllerCore(
        controller_config,
        lambda c: make_controller(c.controller, cylinder, hold_ms=c.zoh_ms,
                                  model_mass=c.model_mass, estimator=c.estimator,
                                  overrides=c.overrides()),
        warmup=lambda c: c.warmup_ms)
    samples, refs, cmds = [], [], []

    def controller_process(sample, truth):
        s_in = itf.decode_sample(itf.encode_sample(m, sample))
        ns = itf.to_nanoseconds(s_in.t)
        ref = replica.answer(ns, s_in.t)
        u = core.step(s_in, ref)
        stamp, u_in = itf.decode_command(itf.encode_command(m, s_in.t, u))
        samples.append(s_in)
        refs.append(ref)
        cmds.append(u_in)
        assert remote.offer(itf.to_nanoseconds(stamp), u_in) is Offer.ACCEPTED

    remote = RemoteController(controller_process, wait=1.0, max_age=0.0)
    reference = ArrayReference(trajectory.sample_arrays(cylinder.dt))
    ControlLoop(PlantHardware(plant, trajectory.initial_position), reference, remote,
                dt=cylinder.dt).run(len(reference))
    assert remote.missed == 0
    return samples, refs, cmds


@pytest.mark.parametrize('controller', ['smc3', 'smci7'])
def test_the_distributed_protocol_equals_the_headless_runner(controller):
    config = replace(RunConfig(), controller=controller, zoh_ms=5, seed=3)
    specs = npar.controller_specs()
    params = gparams.ParamSet(specs, npar.controller_builder(specs))
    ccfg = params.commit(params.propose({'controller': controller, 'zoh_ms': 5}))
    samples, refs, cmds = _distributed_run(config, ccfg)
    run = simulate(config).run
    assert len(samples) == len(run.samples) == 4000
    assert samples == [itf.decode_sample(itf.encode_sample(MESSAGES, s)) for s in run.samples]
    assert cmds == run.commands
    assert [(r.y, r.v, r.a) for r in refs] == [(r.y, r.v, r.a) for r in run.references]


def test_free_running_reference_always_answers():
    s = Sample(0.5, 0.3, 3e5, 3e5, 6e5)
    assert FreeRunning().reference(s).t == 0.5


def test_the_scorer_of_the_periods_equals_evaluate():
    result = simulate(replace(RunConfig(), controller='smc7', zoh_ms=5))
    run, traj = result.run, result.trajectory
    player = TrajectoryPlayer(HFC.dt)
    player.schedule(traj, 0)
    scorer = RunScorer()
    early = scorer.add(0, run.samples[0], run.references[0], run.commands[0])
    assert early == []                           # before the status: kept for later
    reports = scorer.on_status(player.status())
    for s, r, u in zip(run.samples[1:], run.references[1:], run.commands[1:], strict=True):
        reports += scorer.add(itf.to_nanoseconds(s.t), s, r, u)
    final = [r for r in reports if r.result is not None]
    assert len(final) == 1 and final[0].why == 'ended'
    assert final[0].result == score_run(run)
    steps = [r for r in reports if r.result is None and 'step_0_sse_m' in r.values]
    assert len(steps) == 1 and steps[0].values['step_0_sse_m'] == score_run(run).steps[0].sse


def test_the_scorer_finishes_a_play_whose_last_periods_never_came_when_it_ends():
    result = simulate(replace(RunConfig(), controller='smc3'))
    run, traj = result.run, result.trajectory
    player = TrajectoryPlayer(HFC.dt)
    player.schedule(traj, 0)
    scorer = RunScorer()
    scorer.on_status(player.status())
    reports = []
    for s, r, u in zip(run.samples[:3990], run.references, run.commands):   # 10 lost
        reports += scorer.add(itf.to_nanoseconds(s.t), s, r, u)
    assert not [x for x in reports if x.result is not None]
    player.answer(itf.to_nanoseconds(run.samples[-1].t), run.samples[-1].t)
    ended = player.status()
    assert ended.state is State.ENDED
    final, = scorer.on_status(ended)
    assert final.why == 'ended' and final.samples == 3990


def test_a_hosted_scorer_that_lags_the_status_still_scores_the_whole_play():
    """Check the recording thread's scorer: ENDED seen before the last periods arrive."""
    result = simulate(replace(RunConfig(), controller='smc3'))
    run, traj = result.run, result.trajectory
    player = TrajectoryPlayer(HFC.dt)
    player.schedule(traj, 0)
    scorer = RunScorer(end_on_status=False)
    scorer.on_status(player.status())
    periods = list(zip(run.samples, run.references, run.commands, strict=True))
    reports = []
    for s, r, u in periods[:-10]:
        reports += scorer.add(itf.to_nanoseconds(s.t), s, r, u)
    player.answer(itf.to_nanoseconds(run.samples[-1].t), run.samples[-1].t)
    assert player.status().state is State.ENDED
    assert scorer.on_status(player.status()) == []   # the loop is 10 periods ahead
    for s, r, u in periods[-10:]:
        reports += scorer.add(itf.to_nanoseconds(s.t), s, r, u)
    final, = [x for x in reports if x.result is not None]
    assert final.samples == len(periods) and final.result == score_run(run)
