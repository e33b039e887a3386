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

"""Hand-computed cases of the plant: valve timing, choked filling, friction limits, sensors."""

from __future__ import annotations

import dataclasses
import math
import statistics

import pytest

from pneumatic_servo.model.friction import kinetic, static_limits
from pneumatic_servo.model.params import load_cylinder
from pneumatic_servo.model.plant import Plant
from pneumatic_servo.model.sensors import Sensors
from pneumatic_servo.model.valves import advance_pressure
from pneumatic_servo.signals import ALL_CLOSED

HFC = load_cylinder('hfc')
LFC = load_cylinder('lfc')
P0 = 101325.0
PS = 600e3
KRT = 1.4 * 287.0 * 293.15
V1 = (True, False, False, False)
MODE2 = (True, False, False, True)     # V1 + V4: A fills, B vents
MODE3 = (False, True, True, False)     # V2 + V3: A vents, B fills


def test_valve_opens_in_four_samples_and_closes_in_two():
    plant = Plant(HFC, sensors=False)
    plant.reset(HFC.geometry.y_b0)       # at the B stop: filling A pushes into the stop
    states, pressures = [], []
    for u in [V1] * 5 + [ALL_CLOSED] * 3:
        plant.step(u)
        states.append(plant.truth.valve_state[0])
        pressures.append(plant.truth.pa)
    assert states == [0.25, 0.5, 0.75, 1.0, 1.0, 0.5, 0.0, 0.0]
    assert pressures[:3] == [P0, P0, P0]             # no flow before the state reaches 1
    assert pressures[3] > P0                         # first flow in the 4th period
    assert pressures[4] > pressures[3]
    assert pressures[5] == pressures[4]              # flow stops once the state leaves 1
    assert plant.truth.valve_state[1:] == (0.0, 0.0, 0.0)


@pytest.mark.parametrize('side', ['a', 'b'])
def test_choked_fill_rate_of_a_fixed_chamber(side):
    """dP/dt = K*R*T*c_choked*Ps/V: (3.4.12) at dy/dt = 0 with the choked branch of (3.6.8)."""
    g = HFC.geometry
    # piston at the far stop: the filled chamber at its largest (dead volume + full stroke) and
    # pushed into the stop, so its volume stays fixed (the thesis valve-identification set-up)
    y, cmd, c_choked = (g.y_b0, MODE2, 1.97e-8) if side == 'a' else (g.y_a0, MODE3, 2.30e-8)
    volume = 1e-5 + math.pi * 0.0125 ** 2 * 0.6
    rate = KRT * c_choked * PS / volume               # Pa/s
    plant = Plant(HFC, sensors=False)
    plant.reset(y)
    for _ in range(3):
        plant.step(cmd)
    previous = getattr(plant.truth, 'p' + side)
    assert previous == P0
    rises = []
    while previous + rate * HFC.dt < 0.29 * PS:
        plant.step(cmd)
        now = getattr(plant.truth, 'p' + side)
        rises.append(now - previous)
        previous = now
        assert plant.truth.y == y and plant.truth.v == 0.0
    assert len(rises) >= 5
    for rise in rises:
        assert rise == pytest.approx(rate * HFC.dt, rel=1e-9)


def test_fixed_volume_updates_are_exact_and_never_overshoot():
    volume = 1e-4
    gain = KRT / volume
    valve = HFC.valves.a
    args = (PS, P0, valve.c_fill, valve.c_choked_fill, valve.zeta_choked, valve.c_dis)
    # venting: P - P0 decays with rate gain*c_dis
    vented = advance_pressure(4e5, 0.01, gain, False, True, *args)
    assert vented == pytest.approx(P0 + (4e5 - P0) * math.exp(-gain * 4.65e-9 * 0.01), rel=1e-12)
    assert advance_pressure(4e5, 100.0, gain, False, True, *args) >= P0
    # unchoked filling: sqrt(Ps - P) falls linearly at gain*c_fill/2, Ps reached in finite time
    w0 = math.sqrt(PS - 3e5)
    filled = advance_pressure(3e5, 1e-3, gain, True, False, *args)
    assert PS - filled == pytest.approx((w0 - 0.5 * gain * 3.74e-6 * 1e-3) ** 2, rel=1e-9)
    assert advance_pressure(3e5, 10.0, gain, True, False, *args) == PS
    # choked -> unchoked within one call: the crossing of zeta*Ps is located exactly
    t_cross = (0.29 * PS - 1.5e5) / (gain * 1.97e-8 * PS)
    h = t_cross + 1e-3
    after = advance_pressure(1.5e5, h, gain, True, False, *args)
    expected = PS - (math.sqrt(PS - 0.29 * PS) - 0.5 * gain * 3.74e-6 * 1e-3) ** 2
    assert after == pytest.approx(expected, rel=1e-9)
    # backflow above Ps returns towards Ps, never below it
    assert PS <= advance_pressure(7e5, 1e-3, gain, True, False, *args) < 7e5
    # both valves of one chamber open: stays between P and the equilibrium in [P0, Ps]
    both = advance_pressure(P0, 1.0, gain, True, True, *args)
    assert P0 < both < PS


