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
The rig as the control loop's hardware: backend + calibration + safety, behind read/write.

`RigHardware` is what `pneumatic_servo.loop.control_loop.ControlLoop` reads samples from and
writes commands to on a rig (the DAQ backends) and with the simulated DAQ (`hardware.sim`).
`configure()` (a managed node's configure: card acquired, outputs safe, one reading checked) and
`start()` once (it raises `HardwareUnavailable` with what is missing), then per period `read()`
-> Sample and `write(command or None)` (None: no fresh command this period, which feeds the
watchdog), `status()` at a low rate, `reset_safety()` from a std_srvs/Trigger service, and
`shutdown()` in a `finally`. No call raises after `start()`: every exception trips the
supervisor, the safe state is written and the status says why (a status field that fails is
reported as failed).

`read()` blocks until the next sample only on a hardware-timed backend; otherwise the loop's
`Pacer` starts each period. Time is the rig's own steady clock (`clock`), never a caller's: a
clock reading that is NaN or runs backwards trips CLOCK. `read()` also counts consecutive
overrun periods (longer than `OVERRUN_FACTOR` periods; `safety.max_overruns` of them trip
LOOP_OVERRUN; `last_period` is what `ControlLoop` counts too, so the status's recent window and
the loop's whole-run figures are one measurement) and feeds the card's watchdog timer
(`safety.hardware_watchdog`), which drives the lines to the safe state on the card itself when
the process stops feeding it.
"""

from __future__ import annotations

import collections
import dataclasses
from dataclasses import dataclass, field
import enum
import math
import threading
import time
from typing import Any, Callable, Optional

from pneumatic_servo.hardware.base import HardwareBackend, HardwareUnavailable, RawSample, SENSORS
from pneumatic_servo.hardware.config import RigConfig
from pneumatic_servo.hardware.homing import Homing
from pneumatic_servo.hardware.safety import Fault, SafetySupervisor, Trip
from pneumatic_servo.loop.control_loop import OVERRUN_FACTOR
from pneumatic_servo.signals import Sample, Truth, ValveCommand
from pneumatic_servo.wire.interface import diagnostic_value

#: Diagnostic status name of the DAQ loop.
STATUS_NAME = 'pneumatic_servo/daq'
#: Number of recent periods the timing statistics are computed over (1 s at 1 kHz).
PERIOD_WINDOW = 1000


class Level(enum.IntEnum):
    """Diagnostic levels, numerically those of diagnostic_msgs/DiagnosticStatus."""

    OK = 0
    WARN = 1
    ERROR = 2


@dataclass(frozen=True)
class HardwareStatus:
    """A plain status report: level, one-line reason, and the values behind it."""

    level: Level
    message: str
    hardware_id: str
    fault: Optional[str] = None
    values: dict[str, Any] = field(default_factory=dict)
    name: str = STATUS_NAME


def hardware_status_to_fields(status: HardwareStatus) -> dict[str, Any]:
    """
    Map a status to the fields of one diagnostic_msgs/DiagnosticStatus, as plain data.

    Returns {'level': int (0 OK, 1 WARN, 2 ERROR), 'name', 'message', 'hardware_id': str,
    'values': [(key, value as str), ...]}; a node builds DiagnosticStatus(level=bytes([level]),
    ..., values=[KeyValue(key=k, value=v) for k, v in values]) in a DiagnosticArray.
    """
    return {
        'level': int(status.level),
        'name': status.name,
        'message': status.message,
        'hardware_id': status.hardware_id,
        'values': [(k, diagnostic_value(v)) for k, v in status.values.items()],
    }


def make_backend(config: RigConfig, backend: Optional[str] = None) -> HardwareBackend:
    """Build the backend named in the config (or `backend`: 'nidaqmx' or 'sim')."""
    name = backend or config.backend
    if name == 'sim':
        from pneumatic_servo.hardware.sim import SimBackend
        return SimBackend(config)
    if name == 'nidaqmx':
        from pneumatic_servo.hardware.nidaqmx_backend import NidaqmxBackend
        return NidaqmxBackend(config)
    raise ValueError(f'unknown backend {name!r}; choose nidaqmx or sim')


def _percentile(sorted_values: list[float], q: float) -> float:
    """Nearest-rank percentile of an ascending list (q in [0, 100])."""
    if not sorted_values:
        return math.nan
    rank = max(1, math.ceil(q / 100.0 * len(sorted_values)))
    return sorted_values[rank - 1]


def _period_stats(periods: list[float], dt: float) -> tuple[dict[str, float], str]:
    """Return the status's statistics of recent periods [s], and a warning if any overran."""
    ordered = sorted(periods)
    late = sum(1 for p in ordered if p > OVERRUN_FACTOR * dt)
    return {'period_p50_s': _percentile(ordered, 50.0),
            'period_p99_s': _percentile(ordered, 99.0),
            'period_max_s': ordered[-1] if ordered else math.nan,
            'jitter_p99_s': _percentile(sorted(abs(x - dt) for x in ordered), 99.0)}, (
        f'{late} of the last {len(ordered)} periods overran {OVERRUN_FACTOR:g} x {dt:g} s'
        if late else '')


class RigHardware:
    """The rig behind read / write / status / reset_safety / shutdown, safety in the core."""

    def __init__(self, config: RigConfig, backend: Optional[HardwareBackend] = None, *,
                 clock: Callable[[], float] = time.monotonic) -> None:
        """Wrap `backend` (default: the config's); `clock` is the rig's steady clock [s]."""
        self._cfg = config
        self._backend = backend if backend is not None else make_backend(config)
        self._clock = clock
        cal = config.encoder.calibration
        self._enc = cal
        self._cals = config.pressure.calibrations
        self._safety = SafetySupervisor(config.safety, cal.resolution, self._cals)
        self._dt = config.dt
        self._lock = threading.RLock()
        self._state = 'stopped'
        self._outputs: ValveCommand = config.safety.safe_state
        self._held: ValveCommand = config.safety.safe_state
        self._outputs_ok = False
        self._raw: Optional[RawSample] = None
        self._sample: Optional[Sample] = None
        self._periods: collections.deque[float] = collections.deque(maxlen=PERIOD_WINDOW)
        self._last_read = math.nan
        #: The period that ended at the last read() [s] (NaN: none), on the rig's clock: the
        #: one measure of periods, which `ControlLoop` takes for its statistics.
        self.last_period = math.nan
        self._next = math.nan
        self._samples = 0
        self._overruns = 0
        self._consecutive = 0
        self._wd_armed = False
        self._wd_expired = False
        self._homing: Optional[Homing] = None
        self._homing_note = ''
        #: True while the encoder zero is trusted: the config's offset, or a homing's result.
        self._zeroed = not config.safety.homing.required
        self._safety.position_known = self._zeroed
        self._exceptions = 0
        self._trip_written = math.nan
        self._nan_t = math.nan

    # -- properties --------------------------------------------------------------------------

    @property
    def config(self) -> RigConfig:
        """Return the rig config."""
        return self._cfg

    @property
    def backend(self) -> HardwareBackend:
        """Return the hardware backend."""
        return self._backend

    @property
    def outputs(self) -> ValveCommand:
        """Return the valve lines as last written."""
        return self._outputs

    @property
    def trip(self) -> Optional[Trip]:
        """Return the latched trip, or None."""
        return self._safety.tripped

    @property
    def hardware_timed(self) -> bool:
        """Return True if the sample instants come from the DAQ's sample clock."""
        return self._backend.hardware_timed

    # -- lifecycle ---------------------------------------------------------------------------

    def configure(self) -> str:
        """
        Open the backend, write the safe state and check one reading; return what was found.

        The configure step of a managed node: the card is acquired and its outputs are in the
        safe state, the sensors are read once and checked for plausibility (NaN, the sensors'
        valid volts, the supply, the stroke when the zero is known), and the card's watchdog is
        not armed yet (only the running loop feeds it). Raises HardwareUnavailable with the
        reason, the card released and its lines in the safe state, if any of it fails.
        """
        with self._lock:
            if self._state != 'stopped':
                raise RuntimeError(f'RigHardware.configure() called twice (state {self._state})')
            self._backend.connect()
            self._state = 'configured'
            try:
                self._write(self._cfg.safety.safe_state)
                raw = self._backend.check_read()
                cal = self._cals
                sample = Sample(t=raw.t, y=self._enc.to_position(raw.counts),
                                pa=cal[0].to_pascal(raw.volts[0]),
                                pb=cal[1].to_pascal(raw.volts[1]),
                                ps=cal[2].to_pascal(raw.volts[2]))
                bad = self._safety.plausibility(raw, sample)
            except Exception as exc:  # noqa: BLE001 - the check failed: release, say why
                bad = f'{type(exc).__name__}: {exc}'
            if bad is not None:
                self.shutdown()
                self._state = 'stopped'
                raise HardwareUnavailable(f'{self._cfg.file}: the configure check failed: '
                                          f'{bad}; outputs in the safe state '
                                          f'{self._cfg.safety.safe_state_name}, card released')
            self._raw, self._sample = raw, sample
            homing = self._cfg.safety.homing
            return (f'{self._backend.hardware_id}: outputs in the safe state '
                    f'{self._cfg.safety.safe_state_name}, y = {sample.y * 1e3:.1f} mm, '
                    f'supply {sample.ps * 1e-5:.2f} bar abs; homing '
                    + (f'required (~/home once active, towards end {homing.end})'
                       if homing.required else 'available (~/home once active)'))

    def start(self) -> None:
        """Open the backend (unless `configure()` did), arm the card's watchdog and run."""
        with self._lock:
            if self._state == 'stopped':
                self._backend.connect()
            elif self._state != 'configured':
                raise RuntimeError(f'RigHardware.start() called twice (state {self._state})')
            self._state = 'running'
            self._write(self._cfg.safety.safe_state)
            timeout = self._cfg.safety.hardware_watchdog_timeout
            if timeout is not None:
                self._arm_watchdog(timeout)

    def _arm_watchdog(self, timeout: float) -> None:
        """Arm the card's watchdog timer; without one, close and raise HardwareUnavailable."""
        try:
            armed = self._backend.arm_watchdog(timeout, self._cfg.safety.safe_state)
        except BaseException:
            self._state = 'stopped'
            self._backend.close()
            raise
        if not armed:
            self._state = 'stopped'
            self._backend.close()
            raise HardwareUnavailable(
                f'{self._cfg.file}: safety.hardware_watchdog = required, but backend '
                f'{self._backend.name} has no watchdog timer; set it to off and wire an '
                f'external watchdog relay in the valve supply (README, "The rig")')
        self._wd_armed = True

    def shutdown(self) -> None:
        """Write the safe state, latch SHUTDOWN and close the backend; never raises."""
        with self._lock:
            if self._state in ('shutdown', 'stopped'):
                self._state = 'shutdown'
                return
            # from 'configured' or 'running': the safe state is written, the card released
            now = self._now()
            self._safety.trip(Fault.SHUTDOWN, 'loop shut down', now)
            if self._wd_armed and not self._wd_expired:
                try:   # an expired card already holds the lines safe and may refuse writes
                    self._wd_expired = bool(self._backend.watchdog_expired())
                except Exception:  # noqa: BLE001 - then the safe write below decides
                    self._exceptions += 1
            self._enter_safe(now)
            self._state = 'shutdown'
            try:
                self._backend.close()
            except Exception:  # noqa: BLE001 - shutdown must finish; the outputs are already safe
                self._exceptions += 1

    # -- the cycle ---------------------------------------------------------------------------

    def read(self) -> Sample:
        """
        Wait for and return the next calibrated Sample; checks it and trips on a fault.

        Feeds the card's watchdog first, every period, whether or not the read succeeds. On a
        failed read the Sample holds NaN (the safe state is already written).
        """
        self.last_period = math.nan
        if self._state != 'running':
            return self._nan_sample()
        with self._lock:
            self._feed_watchdog()
        try:
            raw = self._backend.read()
        except Exception as exc:  # noqa: BLE001 - any backend failure must end in the safe state
            self.report_exception(exc, 'read')
            return self._nan_sample()
        with self._lock:
            before = self._safety.tripped
            try:
                now = self._now()
                if not math.isnan(self._last_read):
                    period = self.last_period = now - self._last_read
                    self._periods.append(period)
                    if period > OVERRUN_FACTOR * self._dt:
                        self._overruns += 1
                        self._consecutive += 1
                        self._safety.check_overruns(self._consecutive, now)
                    else:
                        self._consecutive = 0
                self._last_read = now
                self._samples += 1
                cal = self._cals
                sample = Sample(t=raw.t, y=self._enc.to_position(raw.counts),
                                pa=cal[0].to_pascal(raw.volts[0]),
                                pb=cal[1].to_pascal(raw.volts[1]),
                                ps=cal[2].to_pascal(raw.volts[2]))
                self._raw, self._sample = raw, sample
                self._nan_t = math.nan
                self._safety.check_sample(raw, sample, self._held, now)
                if self._homing is not None:
                    self._home_step(raw, sample, now)
                self._settle(before, now)
                return sample
            except Exception as exc:  # noqa: BLE001 - e.g. a malformed raw sample
                self.report_exception(exc, 'read')
                return self._nan_sample()

    def home(self) -> tuple[bool, str]:
        """
        Start the homing routine (`safety.homing`); returns (started, message).

        Refused while a fault is latched, except ENCODER_RANGE: a wrong zero is what homing
        fixes, so it clears that fault and runs.
        """
        with self._lock:
            if self._state != 'running':
                return False, f'the loop is {self._state}'
            trip = self._safety.tripped
            if trip is not None and trip.fault is Fault.ENCODER_RANGE:
                self._safety.reset(None, None)
            if self._safety.tripped is not None:
                return False, (f'{self._safety.tripped.fault.value} is latched: reset it '
                               f'first')
            if self._homing is not None:
                return False, 'homing is already running'
            cfg = self._cfg.safety
            self._homing = Homing(cfg.homing, resolution=self._enc.resolution,
                                  stall_force=cfg.stall_force, start=self._now())
            self._safety.position_known = False
            self._safety.armed = False
            self._held = cfg.safe_state
            self._homing_note = f'homing towards end {cfg.homing.end}'
            return True, f'{self._homing_note} at up to {cfg.homing.speed:g} m/s'

    def _home_step(self, raw: RawSample, sample: Sample, now: float) -> None:
        """Run one sample of the homing routine (not while a trip is latched)."""
        homing = self._homing
        assert homing is not None
        if self._safety.tripped is not None:
            self._homing = None
            self._safety.position_known = self._zeroed   # the zero is the one before
            self._homing_note = f'homing aborted by {self._safety.tripped.fault.value}'
            return
        lines = homing.step(raw, self._safety.pneumatic_force(sample),
                            self._enc.direction, now)
        if homing.result is None:
            self._write(lines)
            return
        self._homing = None
        if homing.result != 'done':
            self._safety.position_known = self._zeroed
            self._homing_note = f'homing failed: {homing.result}'
            self._safety.trip(Fault.HOMING, homing.result, now,
                              {'homing_travel_m': homing.travel})
            return
        cfg = self._cfg.safety
        end = cfg.y_min if cfg.homing.end == 'a' else cfg.y_max
        self._enc = dataclasses.replace(
            self._enc, offset=end - self._enc.direction * self._enc.resolution
            * homing.stop_counts)
        self._zeroed = self._safety.position_known = True
        self._homing_note = (f'homed on end {cfg.homing.end} (y = {end:.6g} m at '
                             f'{homing.stop_counts:.0f} counts, travel {homing.travel:.4g} m)')
        self._write(cfg.safe_state)

    def _feed_watchdog(self) -> None:
        """Feed the card's timer; an expired one trips HARDWARE_WATCHDOG (lines already safe)."""
        if not self._wd_armed or self._wd_expired:
            return
        try:
            alive = self._backend.feed_watchdog()
        except Exception as exc:  # noqa: BLE001 - the card then expires on its own
            self.report_exception(exc, 'feed_watchdog')
            return
        if not alive:
            self._on_card_expired()

    def _on_card_expired(self) -> None:
        """Latch HARDWARE_WATCHDOG: the card itself already holds the lines in the safe state."""
        if not self._wd_expired:
            self._wd_expired = True
            now = self._now()
            before = self._safety.tripped
            self._safety.trip(Fault.HARDWARE_WATCHDOG,
                              "the card's watchdog timer expired (not fed for "
                              f'{self._cfg.safety.hardware_watchdog_timeout:g} s): the card '
                              'holds the lines in the safe state', now,
                              {'hardware_watchdog_timeout_s':
                               self._cfg.safety.hardware_watchdog_timeout})
            self._held = self._outputs = self._cfg.safety.safe_state
            self._outputs_ok = True
            if before is None:
                self._trip_written = now

    def _settle(self, before: Optional[Trip], now: float) -> None:
        """Write the safe state after a new trip, or again while the last write is unconfirmed."""
        trip = self._safety.tripped
        if trip is not None and (trip is not before or not self._outputs_ok):
            self._enter_safe(now)

    def apply(self, command: Optional[ValveCommand]) -> ValveCommand:
        """
        Apply a fresh command (or None: none arrived) now, on the rig's own clock.

        Writes the command if the supervisor allows it, else the safe state; with None the
        previous command is held until the watchdog expires. Returns the lines now written.
        """
        with self._lock:
            if self._state != 'running' or self._homing is not None \
                    or not self._safety.position_known:
                return self._outputs   # not while homing, nor before a required homing
            try:
                now = self._now()
                if command is None:
                    trip = self._safety.check_watchdog(now)
                    wanted = self._safety.output(self._held)
                elif self._sample is None:
                    return self._outputs  # no position known yet: stay idle, not armed
                else:
                    command = self._validate(command)
                    trip = self._safety.check_command(command, self._sample.y, now)
                    wanted = self._safety.output(command)
                    if trip is None:
                        self._held = wanted
                if trip is not None:
                    self._enter_safe(now)
                elif wanted != self._outputs or command is not None or not self._outputs_ok:
                    self._write(wanted)
                return self._outputs
            except Exception as exc:  # noqa: BLE001 - any failure must end in the safe state
                self.report_exception(exc, 'apply')
                return self._outputs

    def write(self, command: Optional[ValveCommand]) -> None:
        """Apply the loop's command for this period (None: none fresh, hold until the watchdog)."""
        self.apply(command)

    @property
    def truth(self) -> Optional[Truth]:
        """Return None: a rig has no true state to show (the sim backend's is for tests)."""
        return None

    def reset_safety(self) -> tuple[bool, str]:
        """Clear a latched trip (the std_srvs/Trigger service); returns (success, message)."""
        with self._lock:
            if self._state != 'running':
                return False, f'the loop is {self._state}'
            ok, message = self._safety.reset(self._raw, self._sample)
            if ok:
                self._held = self._cfg.safety.safe_state
                self._trip_written = math.nan
                self._consecutive = 0
                if self._wd_expired:
                    try:
                        self._backend.clear_watchdog()
                    except Exception as exc:  # noqa: BLE001 - the lines stay locked safe
                        self.report_exception(exc, 'clear_watchdog')
                        return False, (f"cannot clear the card's watchdog: "
                                       f'{type(exc).__name__}: {exc}')
                    self._wd_expired = False
            return ok, message

    def report_exception(self, exc: BaseException, where: str = 'node') -> None:
        """Trip on an exception raised anywhere in the loop (the node reports its own too)."""
        with self._lock:
            self._exceptions += 1
            now = self._now()
            self._safety.trip(Fault.EXCEPTION, f'{type(exc).__name__} in {where}: {exc}', now,
                              {})
            self._enter_safe(now)

    # -- status ------------------------------------------------------------------------------

    def status(self) -> HardwareStatus:
        """
        Return the current status: ERROR while tripped, WARN on timing overruns, else OK.

        Never raises: a backend field that raises is reported as failed and trips EXCEPTION
        (a backend that misbehaves is not trusted with the valves). The period statistics are
        computed from a copy, outside the lock the loop's read and apply take: sorting a
        second of periods in another thread, which shares the GIL, must not hold the loop.
        """
        with self._lock:
            periods = list(self._periods)
        stats, late = _period_stats(periods, self._dt)   # floats: sorting cannot raise
        with self._lock:
            try:
                return self._status(stats, late)
            except Exception as exc:  # noqa: BLE001 - the last resort of the promise above
                self.report_exception(exc, 'status')
                return HardwareStatus(Level.ERROR, f'status failed: {type(exc).__name__}: '
                                      f'{exc}', 'unknown', Fault.EXCEPTION.value, {})

    def _backend_fields(self) -> tuple[dict[str, Any], str]:
        """Return the backend's status fields and hardware id, each failing one as failed."""
        failed: list[str] = []

        def get(name: str, read: Callable[[], Any]) -> Any:
            try:
                return read()
            except Exception as exc:  # noqa: BLE001 - reported as a failed field
                failed.append(f'{name} ({type(exc).__name__}: {exc})')
                return f'failed: {type(exc).__name__}: {exc}'

        b = self._backend
        hardware_id = get('hardware_id', lambda: str(b.hardware_id))
        timed = get('hardware_timed', lambda: b.hardware_timed)
        fields = {'backend': get('name', lambda: str(b.name)),
                  'timing': timed if isinstance(timed, str) else
                  ('hardware' if timed else 'software')}
        note = get('timing_note', lambda: str(b.timing_note))
        if note:
            fields['timing_note'] = note
        if failed and self._state == 'running':
            fields['failed_fields'] = ', '.join(failed)
            self._safety.trip(Fault.EXCEPTION, f'status field {failed[0]} raised', self._now())
            self._exceptions += len(failed)
            self._enter_safe(self._now())
        return fields, hardware_id

    def _status(self, stats: dict[str, float], late: str) -> HardwareStatus:
        if self._wd_armed and self._state == 'running' and not self._wd_expired:
            try:
                if self._backend.watchdog_expired():
                    self._on_card_expired()   # the loop stopped feeding it: dead or hung
            except Exception as exc:  # noqa: BLE001 - reported like any other failure
                self.report_exception(exc, 'watchdog_expired')
        fields, hardware_id = self._backend_fields()
        trip = self._safety.tripped
        now = self._now()
        values: dict[str, Any] = {
            'state': self._state,
            **fields,
            'rate_hz': self._cfg.rate,
            'samples': self._samples,
            **stats,
            'overruns': self._overruns,
            'consecutive_overruns': self._consecutive,
            'safe_state': self._cfg.safety.safe_state_name,
            'outputs': ''.join('1' if x else '0' for x in self._outputs),
            'outputs_confirmed': self._outputs_ok,
            'armed': self._safety.armed,
            'command_age_s': self._safety.command_age(now),
            'hardware_watchdog': ('expired' if self._wd_expired else 'fed')
            if self._wd_armed else 'off',
            'position_known': self._safety.position_known,
            'encoder_offset_m': self._enc.offset,
            'trips': self._safety.trip_count,
            'exceptions': self._exceptions,
        }
        if self._sample is not None:
            values.update(y_m=self._sample.y, pa_pa=self._sample.pa,
                          pb_pa=self._sample.pb, ps_pa=self._sample.ps)
        if self._raw is not None:
            values['encoder_counts'] = self._raw.counts
            values.update({f'{name}_volts': v
                           for name, v in zip(SENSORS, self._raw.volts, strict=True)})
        if trip is not None:
            values.update(fault=trip.fault.value, trip_time_s=trip.time,
                          safe_written_s=self._trip_written)
            values.update(trip.values)
            level = Level.WARN if trip.fault is Fault.SHUTDOWN else Level.ERROR
            if not self._outputs_ok:
                level = Level.ERROR
            message = f'{trip.fault.value}: {trip.reason}; outputs ' + (
                f'in the safe state ({self._cfg.safety.safe_state_name})'
                if self._outputs_ok else 'NOT confirmed safe (write failed)')
            return HardwareStatus(level, message, hardware_id, trip.fault.value, values)
        if self._homing_note:
            values['homing'] = self._homing_note
        if self._state == 'configured':
            return HardwareStatus(Level.OK, 'configured: outputs in the safe state, the loop '
                                  'not running', hardware_id, None, values)
        if self._state != 'running':
            return HardwareStatus(Level.WARN, f'loop {self._state}', hardware_id, None, values)
        if self._homing is not None:
            values['homing_travel_m'] = self._homing.travel
            return HardwareStatus(Level.OK, self._homing_note, hardware_id, None, values)
        if not self._safety.position_known:
            return HardwareStatus(Level.WARN, 'not homed: safety.homing.required, so no valve '
                                  'command is accepted before home() succeeded',
                                  hardware_id, None, values)
        if not self._safety.armed:
            return HardwareStatus(Level.OK, 'idle: outputs in the safe state until a '
                                  'fresh valve command', hardware_id, None, values)
        if late:
            return HardwareStatus(Level.WARN, late, hardware_id, None, values)
        return HardwareStatus(Level.OK, 'running', hardware_id, None, values)

    # -- internals ---------------------------------------------------------------------------

    def _validate(self, command: Any) -> ValveCommand:
        if len(command) != 4 or not all(isinstance(x, (bool, int)) for x in command):
            raise ValueError(f'valve command {command!r} is not four booleans')
        return tuple(bool(x) for x in command)  # type: ignore[return-value]

    def _write(self, lines: ValveCommand) -> None:
        """Write lines; on failure the outputs are unconfirmed and the exception propagates."""
        if self._wd_expired:   # the card holds its lines safe until the watchdog is cleared
            self._outputs, self._outputs_ok = self._cfg.safety.safe_state, True
            return
        self._outputs_ok = False
        self._backend.write(lines)
        self._outputs = lines
        self._outputs_ok = True

    def _enter_safe(self, now: float) -> None:
        """Write the safe state now; a failing write is counted and retried every call."""
        self._held = self._cfg.safety.safe_state
        try:
            self._write(self._cfg.safety.safe_state)
            if math.isnan(self._trip_written) and self._safety.tripped is not None:
                self._trip_written = now
        except Exception:  # noqa: BLE001 - reported through outputs_confirmed = false
            self._exceptions += 1

    def _now(self) -> float:
        """Return the rig clock's time; a failing, NaN or backwards clock trips CLOCK."""
        try:
            now = float(self._clock())
        except Exception:  # noqa: BLE001 - a broken clock is a CLOCK fault, not an escape
            now = math.nan
        return self._safety.check_clock(now)

    def _nan_sample(self) -> Sample:
        """Return a Sample for a period whose reading failed: NaN values, time one period on."""
        self._nan_t = (self._sample.t if self._sample is not None else 0.0) \
            if math.isnan(self._nan_t) else self._nan_t
        self._nan_t += self._dt
        return Sample(t=self._nan_t, y=math.nan, pa=math.nan, pb=math.nan, ps=math.nan)


__all__ = ['RigHardware', 'HardwareStatus', 'HardwareUnavailable', 'Level',
           'hardware_status_to_fields', 'make_backend', 'STATUS_NAME']
