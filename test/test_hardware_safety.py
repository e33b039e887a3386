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
Fault injection through the sim backend: every fault reaches the safe state in time.

For each fault: the outputs are safe by the end of the call that detected it (within one
sample), the status names the cause, no exception escapes, the trip latches after the cause is
gone, and normal operation resumes only after reset and a fresh command. The loop runs on a
fake steady clock advanced by one period per cycle, so no test sleeps.
"""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Callable, Optional

import pytest

from pneumatic_servo.hardware.config import load_rig, RigConfig, SAFE_STATES, SimConfig
from pneumatic_servo.hardware.rig import hardware_status_to_fields, Level, RigHardware
from pneumatic_servo.hardware.safety import command_direction
from pneumatic_servo.hardware.sim import SimBackend
from pneumatic_servo.signals import Sample, ValveCommand

FILL_BOTH: ValveCommand = (True, False, True, False)   # direction 0: Aa = Ab, piston stays
PUSH_B: ValveCommand = (True, False, False, True)      # fill A + vent B: towards +y
PUSH_A: ValveCommand = (False, True, True, False)      # vent A + fill B: towards -y
HOLD = SAFE_STATES['hold']
VENT = SAFE_STATES['vent']


class FakeClock:
    """A steady clock the test advances by hand."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class Rig:
    """Loop + sim backend + fake clock, one `cycle()` per sampling period."""

    def __init__(self, cfg: Optional[RigConfig] = None) -> None:
        self.cfg = cfg or load_rig('rig_sim')
        self.clock = FakeClock()
        self.backend = SimBackend(self.cfg, clock=self.clock)
        self.loop = RigHardware(self.cfg, self.backend, clock=self.clock)
        self.loop.start()
        self.safe = self.cfg.safety.safe_state

    def cycle(self, u: Optional[ValveCommand]) -> Sample:
        """read(), then apply(u) at the same clock time, then one period passes."""
        s = self.loop.read()
        self.loop.apply(u)
        self.clock.t += self.cfg.dt
        return s

    def run_until_trip(self, u: Optional[ValveCommand], limit: int) -> int:
        """Cycle until a trip; return how many cycles that took; assert safe in that cycle."""
        for n in range(1, limit + 1):
            s = self.loop.read()
            if self.loop.trip is not None:
                assert self.backend.lines == self.safe, 'safe state not written by read()'
            self.loop.apply(u)
            if self.loop.trip is not None:
                assert self.backend.lines == self.safe, 'safe state not written by apply()'
                assert isinstance(s, Sample)
                return n
            self.clock.t += self.cfg.dt
        raise AssertionError(f'no trip within {limit} cycles')


def _warm(rig: Rig, n: int = 5) -> None:
    for _ in range(n):
        rig.cycle(FILL_BOTH)
    assert rig.backend.lines == FILL_BOTH
    assert rig.loop.status().level is Level.OK


# (name, injection, clear, command sent while faulty, fault id, text in the message, cycles)
CASES: list[tuple[str, Callable[[SimBackend], None], Callable[[SimBackend], None],
                  Optional[ValveCommand], str, str, int]] = [
    ('nan_pressure', lambda b: b.inject_volts('chamber_b', math.nan), SimBackend.clear_faults,
     FILL_BOTH, 'sensor_nan', 'chamber_b', 1),
    ('nan_encoder', SimBackend.inject_encoder_nan, SimBackend.clear_faults, FILL_BOTH,
     'sensor_nan', 'encoder', 1),
    ('volts_low', lambda b: b.inject_volts('chamber_a', 0.05), SimBackend.clear_faults,
     FILL_BOTH, 'sensor_range', 'chamber_a', 1),
    ('volts_high', lambda b: b.inject_volts('supply', 4.9), SimBackend.clear_faults, FILL_BOTH,
     'sensor_range', 'supply', 1),
    ('encoder_jump', lambda b: b.inject_encoder_jump(600), lambda b: None, FILL_BOTH,
     'encoder_jump', 'encoder moved', 1),
    ('supply_drop', lambda b: b.inject_supply_drop(4.0e5), SimBackend.clear_faults, FILL_BOTH,
     'supply_low', 'supply pressure', 1),
    ('read_exception', lambda b: b.inject_read_error(OSError('DAQ read timed out')),
     SimBackend.clear_faults, FILL_BOTH, 'exception', 'DAQ read timed out', 1),
    # watchdog: 20 ms period at 1 kHz -> the first check with a command age > 20 ms, i.e. the
    # 21st cycle without a command (clock advanced 21 periods past the last command)
    ('watchdog', lambda b: None, lambda b: None, None, 'watchdog', 'no valve command', 21),
]