def test_static_friction_limits_of_the_worked_example():
    """3.5: 66.1 N at dP = +0.14 MPa, -71.1 N at -0.14 MPa (to the published rounding)."""
    assert static_limits(HFC.friction, 0.14e6)[1] == pytest.approx(66.1, abs=0.1)
    assert static_limits(HFC.friction, -0.14e6)[0] == pytest.approx(-71.1, abs=0.1)
    assert HFC.friction.static_limits(0.0) == (-56.9, 56.7)
    assert LFC.friction.static_limits(3e5) == (-18.0, 18.0)


def test_kinetic_friction_never_pushes_along_the_motion():
    fr = HFC.friction
    # published linear terms at dP = -0.5 MPa: F_c,p = 26.3 - 99.5 < 0 -> bounded to 0
    assert kinetic(fr, 0.1, -5e5) == 0.0
    assert kinetic(fr, -0.1, 5e5) == 0.0
    # unbounded region, by hand: v = 0.2 m/s, dP = 0.1 MPa
    fs, fc = 56.7 + 6.66e-5 * 1e5, 26.3 + 1.99e-4 * 1e5
    assert kinetic(fr, 0.2, 1e5) == pytest.approx(
        fc + (fs - fc) * math.exp(-(0.2 / 0.0189) ** 2) + 35.40 * 0.2, rel=1e-12)
    fs, fc = -56.9 + 1.01e-4 * 1e5, -24.4 + 2.28e-4 * 1e5
    assert kinetic(fr, -0.01, 1e5) == pytest.approx(
        fc + (fs - fc) * math.exp(-(0.01 / 0.0189) ** 2) - 42.01 * 0.01, rel=1e-12)
    # continuity with the static limit at v -> 0
    assert kinetic(fr, 1e-9, 2e4) == pytest.approx(static_limits(fr, 2e4)[1], rel=1e-6)
    with pytest.raises(ValueError):
        kinetic(fr, 0.0, 0.0)


def _hold_closed(plant, steps):
    start = plant.truth
    for _ in range(steps):
        plant.step(ALL_CLOSED)
    return start, plant.truth


@pytest.mark.parametrize('dp,moves', [(130e3, 0), (137e3, 1), (-143e3, 0), (-149e3, -1)])
def test_hfc_force_below_static_limit_stays_at_rest(dp, moves):
    """Sticks while A*dP lies inside [F_s,n(dP), F_s,p(dP)], by hand about [-145.9, 133.6] kPa."""
    plant = Plant(HFC, sensors=False)
    y0 = 0.3
    plant.reset(y0, pa=3e5 + dp, pb=3e5)
    start, end = _hold_closed(plant, 300)
    if moves == 0:
        assert (end.y, end.v, end.a, end.pa, end.pb) == (y0, 0.0, 0.0, start.pa, start.pb)
    else:
        assert (end.y - y0) * moves > 1e-4


@pytest.mark.parametrize('force,moves', [(17.0, 0), (-17.0, 0), (19.0, 1), (-19.0, -1)])
def test_lfc_force_below_static_limit_stays_at_rest(force, moves):
    """Classical law, Fs = 18 N, with the rod-side atmospheric term of erratum 2."""
    g = LFC.geometry
    pb = 3e5
    pa = (force + pb * g.area_b + P0 * (g.area_a - g.area_b)) / g.area_a
    plant = Plant(LFC, sensors=False)
    plant.reset(0.15, pa=pa, pb=pb)
    start, end = _hold_closed(plant, 300)
    if moves == 0:
        assert (end.y, end.v, end.pa, end.pb) == (0.15, 0.0, start.pa, start.pb)
    else:
        assert (end.y - 0.15) * moves > 1e-4


def test_newton_with_atmospheric_rod_term():
    """LFC at P0 on both sides has no net pneumatic force: a = -F_f(v)/M (erratum 2)."""
    plant = Plant(LFC, sensors=False)
    plant.reset(0.15, v=0.5)
    friction = 13.0 + 5.0 * math.exp(-(0.5 / 0.0189) ** 2) + 44.0 * 0.5
    assert plant.truth.a == pytest.approx(-friction / 2.14, rel=1e-12)
    heavy = Plant(LFC, sensors=False, mass=4.28)
    heavy.reset(0.15, v=0.5)
    assert heavy.truth.a == pytest.approx(-friction / 4.28, rel=1e-12)


@pytest.mark.parametrize('cyl', [HFC, LFC], ids=['hfc', 'lfc'])
def test_end_stop_is_inelastic_and_holds(cyl):
    plant = Plant(cyl, sensors=False)
    plant.reset(cyl.geometry.y_b0 - 0.05, pa=3e5, pb=3e5)
    for _ in range(1500):
        plant.step(MODE2)
        assert plant.truth.y <= cyl.geometry.y_b0
    truth = plant.truth
    assert truth.y == cyl.geometry.y_b0 and truth.v == 0.0 and truth.a == 0.0
    assert truth.pa == pytest.approx(PS, rel=1e-3) and truth.pb == pytest.approx(P0, rel=2e-3)


