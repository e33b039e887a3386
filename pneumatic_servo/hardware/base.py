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
The hardware-level backend interface: encoder counts and sensor volts in, four lines out.

A backend knows nothing of metres, pascals or safety: it moves raw values between the DAQ (or
the simulated plant) and `pneumatic_servo.hardware.rig.RigHardware`, which calibrates them and runs
the safety supervisor. So the whole path above the backend is the same on the rig and in the
simulation, and is tested here with the sim backend.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Tuple

from pneumatic_servo.signals import ValveCommand

#: Order of the pressure sensors in `RawSample.volts` and in every per-sensor tuple.
SENSORS: Tuple[str, str, str] = ('chamber_a', 'chamber_b', 'supply')


class HardwareUnavailable(RuntimeError):
    """
    The backend cannot start: a Python package, driver or device is missing or refused.

    The message names what is missing and how to get it, so that a node can fail at start with
    it as its only output.
    """


@dataclass(frozen=True, slots=True)
class RawSample:
    """
    One raw reading of the rig.

    `t` [s] is the backend's time of the sample since `connect()` (sample-clock time on a
    hardware-timed DAQ, plant time in the simulation, the steady clock otherwise); `counts` is the
    encoder count (integer-valued; a float so that a broken read can be NaN); `volts` [V] are the
    pressure sensor outputs in the order of `SENSORS`.
    """

    t: float
    counts: float
    volts: Tuple[float, float, float]


class HardwareBackend(abc.ABC):
    """A DAQ (or a simulated one) with one encoder, three pressure sensors and four DO lines."""

    #: Short name for status reports, e.g. 'nidaqmx' or 'sim'.
    name: str = 'backend'
    #: Why the backend runs software-timed although hardware timing was asked for ('' if not).
    timing_note: str = ''

    @property
    @abc.abstractmethod
    def hardware_timed(self) -> bool:
        """Return True if `read()` blocks until the next sample clock tick (no sleep needed)."""

    @property
    def hardware_id(self) -> str:
        """Return what the status reports as the hardware: device and product where known."""
        return self.name

    @abc.abstractmethod
    def connect(self) -> None:
        """Acquire the hardware and write all lines low; raises HardwareUnavailable."""

    @abc.abstractmethod
    def read(self) -> RawSample:
        """Return the next raw sample (blocking until it is due on a hardware-timed backend)."""

    def check_read(self) -> RawSample:
        """
        Return a reading for the configure step's plausibility check.

        A card's is simply its next reading; a simulated card's does not advance its plant,
        so that the loop's first sample is still the start state (as the headless runner's).
        """
        return self.read()

    @abc.abstractmethod
    def write(self, lines: ValveCommand) -> None:
        """Drive the four valve lines V1..V4 (True = energised) now."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release the hardware; idempotent. The lines keep their last written level."""

    # -- the hardware watchdog: an on-card timer that outlives the process ------------------

    def arm_watchdog(self, timeout: float, safe_state: ValveCommand) -> bool:
        """
        Start the card's watchdog timer: lines to `safe_state` if not fed for `timeout` [s].

        Returns False if the hardware has no such timer (the default); raises
        HardwareUnavailable if it has one that refuses the set-up.
        """
        return False

    def feed_watchdog(self) -> bool:
        """Restart the armed timer; return False if it had expired (lines locked safe)."""
        return True

    def watchdog_expired(self) -> bool:
        """Return True if the armed timer has expired (asked by the status, never feeds it)."""
        return False

    def clear_watchdog(self) -> None:
        """Unlock the lines after an expiry and restart the timer (the reset path)."""
