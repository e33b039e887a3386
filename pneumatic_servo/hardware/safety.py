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
The safety supervisor: decides when the rig must go to its safe state, and latches it.

Pure logic, no I/O: `RigHardware` feeds it every raw sample and every command, with times from
the rig's own steady clock only, and writes the safe state to the outputs in the same call in
which a check fails, i.e. within one sample of the detection. A trip latches until `reset()`,
which refuses while the cause is still measured and never re-applies an old command: outputs
stay safe until the next fresh command arrives.

Directions: chamber A's pressure pushes the piston towards +y (Va = Aa*y). A command pushes
towards +y if it fills A or vents B more than it vents A or fills B:
`command_direction(u) = sign((V1 - V2) - (V3 - V4))`. In the mode tables this is the sign of
the mode's intended acceleration (SMC3 mode 1 = V1+V4 -> +1, mode 3 = V2+V3 -> -1, holds and
symmetric fill/vent modes -> 0).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import enum
import math
from typing import Optional, Sequence

from pneumatic_servo.hardware.base import RawSample, SENSORS
from pneumatic_servo.hardware.calibration import PressureCalibration
from pneumatic_servo.hardware.config import SafetyConfig
from pneumatic_servo.signals import Sample, ValveCommand

#: Clock-rounding tolerance of the watchdog comparison [s]: far below any real timing effect.
CLOCK_EPS_S = 1e-9


class Fault(enum.Enum):
    """Why the rig went to its safe state."""

    WATCHDOG = 'watchdog'
    SENSOR_NAN = 'sensor_nan'
    SENSOR_RANGE = 'sensor_range'
    ENCODER_JUMP = 'encoder_jump'
    SOFT_LIMIT = 'soft_limit'
    SUPPLY_LOW = 'supply_low'
    ENCODER_RANGE = 'encoder_range'
    ENCODER_STALL = 'encoder_stall'
    HOMING = 'homing'
    TIMESTAMP = 'timestamp'
    CLOCK = 'clock'
    LOOP_OVERRUN = 'loop_overrun'
    HARDWARE_WATCHDOG = 'hardware_watchdog'
    EXCEPTION = 'exception'
    SHUTDOWN = 'shutdown'


@dataclass(frozen=True)
class Trip:
    """A latched fault: what, why (human-readable, with values), and when (loop clock, s)."""

    fault: Fault
    reason: str
    time: float
    values: dict[str, float] = field(default_factory=dict)


def command_direction(u: ValveCommand) -> int:
    """Return +1 if u accelerates the piston towards +y (chamber B end), -1 towards -y, else 0."""
    v1, v2, v3, v4 = (int(bool(x)) for x in u)
    push = (v1 - v2) - (v3 - v4)
    return (push > 0) - (push < 0)


