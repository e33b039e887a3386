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
Homing: drive slowly to an end stop, detect the stop, and set the encoder zero there.

What servo-pneumatic positioners do at power-up when their encoder is incremental: the count
at start says nothing about where the piston is. The routine pushes towards the configured end
(`safety.homing.end`) with the full-force mode, holds (all valves closed) above half of `speed`
and pushes back above `speed` (measured from the counts), so that it reaches the stop slowly;
on the HFC's stick-slip the peaks are about 2.5 x `speed`, against 0.5 m/s at full push. The
stop is found when the encoder stays within one count for `stop_time` while the pneumatic
force towards the end exceeds `safety.stall_force` (a free piston would move). A routine that
counted less than `min_travel` before that cannot tell a stop from a frozen encoder and fails,
as does one that takes longer than `timeout`. Pure logic: `RigHardware` feeds it the samples
and writes its commands, with every other safety check still running.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

from pneumatic_servo.hardware.base import RawSample
from pneumatic_servo.signals import ALL_CLOSED, ValveCommand

#: Full-force modes towards each end: vent A + fill B pushes to -y, fill A + vent B to +y.
PUSH = {'a': (False, True, True, False), 'b': (True, False, False, True)}


@dataclass(frozen=True, slots=True)
class HomingConfig:
    """Homing settings (SI); `required`: no valve command is accepted before a homing."""

    required: bool
    end: str
    speed: float
    stop_time: float
    min_travel: float
    timeout: float


class Homing:
    """One run of the homing routine, one `step()` per sample."""

    def __init__(self, config: HomingConfig, *, resolution: float, stall_force: float,
                 start: float) -> None:
        self._cfg = config
        self._resolution = resolution
        self._stall_force = stall_force
        self._toward = -1 if config.end == 'a' else 1
        self._start = start
        self._first = math.nan
        self._prev: Optional[RawSample] = None
        self._still_since = math.nan
        self._still_counts = math.nan
        self.travel = 0.0
        #: None while running; then 'done' or the reason it failed.
        self.result: Optional[str] = None
        #: The encoder count on the end stop (valid once `result == 'done'`).
        self.stop_counts = math.nan

    def step(self, raw: RawSample, force: float, direction: int, now: float) -> ValveCommand:
        """
        Return the command for this sample; set `result` when the routine ends.

        `force` is the net pneumatic force towards +y [N], `direction` the encoder's count
        direction (+1 if counts grow with y), `now` the rig clock [s].
        """
        prev, self._prev = self._prev, raw
        if math.isnan(self._first):
            self._first = raw.counts
        self.travel = abs(raw.counts - self._first) * self._resolution
        if now - self._start > self._cfg.timeout:
            self.result = (f'no end stop found within {self._cfg.timeout:g} s '
                           f'(travel {self.travel:.4g} m)')
            return ALL_CLOSED
        push = self._toward * force > self._stall_force
        if push and not math.isnan(self._still_since) \
                and abs(raw.counts - self._still_counts) <= 1.0:
            if now - self._still_since >= self._cfg.stop_time:
                if self.travel < self._cfg.min_travel:
                    self.result = (f'the encoder counted {self.travel:.4g} m, less than '
                                   f'min_travel {self._cfg.min_travel:g} m, before reading still'
                                   f': frozen encoder, or the piston started on the stop (move '
                                   f'it away and home again)')
                else:
                    self.result = 'done'
                    self.stop_counts = raw.counts
                return ALL_CLOSED
        else:
            self._still_since = now if push else math.nan
            self._still_counts = raw.counts
        speed = 0.0
        if prev is not None and raw.t > prev.t:
            speed = (self._toward * direction * (raw.counts - prev.counts) * self._resolution
                     / (raw.t - prev.t))
        if speed > self._cfg.speed:
            return PUSH['b' if self._cfg.end == 'a' else 'a']
        return ALL_CLOSED if speed > 0.5 * self._cfg.speed else PUSH[self._cfg.end]