@pytest.mark.parametrize('name, inject, clear, during, fault, text, cycles', CASES,
                         ids=[c[0] for c in CASES])
def test_fault_reaches_safe_state_latches_and_resets(name, inject, clear, during, fault, text,
                                                     cycles) -> None:
    rig = Rig()
    _warm(rig)
    inject(rig.backend)
    n = rig.run_until_trip(during, limit=cycles + 5)
    assert n == cycles
    status = rig.loop.status()
    assert status.level is Level.ERROR
    assert status.fault == fault
    assert text in status.message
    assert status.values['outputs_confirmed'] is True
    # latched: a faulty and then a healthy rig keeps the safe state while commands arrive
    rig.clock.t += rig.cfg.dt
    for _ in range(3):
        rig.cycle(FILL_BOTH)
        assert rig.backend.lines == rig.safe
    clear(rig.backend)
    for _ in range(3):
        rig.cycle(FILL_BOTH)
        assert rig.backend.lines == rig.safe
    assert rig.loop.status().fault == fault
    ok, message = rig.loop.reset_safety()
    assert ok, message
    # reset alone does not re-apply anything: the next fresh command does
    rig.loop.read()
    assert rig.backend.lines == rig.safe
    rig.loop.apply(FILL_BOTH)
    assert rig.backend.lines == FILL_BOTH
    rig.clock.t += rig.cfg.dt
    rig.cycle(FILL_BOTH)
    assert rig.loop.trip is None
    # a failed read leaves a two-period gap between good samples: reported as a timing overrun
    assert rig.loop.status().level is (Level.WARN if name == 'read_exception' else Level.OK)


def test_watchdog_holds_the_last_command_until_the_period_expires() -> None:
    rig = Rig()
    _warm(rig)
    for _ in range(20):  # up to 20 ms without a command: the last command is held
        rig.cycle(None)
        assert rig.backend.lines == FILL_BOTH
    rig.cycle(None)
    assert rig.backend.lines == HOLD
    assert rig.loop.trip.fault.value == 'watchdog'
    assert rig.loop.trip.values['command_age_s'] == pytest.approx(0.021)


def test_watchdog_runs_from_read_alone() -> None:
    """Check that a node calling apply() only when commands arrive is still watched."""
    rig = Rig()
    _warm(rig)
    for _ in range(21):
        rig.loop.read()
        rig.clock.t += rig.cfg.dt
    rig.loop.read()
    assert rig.loop.trip is not None and rig.loop.trip.fault.value == 'watchdog'
    assert rig.backend.lines == HOLD


def test_encoder_jump_within_physical_speed_is_accepted() -> None:
    # 400 counts = 4 mm in 1 ms = 4 m/s < max_speed 5 m/s: possible, no trip
    rig = Rig()
    _warm(rig)
    rig.backend.inject_encoder_jump(400)
    for _ in range(5):
        rig.cycle(FILL_BOTH)
    assert rig.loop.trip is None


def test_reset_is_refused_while_the_cause_persists() -> None:
    rig = Rig()
    _warm(rig)
    rig.backend.inject_supply_drop(3.0e5)
    rig.cycle(FILL_BOTH)
    ok, message = rig.loop.reset_safety()
    assert not ok and 'supply pressure' in message
    assert rig.loop.trip.fault.value == 'supply_low'
    rig.backend.clear_faults()
    rig.cycle(FILL_BOTH)
    assert rig.loop.reset_safety()[0]


