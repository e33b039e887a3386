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
The control loop's own process and its links: ring, swap protocol, death of either side.

No ROS: the real-time process (`pneumatic_servo.rt.server`) is started by `rt.link.RtLink`
from this test process (the host's role) or from a child process playing the host. The loop
runs at normal priority; the rig's timing guards are widened (a loaded CI machine's stalls must
not decide a test of function). Waits have generous limits; nothing asserts how long things
took (benchmarks/realtime.py measures that).
"""

from __future__ import annotations

from dataclasses import replace
import math
import multiprocessing
import os
from pathlib import Path
import signal
import struct
import subprocess
import sys
import threading
import time

import pytest
import yaml

from pneumatic_servo.graph.node_params import (
    build_daq_config,
    build_plant_config,
    build_trajectory,
    build_trajectory_config,
    controller_builder,
    controller_specs,
    daq_specs,
    format_trajectory_params,
    plant_specs,
    trajectory_specs,
)
from pneumatic_servo.graph.params import ParamSet
from pneumatic_servo.hardware.sim import SimCard
from pneumatic_servo.rt.link import RtLink
from pneumatic_servo.rt.periods import MAX_INTERNALS, PERIOD, PeriodReader, RingRecorder
from pneumatic_servo.rt.ring import Ring
from pneumatic_servo.rt.server import Play, RtSpec
from pneumatic_servo.signals import Reference, Sample, Truth

WAIT_S = 60.0
HOLD = (False, False, False, False)
WIDE_GUARDS = {'watchdog_period': 0.5, 'hardware_watchdog_timeout': 1.0, 'max_overruns': 100000}


def _wait_for(condition, what: str) -> None:
    stop = time.monotonic() + WAIT_S
    while not condition():
        assert time.monotonic() < stop, f'gave up waiting for {what}'
        time.sleep(5e-3)


def _config(specs, build, **values):
    return ParamSet(specs, build, values).config


def _controller(**values):
    specs = controller_specs()
    return _config(specs, controller_builder(specs), **values)


def _play():
    run = _config(trajectory_specs(), build_trajectory_config).run
    return Play(build_trajectory(run), 0, format_trajectory_params(run.trajectory_params), 1)


def _plant_spec(**controller) -> RtSpec:
    plant = _config(plant_specs(), build_plant_config, lockstep=False, loop_priority=0)
    return RtSpec('plant', _controller(**controller), plant=plant, play=_play())


@pytest.fixture(scope='module')
def wide_rig(tmp_path_factory) -> Path:
    """Return rig_sim with timing guards that no scheduling stall of a loaded machine reaches."""
    from pneumatic_servo.resources import config_path
    doc = yaml.safe_load(config_path('rig_sim').read_text())
    for key, value in WIDE_GUARDS.items():
        doc['safety'][key]['value'] = value
    path = Path(tmp_path_factory.mktemp('rig')) / 'rig_sim_wide_guards.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


def _daq_spec(rig: Path, card: SimCard) -> RtSpec:
    daq = _config(daq_specs(), build_daq_config, rig=str(rig), loop_priority=0)
    return RtSpec('daq', _controller(), daq=daq, play=_play(), card=card)


# -- the ring ---------------------------------------------------------------------------------

REC = struct.Struct('<qd')


def test_ring_wraps_in_order_and_a_lagging_reader_loses_the_oldest_counted():
    ring = Ring(REC, 4)
    for n in range(3):
        ring.write((n, n * 0.5))
    assert list(ring.read()) == [(0, 0.0), (1, 0.5), (2, 1.0)] and ring.dropped == 0
    for n in range(3, 6):            # wraps: slots 3, 0, 1
        ring.write((n, n * 0.5))
    assert [r[0] for r in ring.read()] == [3, 4, 5] and ring.backlog == 0
    for n in range(6, 16):           # 10 written, 4 kept: the 6 oldest are lost
        ring.write((n, n * 0.5))
    assert ring.backlog == 10
    assert [r[0] for r in ring.read()] == [12, 13, 14, 15]
    assert ring.dropped == 6 and ring.tail == ring.head == 16


def test_a_record_overwritten_while_it_is_read_is_dropped_not_returned_torn():
    ring = Ring(REC, 4)
    for n in range(4):
        ring.write((n, float(n)))
    reader = ring.read()
    assert next(reader) == (0, 0.0)
    for n in range(4, 8):            # the writer laps the reader between two records
        ring.write((n, float(n)))
    rest = list(reader)
    assert rest == [] and ring.dropped == 3   # records 1-3 were overwritten under it
    assert [r[0] for r in ring.read()] == [4, 5, 6, 7]


def test_a_second_view_of_the_buffer_reads_what_the_writer_wrote():
    writer = Ring(REC, 8)
    reader = Ring(REC, 8, buffer=writer.buffer)
    writer.write((7, 2.5))
    assert list(reader.read()) == [(7, 2.5)] and writer.backlog == 0
    with pytest.raises(ValueError, match='capacity = 0'):
        Ring(REC, 0)


def test_period_records_carry_every_field_and_the_names_once():
    ring = Ring(PERIOD, 16)
    announced = []
    rec = RingRecorder(ring, lambda: 'smc3', lambda ns: ns < 2_000_000,
                       lambda i, v: announced.append((i, v)))
    rec.intern('smc3')           # at the build, outside the loop: announced at once
    rec.intern(('s', 'mode'))
    assert announced == [(0, 'smc3'), (1, ('s', 'mode'))]
    truth = Truth(0.001, 0.2, 0.1, -1.0, 3e5, 4e5, (1.0, 0.0, 0.5, 0.0))
    rec.record(Sample(0.001, 0.2, 3e5, 4e5, 6e5), Reference(0.001, 0.21, 0.3, -2.0),
               (True, False, False, True), {'s': 1.5, 'mode': 3.0}, truth)
    rec.record(Sample(0.002, math.nan, 3e5, 4e5, 6e5), None, HOLD, {}, None)
    big = {f'x{i}': float(i) for i in range(MAX_INTERNALS + 2)}
    rec.record(Sample(0.003, 0.2, 3e5, 4e5, 6e5), Reference(0.003, 0.2), HOLD, big, None)
    # the loop announced nothing (no pipe I/O in its thread): the two new names are queued
    assert len(announced) == 2 and rec.unannounced.qsize() == 2
    while rec.announce_pending(0.0):   # the announcing thread's work
        pass
    reader = PeriodReader(ring, lambda timeout: reader.names.update(dict(announced)))
    (s1, r1, u1, i1, t1, c1, p1), (s2, r2, u2, i2, t2, _, p2), third = reader.read()
    assert (s1, r1, u1, i1, t1, c1, p1) == (
        Sample(0.001, 0.2, 3e5, 4e5, 6e5), Reference(0.001, 0.21, 0.3, -2.0),
        (True, False, False, True), {'s': 1.5, 'mode': 3.0}, truth, 'smc3', True)
    assert math.isnan(s2.y) and r2 is None and u2 == HOLD and i2 == {} and t2 is None
    assert not p2 and not third[6]   # no reference; a reference outside the play
    assert len(third[3]) == MAX_INTERNALS and rec.truncated == 1
    # each name (the controller, each set of internals) announced once
    assert [v for _, v in announced] == ['smc3', ('s', 'mode'), (),
                                         tuple(big)[:MAX_INTERNALS]]


def test_a_record_whose_name_is_not_announced_yet_waits_for_it():
    ring = Ring(PERIOD, 4)
    announced = []
    rec = RingRecorder(ring, lambda: 'smc3', lambda ns: True,
                       lambda i, v: announced.append((i, v)))
    rec.record(Sample(0.001, 0.2, 3e5, 4e5, 6e5), None, HOLD, {}, None)
    refreshes = []

    def refresh(timeout: float) -> None:   # the announcement arrives on the second look
        refreshes.append(timeout)
        if len(refreshes) == 2:
            rec.announce_pending(0.0)
            rec.announce_pending(0.0)
        reader.names.update(dict(announced))

    reader = PeriodReader(ring, refresh, wait=WAIT_S)
    (period,) = reader.read()
    assert period[5] == 'smc3' and period[3] == {} and len(refreshes) == 2
    assert refreshes[1] > 0.0   # the second look waited


def test_the_loops_controllers_are_interned_where_they_are_built():
    from pneumatic_servo.rt.server import RealtimeProcess
    sent = []

    class Pipe:
        def send(self, message):
            sent.append(message)

    spec = _plant_spec()
    rt = RealtimeProcess(spec, Ring(PERIOD, 64), [time.monotonic()], Pipe())
    names = {m[2] for m in sent if m[0] == 'name'}
    assert {'smc3', (), tuple(rt.core.controller.internal_names)} <= names
    n = len(sent)
    rt.loop.run(20)   # 20 periods of the loop: no message, nothing queued
    assert len(sent) == n and rt.recorder.unannounced.empty() and rt.recorder.recorded == 20
    rt.core.request(replace(_controller(), controller='smc7'))   # the command thread builds
    assert 'smc7' in {m[2] for m in sent[n:]}
    rt.loop.run(20)
    assert rt.core.controller.name == 'smc7' and rt.recorder.unannounced.empty()


# -- the process: swap protocol ------------------------------------------------------------------

def test_a_swap_is_acknowledged_at_its_sample_boundary_and_a_refusal_keeps_the_controller():
    periods = []
    link = RtLink(_plant_spec(), periods.extend, lambda exc: periods.append(exc))
    link.start()
    try:
        assert link.request('go') == (True, 'running')
        _wait_for(lambda: len(periods) > 300, '300 periods')
        ok, swap = link.request('controller', replace(_controller(), controller='smc7'))
        assert ok and not swap['pending'] and swap['controller'] == 'smc7', swap
        assert swap['warmup_samples'] == 100
        # refused by the real-time side (no DVMPC table for a 7 ms hold): the reason comes back
        ok, reason = link.request('controller', replace(_controller(), controller='dvmpc',
                                                        zoh_ms=7))
        assert ok is False and 'no entry for a 7 ms hold' in reason  # a refusal
        n = len(periods)
        _wait_for(lambda: len(periods) > n + 200, '200 more periods')
        ok, status = link.request('status')
        assert ok and status['name'] == 'pneumatic_servo/plant'
        values = dict(status['values'])
        assert values['rclpy_imported'] == 'false' and 'gc_collections' in values
    finally:
        final = link.stop('test over')
    assert link.exitcode == 0 and final is not None
    assert not any(isinstance(p, BaseException) for p in periods)
    # every period in order to the last (from the first with a command written: a first update
    # late on a loaded machine writes none, and a period is recorded once a command is held)
    ks = [round(p[0].t * 1e3) for p in periods]
    k = int(dict(final['values'])['loop_periods'])
    assert ks == list(range(ks[0], k)) and link.ring.dropped == 0
    k_swap = round(swap['t'] * 1e3)
    assert swap['t'] == pytest.approx(k_swap * 1e-3, abs=1e-9)
    names = [(round(p[0].t * 1e3), p[5]) for p in periods if p[1] is not None]
    assert {n for k, n in names if k < k_swap} == {'smc3'}
    assert {n for k, n in names if k >= k_swap} == {'smc7'}


# -- death of either side ---------------------------------------------------------------------

def _commanded(card: SimCard) -> bool:
    return card.lines != HOLD


def test_a_killed_real_time_process_is_reported_and_the_card_makes_the_rig_safe(wide_rig):
    card = SimCard(time.monotonic)   # shared memory: it outlives the process that feeds it
    link = RtLink(_daq_spec(wide_rig, card), lambda batch: None, lambda exc: None)
    link.start()
    try:
        assert link.request('go') == (True, 'running')
        _wait_for(lambda: _commanded(card), 'a valve command')
        os.kill(link.pid, signal.SIGKILL)
        ok, why = link.request('status')
        assert ok is None and 'code -9' in why   # no answer: unknown, not refused
        assert link.exitcode == -signal.SIGKILL
        _wait_for(lambda: card.lines == HOLD, "the card's watchdog")
        assert card.expired   # the card, not software, put the lines in the safe state
    finally:
        link.stop('test over')


def _host(spec: RtSpec, conn) -> None:
    """Child process playing the host: start the loop, say its pid, then wait to be killed."""
    link = RtLink(spec, lambda batch: None, lambda exc: None)
    link.start()
    conn.send((link.request('go'), link.pid))
    time.sleep(600.0)


def _gone(pid: int) -> bool:
    try:
        with open(f'/proc/{pid}/stat') as f:
            return f.read().split(')')[-1].split()[0] == 'Z'
    except FileNotFoundError:
        return True


@pytest.mark.parametrize('signum', [signal.SIGKILL, signal.SIGSTOP])
def test_a_dead_or_hung_host_makes_the_real_time_process_end_safe(wide_rig, signum):
    card = SimCard(time.monotonic)
    ctx = multiprocessing.get_context('fork')   # this test process has no DDS threads
    ours, theirs = ctx.Pipe()
    host = ctx.Process(target=_host, args=(_daq_spec(wide_rig, card), theirs))
    host.start()
    try:
        assert ours.poll(WAIT_S), 'the host did not start the loop'
        went, rt_pid = ours.recv()
        assert went == (True, 'running')
        _wait_for(lambda: _commanded(card), 'a valve command')
        os.kill(host.pid, signum)   # SIGKILL: its pipe closes; SIGSTOP: its heartbeat stops
        _wait_for(lambda: _gone(rt_pid), 'the real-time process to exit')
        # the process wrote the safe state itself (the card did not have to) and closed it
        assert card.lines == HOLD and not card.expired
    finally:
        host.kill()
        host.join(5.0)


# -- review fixes: the host's copy of the player, swap acknowledgements, an interrupted start --

class _Refusing:
    """A link whose real-time process refuses (False) or does not answer (None) every play."""

    def __init__(self, ok):
        self.ok = ok
        self.asked = []

    def request(self, kind, payload=None):
        self.asked.append((kind, payload))
        return self.ok, 'refused by the real-time side'


@pytest.mark.parametrize('ok', [False, None])
def test_a_play_the_real_time_process_refuses_leaves_the_hosts_copy_as_it_was(ok):
    from pneumatic_servo.rt.link import ForwardingPlayer
    first = _play()
    player = ForwardingPlayer(1e-3)
    player.schedule(first.trajectory, 0, first.params)   # before the link: here only
    before = player.status()
    player.link = _Refusing(ok)
    with pytest.raises(RuntimeError, match='refused by the real-time side'):
        player.schedule(first.trajectory, 5_000_000_000, first.params)
    assert player.status() == before and player.generation == 1
    assert player.link.asked[0][1].generation == 2   # what it would have been
    player.link.ok = True                            # accepted: both copies agree
    player.schedule(first.trajectory, 5_000_000_000, first.params)
    sent = player.link.asked[-1][1]
    assert player.generation == sent.generation == 2
    assert player.status().start_ns == sent.start_ns == 5_000_000_000


def test_a_swap_that_ends_while_another_is_requested_is_not_reported_as_the_later_one():
    import threading

    from pneumatic_servo.control.base import Controller
    from pneumatic_servo.loop.switching import ControllerCore

    in_reset, release = threading.Event(), threading.Event()

    class Ctl(Controller):
        def __init__(self, name, block):
            super().__init__(name, ())
            self.block = block

        def reset(self):
            if self.block:          # the loop's swap of A, held after it took A's request
                in_reset.set()
                release.wait(WAIT_S)

        def step(self, sample, ref):
            return HOLD

        def internals(self):
            return {}

    core = ControllerCore('x', lambda name: Ctl(name, name == 'a'), lambda c: 0)
    sample, ref = Sample(0.001, 0.2, 3e5, 4e5, 6e5), Reference(0.001, 0.2)
    a = core.request('a')
    loop = threading.Thread(target=core.step, args=(sample, ref))
    loop.start()
    assert in_reset.wait(WAIT_S)
    since = len(core.switches)    # what the server notes before asking for B
    b = core.request('b')         # the command thread, while the loop swaps A in
    release.set()
    loop.join(WAIT_S)
    assert core.switches[-1].controller == 'a' and core.switches[-1].request == a
    assert core.switch_for(b, since) is None and core.pending == 'b'   # B not lost, not yet
    core.step(replace(sample, t=0.002), replace(ref, t=0.002))
    sw = core.switch_for(b, since)
    assert sw is not None and sw.controller == 'b' and sw.t == 0.002


def _threads(name: str) -> list:
    import threading
    return [t for t in threading.enumerate() if t.name == name and t.is_alive()]


def test_a_build_failure_is_reported_at_start_and_leaves_no_heartbeat_thread():
    spec = _plant_spec()
    bad = replace(spec, plant=replace(spec.plant, run=replace(spec.plant.run, cylinder='nope')))
    before = len(_threads('rt_heartbeat'))
    link = RtLink(bad, lambda batch: None, lambda exc: None)
    with pytest.raises(RuntimeError, match='could not build'):
        link.start()
    assert link.exitcode == 1 and len(_threads('rt_heartbeat')) == before


def test_ctrl_c_during_the_start_leaves_no_process_and_no_valve_commanded(wide_rig, monkeypatch):
    card = SimCard(time.monotonic)
    link = RtLink(_daq_spec(wide_rig, card), lambda batch: None, lambda exc: None)
    real = RtLink._recv_event
    seen = []

    def interrupted(self):   # Ctrl-C lands as the built process says `ready`
        message = real(self)
        if message is not None and message[0] == 'ready':
            seen.append(message)
            raise KeyboardInterrupt
        return message

    monkeypatch.setattr(RtLink, '_recv_event', interrupted)
    before = len(_threads('rt_heartbeat'))
    with pytest.raises(KeyboardInterrupt):
        link.start()
    assert seen and seen[0][0] == 'ready'     # the process was built and serving
    pid = seen[0][1]['pid']
    assert link.exitcode == -signal.SIGKILL and _gone(pid)
    assert len(_threads('rt_heartbeat')) == before
    assert card.lines == HOLD   # it never ran the loop: no valve commanded


def test_a_starved_reader_is_not_a_stalled_one(monkeypatch):
    from pneumatic_servo.rt import scheduling
    waits = iter([10.0, 10.0, 11.5, 11.5, 20.0, 20.0])
    monkeypatch.setattr(scheduling, 'cpu_wait', lambda pid: next(waits))
    stall = scheduling.OwnStall(1234)
    assert stall.update(0.0) == 0.0              # no send under way: nothing read
    assert stall.update(0.1) == 0.1              # the wait begins (CPU wait 10.0 s so far)
    assert stall.update(2.0) == pytest.approx(0.5)   # 1.5 s of the 2 s: waiting for a CPU
    assert stall.update(3.0) == pytest.approx(1.5)   # then it had it and took nothing
    assert stall.update(0.0) == 0.0              # the send went through: a new wait starts anew
    assert stall.update(4.0) == 4.0              # from a new baseline (20.0)


def test_cpu_wait_reads_a_live_process_and_is_zero_for_none():
    from pneumatic_servo.rt.scheduling import cpu_wait
    mine = cpu_wait(os.getpid())
    assert math.isfinite(mine) and mine >= 0.0
    assert cpu_wait(2 ** 22 + 12345) == 0.0       # beyond pid_max: no such process


def test_what_a_real_time_thread_starts_runs_at_normal_priority():
    # a node's executor thread at SCHED_FIFO once handed it to every process spawned later
    # (a test's launches, a DVMPC compile that then held a core at real-time priority)
    from pneumatic_servo.rt.scheduling import set_realtime_priority
    seen: dict[str, object] = {}

    def real_time_thread():
        seen['set'] = set_realtime_priority(10)
        seen['self'] = os.sched_getscheduler(0)
        child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'])
        seen['child'] = os.sched_getscheduler(child.pid)
        child.kill()
        child.wait()
        inner = threading.Thread(target=lambda: seen.update(thread=os.sched_getscheduler(0)))
        inner.start()
        inner.join()

    worker = threading.Thread(target=real_time_thread)
    worker.start()
    worker.join()
    if seen['set'] != 'SCHED_FIFO 10':
        pytest.skip(f'no real-time priority here: {seen["set"]}')
    assert seen['self'] & ~os.SCHED_RESET_ON_FORK == os.SCHED_FIFO
    assert seen['child'] == os.SCHED_OTHER and seen['thread'] == os.SCHED_OTHER
    assert os.sched_getscheduler(0) == os.SCHED_OTHER   # and the test's own thread never was