def test_substeps_converge():
    """Check the 1 ms step against a 16x finer integration on a 0.3 s mode-2/3 move."""
    runs = []
    for substeps in (1, 16):
        plant = Plant(LFC, sensors=False, substeps=substeps)
        plant.reset(0.1, pa=2e5, pb=2e5)
        for k in range(300):
            plant.step(MODE2 if k < 150 else MODE3)
        runs.append(plant.truth)
    coarse, fine = runs
    assert coarse.y == pytest.approx(fine.y, abs=1e-3)
    assert coarse.pa == pytest.approx(fine.pa, rel=2e-2)
    assert coarse.pb == pytest.approx(fine.pb, rel=2e-2)


def _samples(seed, n=300, sensors=None):
    plant = Plant(HFC, seed=seed, sensors=sensors)
    plant.reset(0.3, pa=2e5, pb=2e5)
    return [plant.step(MODE2 if k % 100 < 50 else MODE3) for k in range(n)]


def test_same_seed_same_samples_different_seed_different_noise():
    first, again, other = _samples(1), _samples(1), _samples(2)
    assert first == again
    assert [s.pa for s in first] != [s.pa for s in other]
    assert [s.ps for s in first] != [s.ps for s in other]
    plant = Plant(HFC, seed=1)
    plant.reset(0.3, pa=2e5, pb=2e5)
    plant.step(MODE2)
    plant.reset(0.3, pa=2e5, pb=2e5)      # reset restarts the noise stream from the seed
    assert [plant.step(MODE2 if k % 100 < 50 else MODE3) for k in range(300)] == first


def test_encoder_quantisation_and_disabled_sensors():
    for sample in _samples(3):
        counts = sample.y / 1e-5
        assert abs(counts - round(counts)) < 1e-6
    plant = Plant(HFC, sensors=False)
    plant.reset(0.3000049)
    assert plant.sample.y == 0.3000049
    sample = plant.step(MODE2)
    truth = plant.truth
    assert (sample.y, sample.pa, sample.pb, sample.ps) == (truth.y, truth.pa, truth.pb, PS)
    quantised = Plant(HFC, sensors=True)
    assert quantised.reset(0.3000049).y == pytest.approx(0.30000, abs=1e-12)
    assert quantised.reset(0.3000051).y == pytest.approx(0.30001, abs=1e-12)


def test_rc_filter_step_response_and_noise_level():
    quiet = dataclasses.replace(HFC.sensors, pressure_noise_std=0.0)
    chain = Sensors(quiet, 1e-3, seed=0)
    chain.reset(0.1, 1e5, 1e5, PS)
    for n in range(1, 11):
        _, pa, _, _ = chain.measure(0.1, 2e5, 1e5, PS)
        assert pa == pytest.approx(2e5 - 1e5 * math.exp(-2 * math.pi * 95.0 * 1e-3 * n),
                                   rel=1e-12)
    # white noise of std s through the filter: stationary std s*sqrt(alpha/(2 - alpha))
    noisy = Sensors(HFC.sensors, 1e-3, seed=5)
    noisy.reset(0.1, 3e5, 3e5, PS)
    readings = [noisy.measure(0.1, 3e5, 3e5, PS)[1] for _ in range(20000)]
    alpha = 1.0 - math.exp(-2 * math.pi * 95.0 * 1e-3)
    assert statistics.pstdev(readings) == pytest.approx(690.0 * math.sqrt(alpha / (2 - alpha)),
                                                        rel=0.05)
    assert statistics.fmean(readings) == pytest.approx(3e5, abs=30.0)


def test_reset_validates_and_leaves_state_untouched():
    plant = Plant(HFC, sensors=False)
    plant.reset(0.3, pa=2e5, pb=3e5, v=0.1)
    for _ in range(5):
        plant.step(MODE2)
    before, sample = plant.truth, plant.sample
    g = HFC.geometry
    bad = [{'y': g.y_a0 - 1e-4}, {'y': g.y_b0 + 1e-4}, {'y': float('nan')},
           {'y': 0.3, 'pa': 600.0}, {'y': 0.3, 'pb': 1e6}, {'y': 0.3, 'pa': float('inf')},
           {'y': 0.3, 'v': 50.0}]
    for kwargs in bad:
        name = [k for k in kwargs if k != 'y'] or ['y']
        with pytest.raises(ValueError, match=rf'reset: {name[-1]} = .* is out of range \['):
            plant.reset(**kwargs)
        assert plant.truth == before and plant.sample == sample and plant.t == 0.005
    with pytest.raises(ValueError, match='mass'):
        Plant(HFC, mass=0.0)
    with pytest.raises(ValueError, match='substeps'):
        Plant(HFC, substeps=0)
    with pytest.raises(ValueError, match='sensors'):
        Plant(HFC, sensors='yes')


def test_time_advances_by_dt():
    plant = Plant(LFC)
    assert plant.reset(0.1).t == 0.0
    for k in range(1, 4):
        assert plant.step(ALL_CLOSED).t == pytest.approx(k * 1e-3, abs=1e-15)
    assert plant.t == plant.sample.t == plant.truth.t