def test_idle_until_the_first_command() -> None:
    rig = Rig()
    for _ in range(50):  # no command yet: safe outputs, no watchdog trip, status OK
        rig.cycle(None)
    assert rig.backend.lines == HOLD
    assert rig.loop.trip is None
    status = rig.loop.status()
    assert status.level is Level.OK and 'idle' in status.message


def test_command_direction_matches_the_modes() -> None:
    assert command_direction(PUSH_B) == 1
    assert command_direction((True, False, False, False)) == 1   # fill A only
    assert command_direction((False, False, False, True)) == 1   # vent B only
    assert command_direction(PUSH_A) == -1
    assert command_direction((False, True, False, False)) == -1  # vent A only
    assert command_direction((False, False, True, False)) == -1  # fill B only
    assert command_direction(HOLD) == 0
    assert command_direction(VENT) == 0
    assert command_direction(FILL_BOTH) == 0


def _near_b_end(gap: float) -> RigConfig:
    """Return the sim rig with the piston starting `gap` below the chamber-B end."""
    cfg = load_rig('rig_sim')
    start = cfg.safety.y_max - gap
    return dataclasses.replace(cfg, sim=SimConfig(initial_position=start, seed=0))


def test_soft_limit_refuses_a_command_towards_the_near_end() -> None:
    rig = Rig(_near_b_end(0.010))  # 10 mm from the end, inside the 25 mm soft limit
    rig.cycle(None)
    rig.loop.apply(PUSH_B)
    assert rig.backend.lines == HOLD
    status = rig.loop.status()
    assert status.fault == 'soft_limit' and 'chamber-B end' in status.message


def test_soft_limit_allows_moving_away_and_holding() -> None:
    rig = Rig(_near_b_end(0.010))
    for u in (FILL_BOTH, PUSH_A, PUSH_A):
        rig.cycle(u)
        assert rig.backend.lines == u
    assert rig.loop.trip is None


def test_soft_limit_trips_within_one_sample_of_entering_while_commanded() -> None:
    rig = Rig(_near_b_end(0.027))  # 2 mm outside the soft-limit zone
    high = rig.cfg.safety.y_max - rig.cfg.safety.soft_limit
    ys = []
    for _ in range(2000):
        ys.append(rig.loop.read().y)
        if rig.loop.trip is not None:
            break
        rig.loop.apply(PUSH_B)
        rig.clock.t += rig.cfg.dt
    assert rig.loop.trip is not None and rig.loop.trip.fault.value == 'soft_limit'
    assert rig.backend.lines == HOLD
    assert ys[-1] >= high > ys[-2]  # the first sample inside the zone tripped it


def test_write_failure_reports_unconfirmed_outputs_and_retries() -> None:
    rig = Rig()
    _warm(rig)
    rig.backend.inject_write_error(OSError('DO write failed'))
    rig.cycle(PUSH_A)  # apply() raises inside, is caught; the safe write fails too
    status = rig.loop.status()
    assert status.level is Level.ERROR and status.fault == 'exception'
    assert 'NOT confirmed' in status.message and 'DO write failed' in status.message
    assert status.values['outputs_confirmed'] is False
    rig.backend.clear_faults()
    rig.loop.read()  # the next cycle retries the safe write
    assert rig.backend.lines == HOLD
    assert rig.loop.status().values['outputs_confirmed'] is True


def test_malformed_command_and_node_exceptions_trip() -> None:
    rig = Rig()
    _warm(rig)
    rig.loop.apply((True, False, True))  # type: ignore[arg-type]
    assert rig.backend.lines == HOLD and rig.loop.trip.fault.value == 'exception'
    assert rig.loop.reset_safety()[0]
    rig.cycle(FILL_BOTH)
    rig.loop.report_exception(RuntimeError('publisher died'), 'node')
    assert rig.backend.lines == HOLD
    assert 'publisher died' in rig.loop.status().message


def test_vent_safe_state_opens_v2_and_v4() -> None:
    cfg = load_rig('rig_sim')
    cfg = dataclasses.replace(cfg, safety=dataclasses.replace(
        cfg.safety, safe_state_name='vent', safe_state=VENT))
    rig = Rig(cfg)
    assert rig.backend.lines == VENT  # also the idle state
    _warm(rig)
    rig.backend.inject_volts('chamber_a', math.nan)
    rig.cycle(FILL_BOTH)
    assert rig.backend.lines == VENT