class SafetySupervisor:
    """Checks samples and commands against the safety config; holds the latched trip."""

    def __init__(self, config: SafetyConfig, encoder_resolution: float,
                 pressures: Sequence[PressureCalibration]) -> None:
        self._cfg = config
        self._resolution = encoder_resolution
        self._pressures = tuple(pressures)
        self.tripped: Optional[Trip] = None
        self.armed = False
        #: False before a required homing: the count is no position, the stroke is not checked.
        self.position_known = True
        self.trip_count = 0
        self._last_command_time = math.nan
        self._prev: Optional[RawSample] = None
        self._last_now = math.nan
        self._stall_since = math.nan
        self._stall_counts = math.nan

    @property
    def config(self) -> SafetyConfig:
        """Return the safety settings."""
        return self._cfg

    def output(self, command: ValveCommand) -> ValveCommand:
        """Return what the valves must get: the command, or the safe state when not allowed."""
        if self.tripped is not None or not self.armed:
            return self._cfg.safe_state
        return command

    def trip(self, fault: Fault, reason: str, now: float,
             values: Optional[dict[str, float]] = None) -> Trip:
        """Latch a fault (the first one stays the reported cause until reset) and return it."""
        self.trip_count += 1
        if self.tripped is None:
            self.tripped = Trip(fault, reason, now, dict(values or {}))
        return self.tripped

    # -- checks -----------------------------------------------------------------------------

    def pneumatic_force(self, sample: Sample) -> float:
        """Return the net pneumatic force on the piston towards +y [N]."""
        c = self._cfg
        return sample.pa * c.area_a - sample.pb * c.area_b - c.p0 * (c.area_a - c.area_b)

    def check_clock(self, now: float) -> float:
        """
        Return the time to use for a reading `now` of the rig's own steady clock.

        A NaN or a reading earlier than the last one trips CLOCK and returns the last good time.
        """
        last = self._last_now
        if math.isnan(now) or now < last:
            self.trip(Fault.CLOCK, f'the steady clock reads {now!r} s after {last!r} s', last,
                      {'clock_s': now, 'previous_clock_s': last})
            return last
        self._last_now = now
        return now

    def _measurement_fault(self, raw: RawSample, sample: Sample) -> Optional[tuple]:
        """Return (fault, reason, values) for a reading no working sensor can give."""
        if math.isnan(raw.t):
            return Fault.TIMESTAMP, 'sample timestamp is NaN', {'sample_t_s': raw.t}
        if not math.isfinite(raw.counts):
            return Fault.SENSOR_NAN, f'encoder reads {raw.counts!r}', {}
        low = self._cfg.y_min - self._cfg.stroke_margin
        high = self._cfg.y_max + self._cfg.stroke_margin
        if self.position_known and not low <= sample.y <= high:
            return (Fault.ENCODER_RANGE,
                    f'encoder reads y = {sample.y:.6g} m, outside the stroke [{low:.6g}, '
                    f'{high:.6g}] m (stroke_margin {self._cfg.stroke_margin:g} m): wrong zero, '
                    f'lost counts or wrong direction', {'y_m': sample.y})
        for name, volts in zip(SENSORS, raw.volts, strict=True):
            if math.isnan(volts):
                return Fault.SENSOR_NAN, f'{name} sensor reads NaN', {}
        for name, volts, cal in zip(SENSORS, raw.volts, self._pressures, strict=True):
            if not cal.in_range(volts):
                low, high = cal.valid_volts
                return (Fault.SENSOR_RANGE,
                        f'{name} sensor reads {volts:.4g} V, outside [{low:g}, {high:g}] V',
                        {f'{name}_volts': volts})
        if sample.ps < self._cfg.supply_min:
            return (Fault.SUPPLY_LOW,
                    f'supply pressure {sample.ps:.6g} Pa below {self._cfg.supply_min:.6g} Pa',
                    {'supply_pa': sample.ps})
        return None

    def plausibility(self, raw: RawSample, sample: Sample) -> Optional[str]:
        """
        Return why a single reading is implausible (a fault name and reason), or None.

        Checks what one reading can show (NaN, the stroke once the position is known, the
        sensors' valid volts, the supply), latching nothing: the configure check of a rig.
        """
        bad = self._measurement_fault(raw, sample)
        return None if bad is None else f'{bad[0].value}: {bad[1]}'

    def check_sample(self, raw: RawSample, sample: Sample, held: ValveCommand,
                     now: float) -> Optional[Trip]:
        """Check a new sample (and the command still applied); return a new trip, if any."""
        prev, self._prev = self._prev, raw
        if self.tripped is not None:
            return None
        bad = self._measurement_fault(raw, sample)
        if bad is not None:
            return self.trip(bad[0], bad[1], now, bad[2])
        if prev is not None and not raw.t > prev.t:
            return self.trip(Fault.TIMESTAMP,
                             f'sample timestamp {raw.t!r} s does not increase (previous '
                             f'{prev.t!r} s)', now, {'sample_t_s': raw.t, 'previous_t_s': prev.t})
        if prev is not None and math.isfinite(prev.counts):
            elapsed = raw.t - prev.t
            jump = abs(raw.counts - prev.counts) * self._resolution
            allowed = self._cfg.max_speed * elapsed + 2.0 * self._resolution
            if jump > allowed:
                return self.trip(Fault.ENCODER_JUMP,
                                 f'encoder moved {jump:.6g} m in {elapsed:.6g} s, more than '
                                 f'{allowed:.6g} m possible at {self._cfg.max_speed:g} m/s',
                                 now, {'jump_m': jump, 'elapsed_s': elapsed})
        if self.armed:
            return (self._check_soft_limit(sample.y, held, now)
                    or self._check_stall(raw, sample, held, now) or self.check_watchdog(now))
        self._stall_since = math.nan
        return None

    def _check_stall(self, raw: RawSample, sample: Sample, u: ValveCommand,
                     now: float) -> Optional[Trip]:
        """Trip if the encoder stays within one count while u drives above `stall_force`."""
        force = command_direction(u) * self.pneumatic_force(sample)
        if force <= self._cfg.stall_force:
            self._stall_since = math.nan
            return None
        if math.isnan(self._stall_since) or abs(raw.counts - self._stall_counts) > 1.0:
            self._stall_since, self._stall_counts = now, raw.counts
            return None
        still = now - self._stall_since
        if still > self._cfg.stall_time + CLOCK_EPS_S:
            return self.trip(Fault.ENCODER_STALL,
                             f'encoder still at {raw.counts:.0f} counts for {still:.6g} s while '
                             f'{u} drives {force:.4g} N (stall_force {self._cfg.stall_force:g} '
                             f'N, stall_time {self._cfg.stall_time:g} s): frozen encoder or '
                             f'piston on an end stop', now,
                             {'encoder_counts': raw.counts, 'still_s': still, 'force_n': force})
        return None

    def check_overruns(self, consecutive: int, now: float) -> Optional[Trip]:
        """Trip LOOP_OVERRUN once `consecutive` overrun periods reach `max_overruns`."""
        if self.tripped is not None or consecutive < self._cfg.max_overruns:
            return None
        return self.trip(Fault.LOOP_OVERRUN,
                         f'{consecutive} consecutive periods overran (max_overruns '
                         f'{self._cfg.max_overruns}): the loop cannot keep up', now,
                         {'consecutive_overruns': float(consecutive)})

    def _check_soft_limit(self, y: float, u: ValveCommand, now: float) -> Optional[Trip]:
        if self._cfg.soft_limit == 0.0:
            return None     # 0 = no soft limit: the end-stop experiment presses on the end caps
        direction = command_direction(u)
        low = self._cfg.y_min + self._cfg.soft_limit
        high = self._cfg.y_max - self._cfg.soft_limit
        if direction > 0 and y >= high:
            return self.trip(Fault.SOFT_LIMIT,
                             f'piston at {y:.6g} m, inside the soft limit {high:.6g} m of the '
                             f'chamber-B end, commanded towards it ({u})', now, {'y_m': y})
        if direction < 0 and y <= low:
            return self.trip(Fault.SOFT_LIMIT,
                             f'piston at {y:.6g} m, inside the soft limit {low:.6g} m of the '
                             f'chamber-A end, commanded towards it ({u})', now, {'y_m': y})
        return None

    def check_command(self, u: ValveCommand, y: float, now: float) -> Optional[Trip]:
        """Register a fresh command at loop time `now` (arms the watchdog) and check it."""
        self._last_command_time = now
        if self.tripped is not None:
            return None
        self.armed = True
        return self._check_soft_limit(y, u, now)

    def check_watchdog(self, now: float) -> Optional[Trip]:
        """Trip if the last command is older than the watchdog period (only once armed)."""
        if self.tripped is not None or not self.armed:
            return None
        age = now - self._last_command_time
        if age > self._cfg.watchdog_period + CLOCK_EPS_S:
            return self.trip(Fault.WATCHDOG,
                             f'no valve command for {age:.6g} s (watchdog '
                             f'{self._cfg.watchdog_period:g} s)', now, {'command_age_s': age})
        return None

    def command_age(self, now: float) -> float:
        """Seconds since the last command (NaN before the first one)."""
        return now - self._last_command_time

    # -- reset ------------------------------------------------------------------------------

    def reset(self, raw: Optional[RawSample], sample: Optional[Sample]) -> tuple[bool, str]:
        """
        Clear the latched trip unless its cause persists; returns (success, message).

        After a reset the outputs stay safe until the next fresh command (`armed` is False).
        """
        if self.tripped is None:
            self.armed = False
            return True, 'no fault latched; waiting for a fresh valve command'
        if self.tripped.fault is Fault.SHUTDOWN:
            return False, 'the loop is shut down; restart it'
        if raw is not None and sample is not None:
            bad = self._measurement_fault(raw, sample)
            if bad is not None:
                return False, f'cannot reset, the fault persists: {bad[1]}'
        cleared = self.tripped
        self.tripped = None
        self.armed = False
        self._stall_since = math.nan
        return True, (f'cleared {cleared.fault.value} ({cleared.reason}); outputs stay in the '
                      f'safe state until a fresh valve command')
