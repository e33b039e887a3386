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
The hardware watchdog, emulated by the sim backend's card: a dead loop or process ends safe.

The card's timer is independent of the loop: with a fake clock the test plays the card's own
counter (`SimCard.poll`) period by period; with the real clock the card's daemon thread, or,
for a killed process, a thread of this process that owns the card the child process feeds.
Waits for the card poll an event with a generous limit; nothing asserts how long things took.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time

from pneumatic_servo.hardware.config import load_rig
from pneumatic_servo.hardware.rig import Level, RigHardware
from pneumatic_servo.hardware.sim import SimBackend, SimCard
from pneumatic_servo.loop.control_loop import ControlLoop, Pacer
from pneumatic_servo.signals import Reference

FILL_BOTH = (True, False, True, False)
HOLD = (False, False, False, False)
WAIT_S = 30.0   # the most any wait below may take before the test gives up (a loaded CI)


def _wait_for(condition, what: str) -> None:
    stop = time.monotonic() + WAIT_S
    while not condition():
        assert time.monotonic() < stop, f'gave up waiting for {what}'
        time.sleep(1e-3)


class _FakeClock:
    def __init__(self) -> None:
        self.t = 50.0

    def __call__(self) -> float:
        return self.t


def _started_rig(backend_type: type = SimBackend):
    """Return the sim rig config, a fake clock, its backend and a started rig on that clock."""
    cfg = load_rig('rig_sim')
    clock = _FakeClock()
    backend = backend_type(cfg, clock=clock)
    rig = RigHardware(cfg, backend, clock=clock)
    rig.start()
    return cfg, clock, backend, rig


class _Constant:
    """Reference and controller of a loop that holds FILL_BOTH (the piston stays put)."""

    def reference(self, sample):
        return Reference(sample.t, 0.222, 0.0, 0.0)

    def step(self, sample, ref, truth=None):
        return FILL_BOTH

    def internals(self):
        return {}


def test_card_expires_one_timeout_after_the_last_feed_and_locks_the_lines() -> None:
    cfg, clock, backend, rig = _started_rig()
    for _ in range(5):   # the loop runs: every read feeds the card
        rig.read()
        rig.apply(FILL_BOTH)
        clock.t += cfg.dt
    assert backend.lines == FILL_BOTH and not backend.card.expired
    last_feed = backend.card.last_feed
    timeout = cfg.safety.hardware_watchdog_timeout
    while not backend.card.expired:   # the loop is dead: only the card's counter runs
        assert backend.lines == FILL_BOTH
        clock.t += cfg.dt
        backend.card.poll()
    assert backend.lines == HOLD
    assert timeout < backend.card.expired_at - last_feed <= timeout + cfg.dt + 1e-9
    backend.write(FILL_BOTH)   # locked: a late write does not reach the valves
    assert backend.lines == HOLD
    # the loop comes back: its first read finds the expiry and latches it
    rig.read()
    status = rig.status()
    assert status.fault == 'hardware_watchdog' and status.level is Level.ERROR
    assert 'watchdog timer expired' in status.message and status.values['outputs'] == '0000'
    rig.apply(FILL_BOTH)
    assert backend.lines == HOLD and rig.trip.fault.value == 'hardware_watchdog'
    ok, message = rig.reset_safety()   # only a reset clears the card ...
    assert ok, message
    assert not backend.card.expired and backend.lines == HOLD
    rig.read()
    rig.apply(FILL_BOTH)   # ... and a fresh command resumes
    assert backend.lines == FILL_BOTH and rig.trip is None
    rig.shutdown()


def test_the_software_trips_first_while_the_process_runs() -> None:
    """Check a stalled controller trips the 20 ms watchdog; the loop keeps feeding the card."""
    cfg, clock, backend, rig = _started_rig()
    rig.read()
    rig.apply(FILL_BOTH)
    for _ in range(200):   # 0.2 s without a command, four hardware timeouts
        clock.t += cfg.dt
        rig.read()
        rig.apply(None)
    assert rig.trip.fault.value == 'watchdog' and not backend.card.expired
    rig.shutdown()


def test_dead_loop_thread_ends_in_the_safe_state_through_the_card() -> None:
    cfg = load_rig('rig_sim')
    card = SimCard(time.monotonic, timer_period=1e-3)
    backend = SimBackend(cfg, card=card)
    rig = RigHardware(cfg, backend)
    rig.start()

    k = _Constant()
    loop = ControlLoop(rig, k, k, dt=cfg.dt, pacer=Pacer(cfg.dt))
    # the loop thread ends after 100 periods as a crashed one would: no shutdown, no safe write
    thread = threading.Thread(target=loop.run, args=(100,))
    thread.start()
    thread.join(WAIT_S)
    assert not thread.is_alive() and backend.lines in (FILL_BOTH, HOLD)
    _wait_for(lambda: card.expired, 'the card to expire')
    assert backend.lines == HOLD
    assert card.expired_at - card.last_feed > cfg.safety.hardware_watchdog_timeout
    status = rig.status()   # from another thread: it asks the card, says why, nothing escapes
    assert status.fault == 'hardware_watchdog' and status.values['hardware_watchdog'] == 'expired'
    assert rig.reset_safety()[0] and not card.expired
    rig.shutdown()


