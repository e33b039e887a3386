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
Physical invariants of the plant under random valve sequences (property-based, hypothesis).

Pressure bounds. A valve flow alone can never push a chamber above max(P, Ps) or below
min(P, P0); only the piston compressing or expanding a chamber can (an air cushion at an end
cap reaches about 1.2-1.3*Ps in random open-loop runs, which is physical). So the bound checked
at every 1 ms step is the exact envelope of (3.4.12)-(3.4.13) over that step:
    min(P, P0)*min(r, 1) <= P_next <= max(P, Ps)*max(r, 1),  r = (V/V_next)^K,
with a 1e-9 relative tolerance for float round-off only. With the piston held still (a 1e9 kg
mass moves < 1e-6 m in 1.6 s, a relative volume change < 1e-4 even in a dead volume),
P0 <= P <= Ps must hold to 1e-4 relative.
"""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from pneumatic_servo.model.params import load_cylinder
from pneumatic_servo.model.plant import Plant
from pneumatic_servo.signals import ALL_CLOSED

CYLINDERS = {name: load_cylinder(name) for name in ('hfc', 'lfc')}
MODE2 = (True, False, False, True)     # V1 + V4
MODE3 = (False, True, True, False)     # V2 + V3
ROUND_OFF = 1e-9
FIXED_VOLUME_TOL = 1e-4

names = st.sampled_from(sorted(CYLINDERS))
fractions = st.floats(0.0, 1.0)
commands = st.tuples(st.booleans(), st.booleans(), st.booleans(), st.booleans())
segments = st.lists(st.tuples(commands, st.integers(1, 40)), min_size=1, max_size=40)


def _start(plant, cyl, fy, fa, fb, v=0.0):
    g, p0, ps = cyl.geometry, cyl.gas.p0, cyl.ps
    return plant.reset(g.y_a0 + fy * g.stroke, p0 + fa * (ps - p0), p0 + fb * (ps - p0), v)


def _balanced_pa(cyl, pb, force):
    """Pa giving the net pneumatic force `force` [N] (erratum-2 Newton) for a given Pb."""
    g = cyl.geometry
    return (force + pb * g.area_b + cyl.gas.p0 * (g.area_a - g.area_b)) / g.area_a


@settings(max_examples=150, deadline=None)
@given(name=names, fy=fractions, fa=fractions, fb=fractions, v=st.floats(-0.5, 0.5),
       sequence=segments)
def test_random_valve_sequences_keep_a_physical_state(name, fy, fa, fb, v, sequence):
    cyl = CYLINDERS[name]
    g, kappa, p0, ps = cyl.geometry, cyl.gas.K, cyl.gas.p0, cyl.ps
    plant = Plant(cyl, sensors=False)
    _start(plant, cyl, fy, fa, fb, v)
    before = plant.truth
    for command, hold in sequence:
        for _ in range(hold):
            plant.step(command)
            now = plant.truth
            assert all(math.isfinite(x) for x in (now.y, now.v, now.a, now.pa, now.pb))
            assert g.y_a0 <= now.y <= g.y_b0
            for p_old, p_new, vol_old, vol_new in (
                    (before.pa, now.pa, g.volume_a(before.y), g.volume_a(now.y)),
                    (before.pb, now.pb, g.volume_b(before.y), g.volume_b(now.y))):
                r = (vol_old / vol_new) ** kappa
                assert p_new <= max(p_old, ps) * max(r, 1.0) * (1 + ROUND_OFF)
                assert p_new >= min(p_old, p0) * min(r, 1.0) * (1 - ROUND_OFF)
            before = now


@settings(max_examples=40, deadline=None)
@given(name=names, fy=fractions, fa=fractions, fb=fractions, sequence=segments)
def test_fixed_volume_pressures_stay_between_p0_and_ps(name, fy, fa, fb, sequence):
    cyl = CYLINDERS[name]
    plant = Plant(cyl, sensors=False, mass=1e9)
    _start(plant, cyl, fy, fa, fb)
    low, high = cyl.gas.p0 * (1 - FIXED_VOLUME_TOL), cyl.ps * (1 + FIXED_VOLUME_TOL)
    for command, hold in sequence:
        for _ in range(hold):
            plant.step(command)
            truth = plant.truth
            assert low <= truth.pa <= high and low <= truth.pb <= high


@settings(max_examples=40, deadline=None)
@given(name=names, fy=fractions, fb=fractions, force=st.floats(-17.0, 17.0))
def test_all_closed_at_rest_stays_at_rest(name, fy, fb, force):
    """|F_p| <= 17 N is inside the static band of both cylinders (LFC 18 N, HFC > 53 N here)."""
    cyl = CYLINDERS[name]
    g, p0, ps = cyl.geometry, cyl.gas.p0, cyl.ps
    pb = p0 + fb * (ps - p0)
    pa = _balanced_pa(cyl, pb, force)
    if not p0 <= pa <= ps:
        return
    plant = Plant(cyl, sensors=False)
    plant.reset(g.y_a0 + fy * g.stroke, pa, pb)
    start = plant.truth
    for _ in range(500):
        plant.step(ALL_CLOSED)
    end = plant.truth
    assert (end.y, end.v, end.a, end.pa, end.pb) == (start.y, 0.0, 0.0, pa, pb)


@settings(max_examples=30, deadline=None)
@given(name=names, fy=st.floats(0.2, 0.8), fb=fractions, mode=st.sampled_from([2, 3]))
def test_mode2_pushes_positive_and_mode3_negative(name, fy, fb, mode):
    """From rest with no net force, mode 2 (V1+V4) moves +y only, mode 3 (V2+V3) -y only."""
    cyl = CYLINDERS[name]
    g, p0, ps = cyl.geometry, cyl.gas.p0, cyl.ps
    pb = p0 + fb * (ps - p0)
    pa = _balanced_pa(cyl, pb, 0.0)
    if not p0 <= pa <= ps:
        return
    sign, command = (1.0, MODE2) if mode == 2 else (-1.0, MODE3)
    plant = Plant(cyl, sensors=False)
    y0 = g.y_a0 + fy * g.stroke
    plant.reset(y0, pa, pb)
    previous = y0
    for _ in range(300):
        plant.step(command)
        truth = plant.truth
        assert sign * (truth.y - previous) >= 0.0
        assert sign * truth.v >= 0.0
        previous = truth.y
    assert sign * (previous - y0) > 1e-3
