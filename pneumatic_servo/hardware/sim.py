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
"""

from __future__ import annotations

import math
import time
from typing import Callable, Optional

from pneumatic_servo.hardware.base import HardwareBackend, RawSample, SENSORS
from pneumatic_servo.hardware.config import RigConfig
from pneumatic_servo.model.plant import Plant
from pneumatic_servo.signals import ALL_CLOSED, Truth, ValveCommand


class SimBackend(HardwareBackend):
    """A simulated DAQ wired to the simulated cylinder of the rig config."""

    name = 'sim'

    def __init__(self, config: RigConfig, *, mass: float | None = None,
                 sensors: bool | None = None, clock: Callable[[], float] = time.monotonic
                 ) -> None:
        self._cfg = config
        self._plant = Plant(config.cylinder, mass=mass, seed=config.sim.seed, sensors=sensors)
        self._clock = clock
        self._lines: ValveCommand = ALL_CLOSED
        self._open = False
        self._k = -1
        #: (sample index, clock time, lines) at every change of the outputs.
        self.line_changes: list[tuple[int, float, ValveCommand]] = []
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
        """Return the valve lines as last written."""
        return self._lines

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
        if not self._open:
            raise RuntimeError('sim backend read before connect()')
        if self._read_error is not None:
            raise self._read_error
        sample = self._plant.sample if self._k < 0 else self._plant.step(self._lines)
        self._k += 1
        cal = self._cfg.encoder.calibration
        counts = math.nan if self._count_nan else float(cal.to_counts(sample.y)
                                                        + self._count_offset)
        pressures = [sample.pa, sample.pb,
                     sample.ps if self._supply_pa is None else self._supply_pa]
        calibrations = self._cfg.pressure.calibrations
        volts = [c.to_volts(p) for c, p in zip(calibrations, pressures, strict=True)]
        for i, v in self._volts_override.items():
            volts[i] = v
        return RawSample(t=sample.t, counts=counts, volts=tuple(volts))  # type: ignore[arg-type]

    def write(self, lines: ValveCommand) -> None:
        """Latch the four lines; the plant sees them from the next step on."""
        if self._write_error is not None:
            raise self._write_error
        lines = tuple(bool(x) for x in lines)  # type: ignore[assignment]
        if lines != self._lines or not self.line_changes:
            self.line_changes.append((self._k, self._clock(), lines))
        self._lines = lines

    def close(self) -> None:
        """Stop reading; the lines keep their last value."""
        self._open = False
