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
The in-memory signals every core component exchanges, in SI units (REP 103).

One sample per control period flows plant/DAQ -> controller -> plant/DAQ -> metrics.
These classes carry no ROS types; `pneumatic_servo.wire.interface` maps them to messages.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Tuple

#: Four valve commands (V1 fills A, V2 vents A, V3 fills B, V4 vents B), True = energised.
ValveCommand = Tuple[bool, bool, bool, bool]

#: All valves de-energised.
ALL_CLOSED: ValveCommand = (False, False, False, False)


@dataclass(frozen=True, slots=True)
class Sample:
    """
    What a real rig measures at one sampling instant: all a controller may see.

    Times in s, position in m (encoder frame of the cylinder config), pressures in Pa absolute.
    """

    t: float
    y: float
    pa: float
    pb: float
    ps: float


@dataclass(frozen=True, slots=True)
class Truth:
    """
    The simulated plant's true state at the same instant, for logging and diagnosis only.

    Controllers must never read it, except the `ideal` estimator that exists for diagnosis.
    """

    t: float
    y: float
    v: float
    a: float
    pa: float
    pb: float
    valve_state: Tuple[float, float, float, float]


@dataclass(frozen=True, slots=True)
class Reference:
    """The desired position (m), velocity (m/s) and acceleration (m/s^2) at time t (s)."""

    t: float
    y: float
    v: float = 0.0
    a: float = 0.0