def test_shutdown_writes_the_safe_state_and_cannot_be_reset() -> None:
    rig = Rig()
    _warm(rig)
    rig.loop.shutdown()
    assert rig.backend.lines == HOLD
    status = rig.loop.status()
    assert status.fault == 'shutdown' and status.level is Level.WARN
    assert rig.loop.reset_safety()[0] is False
    s = rig.loop.read()  # no exception after shutdown, no hardware access
    assert math.isnan(s.y)
    assert rig.loop.apply(FILL_BOTH) == HOLD
    rig.loop.shutdown()  # idempotent


def test_shutdown_after_a_fault_keeps_the_cause_and_is_safe() -> None:
    rig = Rig()
    _warm(rig)
    rig.backend.inject_read_error(OSError('cable'))
    rig.cycle(FILL_BOTH)
    rig.loop.shutdown()
    assert rig.backend.lines == HOLD
    assert 'cable' in rig.loop.status().message


def test_status_fields_are_plain_diagnostic_data() -> None:
    rig = Rig()
    _warm(rig)
    rig.backend.inject_supply_drop(2.0e5)
    rig.cycle(FILL_BOTH)
    fields = hardware_status_to_fields(rig.loop.status())
    assert fields['level'] == 2 and fields['name'] == 'pneumatic_servo/daq'
    assert 'supply_low' in fields['message']
    values = dict(fields['values'])
    assert all(isinstance(v, str) for v in values.values())
    assert values['fault'] == 'supply_low' and values['outputs'] == '0000'
    assert float(values['supply_pa']) == pytest.approx(2.0e5, rel=1e-9)


def test_encode_diagnostics_builds_one_status_per_report() -> None:
    import types

    from pneumatic_servo.wire.interface import encode_diagnostics, MessageSet

    def cls(**kwargs):
        return types.SimpleNamespace(**kwargs)

    m = MessageSet(Time=cls, Header=cls, DynamicJointState=cls, InterfaceValue=cls,
                   DiagnosticArray=cls, DiagnosticStatus=cls, KeyValue=cls, Clock=cls,
                   float_array=list, byte=lambda value: bytes([value]))
    rig = Rig()
    _warm(rig)
    rig.backend.inject_volts('chamber_a', 0.0)
    rig.cycle(FILL_BOTH)
    msg = encode_diagnostics(m, 2.5, [hardware_status_to_fields(rig.loop.status())])
    assert msg.header.stamp.sec == 2 and msg.header.stamp.nanosec == 500_000_000
    (status,) = msg.status
    assert status.level == b'\x02' and status.hardware_id == 'sim:hfc'
    assert status.message.startswith('sensor_range: chamber_a sensor reads 0 V')
    assert {kv.key: kv.value for kv in status.values}['chamber_a_volts'] == '0.0'


# -- encoder plausibility ---------------------------------------------------------------------

@pytest.mark.parametrize('offset, words', [
    (-30000, ['-0.078', 'outside the stroke']),   # zeroed 0.3 m off: reads 0.222 - 0.3 m
    (-72200, ['-0.5', 'outside the stroke']),     # reads -0.5 m
    (41000, ['0.632', 'outside the stroke']),     # 10 mm beyond the chamber-B end
])
def test_start_up_reading_outside_the_stroke_trips_and_refuses_commands(offset, words) -> None:
    rig = Rig()
    rig.backend.inject_encoder_jump(offset)   # before the first read
    rig.cycle(PUSH_B)
    status = rig.loop.status()
    assert status.fault == 'encoder_range' and status.level is Level.ERROR
    assert all(w in status.message for w in words), status.message
    for _ in range(100):   # the push towards B is never applied
        rig.cycle(PUSH_B)
        assert rig.backend.lines == HOLD
    ok, message = rig.loop.reset_safety()
    assert not ok and 'outside the stroke' in message
    rig.backend.clear_faults()   # re-zeroed
    rig.cycle(None)
    assert rig.loop.reset_safety()[0]
    rig.cycle(FILL_BOTH)
    assert rig.backend.lines == FILL_BOTH


