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
Raw DAQ values to SI and back: encoder counts to metres, sensor volts to pascals.

Both maps are affine and exactly invertible (up to the count quantisation), so the sim backend
produces counts and volts with the inverse of the very calibration the loop applies.
"""

from __future__ import annotations

from dataclasses import dataclass
import math


@dataclass(frozen=True, slots=True)
class EncoderCalibration:
    """
    Linear encoder: y = offset + direction * resolution * counts.

    `resolution` [m] per count after quadrature decoding, `offset` [m] the position at count 0
    (where the piston is when the counter task starts), `direction` +1 or -1 (-1 when the
    encoder counts down as the piston moves towards chamber B, i.e. as y grows).
    """

    resolution: float
    offset: float
    direction: int

    def __post_init__(self) -> None:
        """Refuse a non-positive resolution or a direction other than +-1."""
        if not (math.isfinite(self.resolution) and self.resolution > 0.0):
            raise ValueError(f'encoder resolution {self.resolution!r} m must be > 0')
        if self.direction not in (1, -1):
            raise ValueError(f'encoder direction {self.direction!r} must be +1 or -1')
        if not math.isfinite(self.offset):
            raise ValueError(f'encoder offset {self.offset!r} m must be finite')

    def to_position(self, counts: float) -> float:
        """Return the position [m] of an encoder count (NaN stays NaN)."""
        return self.offset + self.direction * self.resolution * counts

    def to_counts(self, y: float) -> int:
        """Return the count the encoder shows at position y [m] (nearest count)."""
        return round((y - self.offset) / (self.direction * self.resolution))


@dataclass(frozen=True, slots=True)
class PressureCalibration:
    """
    Linear voltage-output pressure sensor with a plausibility band.

    The sensor outputs `v_low` [V] at `p_low` [Pa abs] and `v_high` at `p_high`; a reading outside
    [v_low - tolerance, v_high + tolerance] cannot come from a working sensor (a broken wire
    reads about 0 V, a short to the supply about 5 V) and is a sensor fault.
    """

    v_low: float
    v_high: float
    p_low: float
    p_high: float
    tolerance: float

    def __post_init__(self) -> None:
        """Refuse a non-increasing or non-finite scale and a negative tolerance."""
        values = (self.v_low, self.v_high, self.p_low, self.p_high, self.tolerance)
        if not all(math.isfinite(x) for x in values):
            raise ValueError(f'pressure calibration values must be finite, got {values}')
        if not (self.v_high > self.v_low and self.p_high > self.p_low):
            raise ValueError(f'pressure calibration must increase: {self.v_low}..{self.v_high} V'
                             f' -> {self.p_low}..{self.p_high} Pa')
        if self.tolerance < 0.0:
            raise ValueError(f'pressure tolerance {self.tolerance} V must be >= 0')

    @property
    def gain(self) -> float:
        """Sensitivity [Pa/V]."""
        return (self.p_high - self.p_low) / (self.v_high - self.v_low)

    @property
    def valid_volts(self) -> tuple[float, float]:
        """Return the band [V] a working sensor's output stays in."""
        return self.v_low - self.tolerance, self.v_high + self.tolerance

    def to_pascal(self, volts: float) -> float:
        """Return the pressure [Pa abs] for a sensor output [V] (extrapolated outside the span)."""
        return self.p_low + (volts - self.v_low) * self.gain

    def to_volts(self, pressure: float) -> float:
        """Return the sensor output [V] at a pressure [Pa abs] (the inverse of `to_pascal`)."""
        return self.v_low + (pressure - self.p_low) / self.gain

    def in_range(self, volts: float) -> bool:
        """Return True if the reading is finite and inside `valid_volts`."""
        low, high = self.valid_volts
        return low <= volts <= high
