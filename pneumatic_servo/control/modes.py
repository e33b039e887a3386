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
The valve mode tables of all controllers, in one place.

A mode is a `ValveCommand` (u1, u2, u3, u4): V1 fills chamber A from the supply, V2 vents A,
V3 fills B, V4 vents B. Modes are numbered from 1 as in the thesis; a table is a tuple whose
index i holds mode i + 1.

- SMC3 (thesis 4.2.1 and 3.5): 1 all closed, 2 A fills and B vents (push), 3 A vents and B
  fills (pull).
- SMC7 (Table 4.2.1): 1 closed, 2 A fills/B closed, 3 A vents/B closed, 4 A closed/B vents,
  5 A closed/B fills, 6 = SMC3 mode 2, 7 = SMC3 mode 3.
- DVMPC M1-M9 (Table 4.4.1 as corrected by notes.md erratum 8): M1 closed, M2 A fills,
  M3 A vents, M4 B vents, M5 B fills, M6 A fills/B vents, M7 A vents/B fills, M8 both vent,
  M9 both fill (excluded from the search for safety, 4.4.2).
"""

from __future__ import annotations

from pneumatic_servo.signals import ValveCommand

_CLOSED: ValveCommand = (False, False, False, False)
_A_FILL: ValveCommand = (True, False, False, False)
_A_VENT: ValveCommand = (False, True, False, False)
_B_VENT: ValveCommand = (False, False, False, True)
_B_FILL: ValveCommand = (False, False, True, False)
_PUSH: ValveCommand = (True, False, False, True)
_PULL: ValveCommand = (False, True, True, False)
_BOTH_VENT: ValveCommand = (False, True, False, True)
_BOTH_FILL: ValveCommand = (True, False, True, False)

#: SMC3 modes 1-3 (index = mode - 1).
SMC3_MODES: tuple[ValveCommand, ...] = (_CLOSED, _PUSH, _PULL)

#: SMC7 modes 1-7 (index = mode - 1), Table 4.2.1.
SMC7_MODES: tuple[ValveCommand, ...] = (
    _CLOSED, _A_FILL, _A_VENT, _B_VENT, _B_FILL, _PUSH, _PULL)

#: DVMPC modes M1-M9 (index = mode - 1), notes.md erratum 8.
DVMPC_MODES: tuple[ValveCommand, ...] = (
    _CLOSED, _A_FILL, _A_VENT, _B_VENT, _B_FILL, _PUSH, _PULL, _BOTH_VENT, _BOTH_FILL)

#: The DVMPC modes the optimiser may choose, M1-M8 (4.4.4): M9 (both fill) is excluded.
DVMPC_ALLOWED: tuple[ValveCommand, ...] = DVMPC_MODES[:8]


def command(table: tuple[ValveCommand, ...], mode: int) -> ValveCommand:
    """Return the valve command of 1-based `mode` in `table`; ValueError if it has none."""
    if isinstance(mode, bool) or not isinstance(mode, int) or not 1 <= mode <= len(table):
        raise ValueError(f'mode {mode!r} is not in this table: valid modes are 1..{len(table)}')
    return table[mode - 1]


def mode_of(table: tuple[ValveCommand, ...], cmd: ValveCommand) -> int:
    """Return the 1-based mode of valve command `cmd` in `table`; ValueError if absent."""
    key = tuple(bool(u) for u in cmd)
    try:
        return table.index(key) + 1
    except ValueError:
        raise ValueError(f'valve command {key} is not a mode of this table') from None