def test_reading_drifting_out_of_the_stroke_trips_at_the_first_sample_outside() -> None:
    rig = Rig()
    _warm(rig)
    low = rig.cfg.safety.y_min - rig.cfg.safety.stroke_margin
    ys = []
    for _ in range(3000):   # lost counts at 1 m/s: slower than an encoder jump
        rig.backend.inject_encoder_jump(-100)
        ys.append(rig.cycle(FILL_BOTH).y)
        if rig.loop.trip is not None:
            break
    assert rig.loop.trip.fault.value == 'encoder_range'
    assert ys[-1] < low <= ys[-2] and rig.backend.lines == HOLD


def _push_b_until_trip(rig: Rig, limit: int = 3000) -> tuple[list[Sample], list[float]]:
    samples, truths = [], []
    for _ in range(limit):
        samples.append(rig.cycle(PUSH_B))
        truths.append(rig.backend.truth.y)
        if rig.loop.trip is not None:
            return samples, truths
    raise AssertionError('no trip')


def _force(rig: Rig, s: Sample) -> float:
    c = rig.cfg.safety
    return s.pa * c.area_a - s.pb * c.area_b - c.p0 * (c.area_a - c.area_b)


def test_frozen_encoder_under_a_driving_force_trips_stall_before_the_end_stop() -> None:
    rig = Rig()
    for _ in range(10):
        rig.cycle(FILL_BOTH)
    rig.backend.inject_encoder_freeze()   # from sample 10 on: a broken cable
    samples, truths = _push_b_until_trip(rig)
    status = rig.loop.status()
    assert status.fault == 'encoder_stall' and 'frozen encoder' in status.message
    assert rig.backend.lines == HOLD
    # bound: stall_time (+ one period) after the force first exceeded stall_force
    first = next(i for i, s in enumerate(samples) if _force(rig, s) > rig.cfg.safety.stall_force)
    elapsed = (len(samples) - 1 - first) * rig.cfg.dt
    assert rig.cfg.safety.stall_time < elapsed <= rig.cfg.safety.stall_time + rig.cfg.dt + 1e-9
    # the piston moved (the encoder did not) and stopped well short of the end stop
    assert truths[-1] - truths[0] > 0.005
    assert truths[-1] < rig.cfg.safety.y_max - rig.cfg.safety.soft_limit
    ok, message = rig.loop.reset_safety()   # the cause is an event: reset, but the next push
    assert ok, message                      # with the frozen encoder trips again
    _push_b_until_trip(rig)
    assert rig.loop.trip.fault.value == 'encoder_stall'


def test_moving_encoder_under_the_same_push_is_no_stall() -> None:
    rig = Rig()   # the reference run: the soft limit, not the stall check, trips
    samples, _ = _push_b_until_trip(rig)
    assert rig.loop.trip.fault.value == 'soft_limit'
    assert len(samples) == 607


def test_frozen_encoder_without_a_driving_force_does_not_trip() -> None:
    rig = Rig()
    rig.backend.inject_encoder_freeze()
    for _ in range(500):   # both chambers filled: direction 0, no drive
        rig.cycle(FILL_BOTH)
    assert rig.loop.trip is None


def test_encoder_zeroed_off_by_less_than_the_stroke_is_caught_on_the_end_stop() -> None:
    rig = Rig()
    rig.backend.inject_encoder_jump(-10000)   # reads 0.1 m short: inside the stroke at start
    samples, truths = _push_b_until_trip(rig)
    assert rig.loop.trip.fault.value == 'encoder_stall'
    assert truths[-1] == pytest.approx(rig.cfg.safety.y_max, abs=1e-3)   # on the end stop
    assert samples[-1].y == pytest.approx(truths[-1] - 0.1, abs=1e-4)
    assert rig.backend.lines == HOLD


# -- one clock --------------------------------------------------------------------------------

