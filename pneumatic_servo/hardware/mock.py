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
The simulated plant as mock hardware (as ros2_control's mock components), in SI units.

It has the control loop's read/write interface: the first `read()` returns the reset state,
every later one integrates one period with the command last written (a DAQ's outputs hold
between samples), so the loop's protocol is the rig's. Unlike `hardware.sim.SimBackend` it has
no calibration chain and no supervisor: the headless runner and real-time simulation use it.
"""

from __future__ import annotations

from typing import Optional

from pneumatic_servo.model.plant import Plant
from pneumatic_servo.signals import ALL_CLOSED, Sample, Truth, ValveCommand


class PlantHardware:
    """A `Plant` behind read/write, started at `y0` at rest."""

    def __init__(self, plant: Plant, y0: float):
        self.plant = plant
        self.y0 = float(y0)
        self.lines: ValveCommand = ALL_CLOSED
        self._started = False
        self._forced = False

    def read(self) -> Sample:
        """Return sample 0 (the reset state) first, then one integrated period per call."""
        if not self._started:
            self._started = True
            return self.plant.reset(self.y0)
        return self.plant.step(self.lines)

    def write(self, command: Optional[ValveCommand]) -> None:
        """Latch the command for the coming period; None holds the previous one."""
        if command is not None and not self._forced:
            self.lines = command

    def hold(self, command: ValveCommand) -> None:
        """Drive `command` from now on whatever is written (the safe state at shutdown)."""
        self.lines = command
        self._forced = True

    @property
    def truth(self) -> Truth:
        """Return the plant's true state at the last sample."""
        return self.plant.truth
