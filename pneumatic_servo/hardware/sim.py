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
The plant model behind the hardware-level interface: counts and volts out, lines in.

The measured sample of `pneumatic_servo.model.plant.Plant` is turned into encoder counts and
sensor volts with the inverse of the rig config's calibration, so the loop's scaling and safety
run exactly as on the DAQ. Each `read()` after the first advances the plant by one period with
the lines last written, as a DAQ's outputs hold between samples. Fault-injection hooks let the
tests break the measurement chain or the backend on purpose.

The valve lines live on an emulated card, `SimCard`, with the watchdog timer of an NI X-series
card: armed with a timeout and a safe state, it drives the lines to the safe state once not
fed for the timeout, and keeps them there until cleared. Its state is in shared memory, so a
card made in one process keeps timing out after the process that fed it was killed; its own
daemon thread (`timer_period`) or any reader of its lines makes it expire, never the loop.
"""

from __future__ import annotations

from collections import deque
import math
import multiprocessing
import threading
import time
from typing import Callable, Optional

from pneumatic_servo.hardware.base import HardwareBackend, RawSample, SENSORS
from pneumatic_servo.hardware.config import RigConfig
from pneumatic_servo.model.plant import Plant
from pneumatic_servo.signals import ALL_CLOSED, Truth, ValveCommand


#: Output changes the simulated backend keeps (for benchmarks/daq_loop.py's latencies).
LINE_CHANGES_KEPT = 4096

# Slots of the card's shared state (doubles); the safe state and the lines are bit masks.
_ARMED, _TIMEOUT, _FED, _EXPIRED, _EXPIRED_AT, _FEEDS, _SAFE, _LINES = range(8)


def _mask(lines: ValveCommand) -> float:
    return float(sum(1 << i for i, x in enumerate(lines) if x))


def _lines(mask: float) -> ValveCommand:
    m = int(mask)
    return tuple(bool(m >> i & 1) for i in range(4))  # type: ignore[return-value]


class SimCard:
    """
    The emulated DO lines and watchdog timer of a DAQ card, shareable with a child process.

    `clock` must be a steady clock common to every process using the card (time.monotonic is
    system-wide) or a test's fake clock; `timer_period` [s] starts a daemon thread on arming
    that checks the timer that often (None: it expires when its lines are next read).

    The shared state takes no lock: a process killed while it feeds or writes must not wedge
    the card (a lock it held would stay held, and every later reader would wait forever, where
    a real card's counter runs on regardless). Each slot is one aligned double, written whole
    (the four lines as one bit mask, so no reader sees half a command), and every writer
    orders its slots for a reader that sees stores in order (x86-64; this is an emulation for
    tests, not a rig driver): the expiry time before the expiry flag, the lines read the flag
    first. Races end on the safe side, as at a real card's timeout edge: a feed racing the
    expiry may report success once (the next read finds the expiry), and a check racing a
    reset may expire the card once more.
    """

    def __init__(self, clock: Callable[[], float] = time.monotonic,
                 timer_period: Optional[float] = None) -> None:
        self._clock = clock
        self._state = multiprocessing.RawArray('d', 8)
        self._timer_period = timer_period
        self._stop = threading.Event()

    def __getstate__(self) -> dict:
        """Pickle for a spawned child: the shared state and the clock, not the timer thread."""
        return {'clock': self._clock, 'state': self._state, 'timer_period': self._timer_period}

    def __setstate__(self, state: dict) -> None:
        """Attach to the shared state in the child process."""
        self._clock, self._state = state['clock'], state['state']
        self._timer_period = state['timer_period']
        self._stop = threading.Event()

    def _get(self, slot: int) -> float:
        return self._state[slot]

    def poll(self) -> None:
        """Check the timer now (what the card's own counter does continuously)."""
        st = self._state
        if st[_ARMED] and not st[_EXPIRED]:
            now = self._clock()
            if now - st[_FED] > st[_TIMEOUT]:
                st[_EXPIRED_AT] = now
                st[_EXPIRED] = 1.0

    @property
    def lines(self) -> ValveCommand:
        """Return the lines as driven: the safe state once the timer expired."""
        self.poll()
        st = self._state
        return _lines(st[_SAFE] if st[_EXPIRED] else st[_LINES])

    def write(self, lines: ValveCommand) -> None:
        """Drive the lines (ignored while expired: the card holds its safe state)."""
        self.poll()
        if not self._state[_EXPIRED]:
            self._state[_LINES] = _mask(lines)

    def arm(self, timeout: float, safe_state: ValveCommand) -> None:
        """Start the timer; the first expiry is `timeout` [s] after now unless fed."""
        st = self._state
        st[_ARMED] = 0.0
        st[_SAFE] = _mask(safe_state)
        st[_TIMEOUT], st[_FED], st[_EXPIRED] = timeout, self._clock(), 0.0
        st[_ARMED] = 1.0
        if self._timer_period is not None:
            self.start_timer(self._timer_period)

    def start_timer(self, period: float) -> None:
        """Check the timer every `period` [s] from a daemon thread of this process."""
        self._stop.clear()
        threading.Thread(target=self._run_timer, args=(period,), name='sim_card_watchdog',
                         daemon=True).start()

    def _run_timer(self, period: float) -> None:
        while not self._stop.wait(period):
            self.poll()

    def feed(self) -> bool:
        """Restart the timer; return False (and do nothing) if it has expired."""
        self.poll()
        st = self._state
        if st[_EXPIRED]:
            return False
        st[_FED] = self._clock()
        st[_FEEDS] += 1.0
        return True

    def clear(self) -> None:
        """Clear an expiry: the lines stay in the safe state until written; timer restarts."""
        st = self._state
        st[_LINES] = st[_SAFE]
        st[_FED] = self._clock()
        st[_EXPIRED] = 0.0

    def disarm(self) -> None:
        """Stop the timer (a closed watchdog task); the lines keep their level."""
        self._stop.set()
        self.poll()
        self._state[_ARMED] = 0.0

    @property
    def expired(self) -> bool:
        """Return True from the expiry of the timer until it is cleared."""
        self.poll()
        return bool(self._state[_EXPIRED])

    @property
    def last_feed(self) -> float:
        """Clock time of the last feed (or of arming) [s]."""
        return self._get(_FED)

    @property
    def expired_at(self) -> float:
        """Clock time at which the expiry was acted on [s] (valid once `expired`)."""
        return self._get(_EXPIRED_AT)

    @property
    def feeds(self) -> int:
        """Return how many times the timer was fed."""
        return int(self._get(_FEEDS))


class SimBackend(HardwareBackend):
    """A simulated DAQ wired to the simulated cylinder of the rig config."""

    name = 'sim'

    def __init__(self, config: RigConfig, *, mass: float | None = None,
                 sensors: bool | None = None, clock: Callable[[], float] = time.monotonic,
                 card: Optional[SimCard] = None) -> None:
        """Simulate the config's rig; `card` (default: a new one on `clock`) holds the lines."""
        self._cfg = config
        self._plant = Plant(config.cylinder, mass=mass, seed=config.sim.seed, sensors=sensors)
        self._clock = clock
        self.card = card if card is not None else SimCard(clock)
        self._written: ValveCommand = ALL_CLOSED
        self._open = False
        self._k = -1
        #: (sample index, clock time, lines) at the last LINE_CHANGES_KEPT changes of the
        #: outputs (bounded: a soak's valves change some 50 000 times an hour).
        self.line_changes: deque[tuple[int, float, ValveCommand]] = \
            deque(maxlen=LINE_CHANGES_KEPT)
        self.clear_faults()

    @property
    def hardware_timed(self) -> bool:
        """Return the simulation is paced by the loop's software timer."""
        return False

    @property
    def hardware_id(self) -> str:
        """Return the simulated cylinder's name."""
        return f'sim:{self._cfg.cylinder.name}'

    @property
    def plant(self) -> Plant:
        """Return the simulated cylinder (for tests and diagnosis)."""
        return self._plant

    @property
    def truth(self) -> Truth:
        """Return the plant's true state at the current sample."""
        return self._plant.truth

    @property
    def lines(self) -> ValveCommand:
        """Return the valve lines as the card drives them (safe once its watchdog expired)."""
        return self.card.lines

    @property
    def sample_index(self) -> int:
        """Index of the sample last returned by read() (-1 before the first)."""
        return self._k

    # -- fault injection (tests, benchmarks) -----------------------------------------------

    def clear_faults(self) -> None:
        """Remove every injected fault."""
        self._volts_override: dict[int, float] = {}
        self._count_offset = 0
        self._count_nan = False
        self._count_frozen: Optional[float] = None
        self._t_override: Optional[float] = None
        self._supply_pa: Optional[float] = None
        self._read_error: Optional[BaseException] = None
        self._write_error: Optional[BaseException] = None

    def inject_volts(self, sensor: str, volts: float) -> None:
        """Make a pressure sensor read `volts` (NaN, out of range, ...) from the next read on."""
        self._volts_override[SENSORS.index(sensor)] = volts

    def inject_encoder_nan(self) -> None:
        """Make the encoder read NaN (a failed counter read)."""
        self._count_nan = True

    def inject_encoder_jump(self, counts: int) -> None:
        """Add `counts` to every following encoder reading (lost or spurious counts)."""
        self._count_offset += counts

    def inject_encoder_freeze(self) -> None:
        """Make the encoder keep its present count whatever the piston does (a broken cable)."""
        self._count_frozen = math.nan

    def inject_timestamp(self, t: float) -> None:
        """Make every following sample carry the time `t` [s] (NaN, or a time that repeats)."""
        self._t_override = t

    def inject_supply_drop(self, pressure: float) -> None:
        """Make the supply sensor read `pressure` [Pa abs] (a failing compressor)."""
        self._supply_pa = pressure

    def inject_read_error(self, error: Optional[BaseException]) -> None:
        """Raise `error` from every read() until cleared (None)."""
        self._read_error = error

    def inject_write_error(self, error: Optional[BaseException]) -> None:
        """Raise `error` from every write() until cleared (None)."""
        self._write_error = error

    # -- HardwareBackend --------------------------------------------------------------------

    def connect(self) -> None:
        """Put the piston at the configured start position at rest, chambers at P0."""
        self._plant.reset(self._cfg.sim.initial_position)
        self._k = -1
        self._open = True
        self.write(ALL_CLOSED)

    def read(self) -> RawSample:
        """Return the next sample: the first is the reset state, then one plant step each."""
        return self._reading(step=True)

    def check_read(self) -> RawSample:
        """Return the current state as a reading, without a plant step (the configure check)."""
        return self._reading(step=False)

    def _reading(self, step: bool) -> RawSample:
        if not self._open:
            raise RuntimeError('sim backend read before connect()')
        if self._read_error is not None:
            raise self._read_error
        if not step:
            sample = self._plant.sample
        else:
            sample = self._plant.sample if self._k < 0 else self._plant.step(self.card.lines)
            self._k += 1
        cal = self._cfg.encoder.calibration
        counts = math.nan if self._count_nan else float(cal.to_counts(sample.y)
                                                        + self._count_offset)
        if self._count_frozen is not None:
            if math.isnan(self._count_frozen):
                self._count_frozen = counts
            counts = self._count_frozen
        pressures = [sample.pa, sample.pb,
                     sample.ps if self._supply_pa is None else self._supply_pa]
        calibrations = self._cfg.pressure.calibrations
        volts = [c.to_volts(p) for c, p in zip(calibrations, pressures, strict=True)]
        for i, v in self._volts_override.items():
            volts[i] = v
        t = sample.t if self._t_override is None else self._t_override
        return RawSample(t=t, counts=counts, volts=tuple(volts))  # type: ignore[arg-type]

    def write(self, lines: ValveCommand) -> None:
        """Latch the four lines; the plant sees them from the next step on."""
        if self._write_error is not None:
            raise self._write_error
        lines = tuple(bool(x) for x in lines)  # type: ignore[assignment]
        if lines != self._written or not self.line_changes:
            self.line_changes.append((self._k, self._clock(), lines))
        self._written = lines
        self.card.write(lines)

    def close(self) -> None:
        """Stop reading and the card's timer; the lines keep their last value."""
        self._open = False
        self.card.disarm()

    def arm_watchdog(self, timeout: float, safe_state: ValveCommand) -> bool:
        """Arm the emulated card's watchdog timer."""
        self.card.arm(timeout, safe_state)
        return True

    def feed_watchdog(self) -> bool:
        """Feed the emulated card's timer; False once it has expired."""
        return self.card.feed()

    def watchdog_expired(self) -> bool:
        """Return True once the emulated card's timer has expired."""
        return self.card.expired

    def clear_watchdog(self) -> None:
        """Clear the emulated card's expiry and restart its timer."""
        self.card.clear()