def test_nan_sample_timestamp_trips_and_reset_waits_for_good_ones() -> None:
    rig = Rig()
    _warm(rig)
    rig.backend.inject_timestamp(math.nan)
    rig.cycle(FILL_BOTH)
    assert rig.loop.status().fault == 'timestamp' and rig.backend.lines == HOLD
    ok, message = rig.loop.reset_safety()
    assert not ok and 'NaN' in message
    rig.backend.clear_faults()
    rig.cycle(None)
    assert rig.loop.reset_safety()[0]
    rig.cycle(FILL_BOTH)
    assert rig.backend.lines == FILL_BOTH and rig.loop.trip is None


def test_repeated_sample_timestamp_trips() -> None:
    rig = Rig()
    _warm(rig)
    rig.backend.inject_timestamp(0.0042)   # every sample from now on at the same time
    rig.cycle(FILL_BOTH)
    rig.cycle(FILL_BOTH)
    status = rig.loop.status()
    assert status.fault == 'timestamp' and 'does not increase' in status.message
    assert rig.backend.lines == HOLD


@pytest.mark.parametrize('reading', [99.0, math.nan, 'raise'])
def test_rig_clock_that_runs_backwards_reads_nan_or_fails_trips(reading) -> None:
    rig = Rig()
    _warm(rig)
    good = rig.clock.t

    def broken() -> float:
        if reading == 'raise':
            raise OSError('clock_gettime failed')
        return reading

    rig.loop._clock = broken   # the rig's own clock breaks
    rig.loop.read()
    rig.loop.apply(FILL_BOTH)
    status = rig.loop.status()   # nothing escapes
    assert status.fault == 'clock' and rig.backend.lines == HOLD
    assert status.values['trip_time_s'] == good
    rig.loop._clock = rig.clock
    rig.cycle(None)
    assert rig.loop.reset_safety()[0]


def test_watchdog_uses_the_rig_clock_whatever_the_caller_runs_on() -> None:
    """Check the issue's time.time() caller: apply() takes no time, the rig clock decides."""
    rig = Rig()
    _warm(rig)
    with pytest.raises(TypeError):
        rig.loop.apply(FILL_BOTH, 1.8e9)  # type: ignore[call-arg]
    n = rig.run_until_trip(None, limit=30)
    assert n == 21 and rig.loop.trip.fault.value == 'watchdog'
    assert 0.02 < rig.loop.trip.values['command_age_s'] <= 0.0215


# -- overruns ---------------------------------------------------------------------------------

def test_consecutive_overruns_trip_loop_overrun_and_isolated_ones_do_not() -> None:
    rig = Rig()
    _warm(rig)
    n = rig.cfg.safety.max_overruns
    for _ in range(3):   # n - 1 late periods, then a punctual one: never n in a row
        for _ in range(n - 1):
            rig.cycle(FILL_BOTH)
            rig.clock.t += rig.cfg.dt   # this period took two
        rig.cycle(FILL_BOTH)
    rig.cycle(FILL_BOTH)
    assert rig.loop.trip is None and rig.backend.lines == FILL_BOTH
    status = rig.loop.status()   # the isolated late periods warn, with their count
    assert status.level is Level.WARN and status.fault is None
    assert re.fullmatch(rf'{3 * (n - 1)} of the last \d+ periods overran 1.5 x 0.001 s',
                        status.message), status.message
    for k in range(1, n + 1):
        rig.cycle(FILL_BOTH)
        rig.clock.t += rig.cfg.dt
        if k < n:
            assert rig.loop.trip is None
    rig.loop.read()   # the n-th late period ends at this read
    status = rig.loop.status()
    assert status.fault == 'loop_overrun' and f'{n} consecutive' in status.message
    assert rig.backend.lines == HOLD
    assert rig.loop.reset_safety()[0]
    rig.cycle(FILL_BOTH)
    assert rig.loop.trip is None and rig.backend.lines == FILL_BOTH