def _child_loop(card: SimCard) -> None:
    """Run the rig's loop in real time, feeding `card`, until killed."""
    cfg = load_rig('rig_sim')
    rig = RigHardware(cfg, SimBackend(cfg, card=card))
    rig.start()
    k = _Constant()
    ControlLoop(rig, k, k, dt=cfg.dt, pacer=Pacer(cfg.dt)).run()


def test_killed_process_ends_in_the_safe_state_through_the_card() -> None:
    cfg = load_rig('rig_sim')
    card = SimCard(time.monotonic)   # lives in shared memory: this process owns it
    child = multiprocessing.get_context('fork').Process(target=_child_loop, args=(card,),
                                                        daemon=True)
    child.start()
    try:
        card.start_timer(1e-3)   # the card's counter, in this process (started after the fork)
        _wait_for(lambda: (card.feeds > 100 and card.lines == FILL_BOTH)
                  or not child.is_alive(), 'the child to run')
        assert child.is_alive(), f'the child loop died first (exit code {child.exitcode})'
        assert not card.expired
        os.kill(child.pid, signal.SIGKILL)   # no finally, no shutdown, no safe write
        child.join(WAIT_S)
        assert child.exitcode == -signal.SIGKILL
        _wait_for(lambda: card.expired, 'the card to expire')
        assert card.lines == HOLD
        assert card.expired_at - card.last_feed > cfg.safety.hardware_watchdog_timeout
    finally:
        card.disarm()
        if child.is_alive():
            child.kill()


class _ChildStallingClock:
    """time.monotonic, but in a child process it hangs for good once `stall` is set."""

    def __init__(self) -> None:
        self.owner = os.getpid()
        self.stall = multiprocessing.get_context('fork').Event()
        self.stalled = multiprocessing.get_context('fork').Event()

    def __call__(self) -> float:
        if os.getpid() != self.owner and self.stall.is_set():
            self.stalled.set()
            threading.Event().wait()   # killed here, in the middle of a feed
        return time.monotonic()


def _child_feeds(card: SimCard) -> None:
    while True:
        card.feed()
        time.sleep(1e-4)


def test_a_process_killed_in_the_middle_of_a_feed_does_not_wedge_the_card() -> None:
    """Check the card expires and answers after its feeder died inside a feed (no lock held)."""
    clock = _ChildStallingClock()
    card = SimCard(clock)
    # 1 s, not the rig's 50 ms: a card that expired before the forked child's first feed (a
    # loaded CI machine) would refuse every feed, and the test would wait for feeds in vain
    card.arm(1.0, HOLD)
    child = multiprocessing.get_context('fork').Process(target=_child_feeds, args=(card,),
                                                        daemon=True)
    child.start()
    try:
        _wait_for(lambda: card.feeds > 10, 'the child to feed')
        clock.stall.set()
        assert clock.stalled.wait(WAIT_S), 'the child never entered the stalling feed'
        os.kill(child.pid, signal.SIGKILL)
        child.join(WAIT_S)
        assert child.exitcode == -signal.SIGKILL
        result: list[bool] = []
        reader = threading.Thread(target=lambda: result.append(card.expired or _expires(card)),
                                  daemon=True)
        reader.start()
        reader.join(WAIT_S)
        assert result == [True], 'reading the card hung or it never expired'
        assert card.lines == HOLD
    finally:
        card.disarm()
        if child.is_alive():
            child.kill()


def _expires(card: SimCard) -> bool:
    _wait_for(lambda: card.expired, 'the card to expire')
    return True


class _RefusingBackend(SimBackend):
    """A sim backend whose DO writes fail while the card's watchdog has expired (as DAQmx)."""

    def write(self, lines) -> None:
        if self.card.expired:
            raise OSError('DAQmx: watchdog timer expired; outputs locked')
        super().write(lines)


def test_shutdown_after_an_unnoticed_expiry_reports_the_card_safe() -> None:
    cfg, clock, backend, rig = _started_rig(_RefusingBackend)
    rig.read()
    rig.apply(FILL_BOTH)
    clock.t += 1.0   # the loop stalled for a second; nobody read the card since
    rig.shutdown()   # writes nothing to the locked card: its lines are already safe
    status = rig.status()
    assert backend.lines == HOLD and status.values['outputs_confirmed'] is True
    assert status.values['exceptions'] == 0 and status.fault == 'shutdown'


def test_the_simulated_backend_keeps_only_its_last_output_changes():
    from pneumatic_servo.hardware.sim import LINE_CHANGES_KEPT
    backend = SimBackend(load_rig('rig_sim'))
    pattern = [(True, False, False, True), (False, True, True, False)]
    for k in range(LINE_CHANGES_KEPT + 10):        # every write a change
        backend.write(pattern[k % 2])
    assert len(backend.line_changes) == LINE_CHANGES_KEPT   # bounded: no growth in a soak
    assert backend.line_changes[-1][2] == pattern[(LINE_CHANGES_KEPT + 9) % 2]
