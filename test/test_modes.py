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

"""The mode tables against the thesis' printed tables (4.2.1, Table 4.2.1, erratum 8)."""

import pytest

from pneumatic_servo.control.modes import (
    command,
    DVMPC_ALLOWED,
    DVMPC_MODES,
    mode_of,
    SMC3_MODES,
    SMC7_MODES,
)


def _bits(rows):
    """Turn the printed rows u1..u4 (one string of 0/1 per valve) into per-mode commands."""
    return tuple(tuple(row[m] == '1' for row in rows) for m in range(len(rows[0])))


def test_smc3_modes_match_section_4_2_1():
    # Mode 1: all closed; mode 2: u1 = u4 = 1 (A charges, B discharges); mode 3: u2 = u3 = 1.
    assert SMC3_MODES == ((False, False, False, False), (True, False, False, True),
                          (False, True, True, False))


def test_smc7_modes_match_table_4_2_1():
    # Rows u1..u4 of Table 4.2.1 as printed, columns modes 1..7.
    printed = ('0100010', '0010001', '0000101', '0001010')
    assert SMC7_MODES == _bits(printed)


def test_dvmpc_modes_match_erratum_8():
    # M1..M9 as (u1,u2,u3,u4) in notes.md erratum 8.
    printed = ['0000', '1000', '0100', '0001', '0010', '1001', '0110', '0101', '1010']
    assert DVMPC_MODES == tuple(tuple(c == '1' for c in m) for m in printed)
    assert DVMPC_ALLOWED == DVMPC_MODES[:8]
    assert (True, False, True, False) not in DVMPC_ALLOWED


def test_tables_agree_with_each_other():
    # SMC7 mode 6 = SMC3 mode 2 and SMC7 mode 7 = SMC3 mode 3 (4.2.2); DVMPC M1-M7 = SMC7 1-7.
    assert SMC7_MODES[5] == SMC3_MODES[1] and SMC7_MODES[6] == SMC3_MODES[2]
    assert DVMPC_MODES[:7] == SMC7_MODES


def test_no_mode_fills_and_vents_one_chamber():
    for u1, u2, u3, u4 in DVMPC_MODES:
        assert not (u1 and u2) and not (u3 and u4)


@pytest.mark.parametrize('table', [SMC3_MODES, SMC7_MODES, DVMPC_MODES])
def test_command_and_mode_of_are_inverse(table):
    for mode in range(1, len(table) + 1):
        assert mode_of(table, command(table, mode)) == mode


def test_helpers_refuse_what_is_not_in_the_table():
    with pytest.raises(ValueError, match='1..3'):
        command(SMC3_MODES, 4)
    with pytest.raises(ValueError):
        command(SMC7_MODES, 0)
    with pytest.raises(ValueError, match='not a mode'):
        mode_of(SMC3_MODES, (True, False, False, False))
    assert mode_of(SMC7_MODES, (1, 0, 0, 0)) == 2