def test_control_loop_with_a_controller_that_cannot_keep_up_trips_loop_overrun() -> None:
    from pneumatic_servo.loop.control_loop import ControlLoop
    from pneumatic_servo.signals import Reference

    rig = Rig()

    class Slow:
        """A controller whose update takes two periods of the (fake) clock."""

        def step(self, sample, ref, truth=None):
            rig.clock.t += 2 * rig.cfg.dt
            return FILL_BOTH

        def internals(self):
            return {}

    class Hold:
        def reference(self, sample):
            return Reference(sample.t, 0.222, 0.0, 0.0)

    loop = ControlLoop(rig.loop, Hold(), Slow(), dt=rig.cfg.dt, clock=rig.clock)
    loop.run(rig.cfg.safety.max_overruns + 5)
    assert rig.loop.trip.fault.value == 'loop_overrun'
    assert loop.stats().consecutive_overruns >= rig.cfg.safety.max_overruns
    assert rig.backend.lines == HOLD


# -- status never raises ----------------------------------------------------------------------

class _BadIdBackend(SimBackend):
    broken = False

    @property
    def hardware_id(self) -> str:
        if self.broken:
            return str(1 / 0)
        return 'sim:ok'


def test_a_raising_status_field_is_reported_and_trips() -> None:
    rig = Rig()
    rig.backend = _BadIdBackend(rig.cfg, clock=rig.clock)
    rig.loop = RigHardware(rig.cfg, rig.backend, clock=rig.clock)
    rig.loop.start()
    _warm(rig)
    rig.backend.broken = True
    status = rig.loop.status()   # no ZeroDivisionError escapes
    assert status.level is Level.ERROR and status.fault == 'exception'
    assert 'hardware_id' in status.message and 'ZeroDivisionError' in status.message
    assert 'ZeroDivisionError' in status.values['failed_fields']
    assert rig.backend.lines == HOLD
    for _ in range(3):
        rig.cycle(FILL_BOTH)
        assert rig.backend.lines == HOLD
    rig.backend.broken = False
    assert rig.loop.reset_safety()[0]
    rig.cycle(FILL_BOTH)
    assert rig.backend.lines == FILL_BOTH and rig.loop.status().level is Level.OK


@pytest.mark.parametrize('name', ['smc3', 'smc7', 'smci3', 'smci7'])
def test_closed_loop_multistep_through_the_rig_trips_nothing(name: str) -> None:
    """Check the new checks leave a working controller alone: the HFC multistep, 4 s."""
    from pneumatic_servo.control.registry import make_controller
    from pneumatic_servo.experiment.trajectories import make_trajectory
    from pneumatic_servo.loop.control_loop import ArrayReference, ControlLoop

    rig = Rig()
    cyl = rig.cfg.cylinder
    controller = make_controller(name, cyl)
    controller.reset()
    trajectory = make_trajectory('multistep', cyl)
    assert trajectory.initial_position == rig.cfg.sim.initial_position

    class Adapter:
        def step(self, sample, ref, truth=None):
            return controller.step(sample, ref)

        def internals(self):
            return {}

    errors: list[float] = []

    class Tick:
        """Advance the rig's fake clock one period per loop period; keep the tracking error."""

        def record(self, sample, ref, command, internals, truth):
            rig.clock.t += rig.cfg.dt
            errors.append(abs(ref.y - sample.y))

    reference = ArrayReference(trajectory.sample_arrays(cyl.dt))
    loop = ControlLoop(rig.loop, reference, Adapter(), [Tick()], dt=cyl.dt, clock=rig.clock)
    loop.run(len(reference))
    assert rig.loop.trip is None, rig.loop.status().message
    assert rig.loop.status().level is Level.OK
    assert max(errors[-200:]) < 0.005   # it did track: within 5 mm at the end of the last step


# -- homing -----------------------------------------------------------------------------------

def _homing_rig(start: float = 0.222, **homing) -> Rig:
    cfg = load_rig('rig_sim')
    settings = dataclasses.replace(cfg.safety.homing, required=True, **homing)
    return Rig(dataclasses.replace(cfg, sim=SimConfig(initial_position=start, seed=0),
                                   safety=dataclasses.replace(cfg.safety, homing=settings)))


def _home(rig: Rig, limit: int = 30000) -> list[float]:
    """Cycle with no command until the homing ends; return the true speeds on the way."""
    ok, message = rig.loop.home()
    assert ok, message
    speeds = []
    for _ in range(limit):
        rig.cycle(None)
        speeds.append(abs(rig.backend.truth.v))
        if not rig.loop.status().message.startswith('homing towards'):
            return speeds
    raise AssertionError('homing did not end')


@pytest.mark.parametrize('end', ['a', 'b'])
def test_homing_finds_the_end_stop_and_sets_the_zero(end: str) -> None:
    rig = _homing_rig(end=end)
    rig.backend.inject_encoder_jump(-30000)   # the counter started 0.3 m off
    for _ in range(20):   # required: no command is accepted, and the count is no position
        rig.cycle(PUSH_B)
        assert rig.backend.lines == HOLD
    status = rig.loop.status()
    assert status.level is Level.WARN and 'not homed' in status.message
    assert rig.loop.trip is None   # reads -0.078 m: not checked against the stroke yet
    speeds = _home(rig)
    status = rig.loop.status()
    assert rig.loop.trip is None and f'homed on end {end}' in status.values['homing']
    stop = rig.cfg.safety.y_min if end == 'a' else rig.cfg.safety.y_max
    assert rig.backend.truth.y == pytest.approx(stop, abs=1e-6)   # it is on the stop
    s = rig.cycle(None)
    assert s.y == pytest.approx(rig.backend.truth.y, abs=1.5e-5)   # and reads it, +- 1 count
    # slow: the approach stays well under the 0.5 m/s of a full push from the same start
    assert max(speeds) < 4 * rig.cfg.safety.homing.speed
    rig.cycle(FILL_BOTH)   # now commands are accepted
    assert rig.backend.lines == FILL_BOTH and rig.loop.status().level is Level.OK


def test_homing_with_a_frozen_encoder_fails_safe() -> None:
    rig = _homing_rig()
    rig.cycle(None)
    rig.backend.inject_encoder_freeze()
    _home(rig)
    status = rig.loop.status()
    assert status.fault == 'homing' and 'frozen encoder' in status.message
    assert rig.backend.lines == HOLD and 'not homed' not in status.message
    assert rig.loop.reset_safety()[0]
    rig.cycle(FILL_BOTH)
    assert rig.backend.lines == HOLD   # still not homed: commands are refused


def test_homing_that_finds_no_stop_in_time_fails_safe() -> None:
    rig = _homing_rig(timeout=0.5)   # 0.2 m to go at 0.05 m/s: 4 s needed
    _home(rig)
    status = rig.loop.status()
    assert status.fault == 'homing' and 'no end stop found within 0.5 s' in status.message
    assert rig.backend.lines == HOLD


def test_homing_clears_a_wrong_zero() -> None:
    rig = Rig()   # rig_sim trusts its configured zero: a counter 0.3 m off trips at once
    rig.backend.inject_encoder_jump(-30000)
    rig.cycle(PUSH_B)
    assert rig.loop.trip.fault.value == 'encoder_range'
    assert not rig.loop.reset_safety()[0]
    _home(rig)   # allowed for this one fault: it is what homing fixes
    assert rig.loop.trip is None and rig.backend.truth.y == pytest.approx(rig.cfg.safety.y_min)
    s = rig.cycle(FILL_BOTH)
    assert s.y == pytest.approx(rig.backend.truth.y, abs=1.5e-5)
    assert rig.backend.lines == FILL_BOTH


def test_homing_is_refused_while_a_fault_is_latched() -> None:
    rig = _homing_rig()
    rig.backend.inject_supply_drop(3.0e5)
    rig.cycle(None)
    ok, message = rig.loop.home()
    assert not ok and 'supply_low' in message
    assert rig.backend.lines == HOLD


def test_failed_optional_homing_keeps_the_configured_zero() -> None:
    rig = Rig()   # rig_sim: homing not required, the configured zero is trusted
    rig.cycle(None)
    rig.backend.inject_encoder_freeze()
    _home(rig)
    assert rig.loop.trip.fault.value == 'homing'
    rig.backend.clear_faults()
    rig.cycle(None)
    assert rig.loop.reset_safety()[0]
    rig.cycle(FILL_BOTH)
    assert rig.backend.lines == FILL_BOTH   # commands accepted on the configured zero
