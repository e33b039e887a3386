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

"""Calibration: counts to metres and volts to pascals against hand-computed values."""

from __future__ import annotations

import math

import pytest

from pneumatic_servo.hardware.calibration import EncoderCalibration, PressureCalibration
from pneumatic_servo.hardware.config import load_rig
from pneumatic_servo.hardware.rig import RigHardware
from pneumatic_servo.hardware.sim import SimBackend

PSI = 6894.757293168361  # Pa; 1 lbf/in^2 = 0.45359237 kg * 9.80665 m/s^2 / (0.0254 m)^2
P51 = PressureCalibration(v_low=0.5, v_high=4.5, p_low=0.0, p_high=100 * PSI, tolerance=0.1)


@pytest.mark.parametrize('volts, psia', [(0.5, 0.0), (4.5, 100.0), (2.5, 50.0), (1.0, 12.5),
                                         (0.9, 10.0), (4.1, 90.0)])
def test_p51_volts_to_pascal(volts: float, psia: float) -> None:
    # 4 V span over 100 psia: 25 psi per volt above 0.5 V
    assert P51.to_pascal(volts) == pytest.approx(psia * PSI, rel=1e-12, abs=1e-6)


def test_p51_atmosphere_and_supply_volts() -> None:
    # 101325 Pa = 14.696 psia -> 0.5 + 4 * 0.14696 = 1.08783 V; 600 kPa = 87.02 psia -> 3.981 V
    assert P51.to_volts(101325.0) == pytest.approx(0.5 + 4.0 * 101325.0 / (100 * PSI))
    assert P51.to_volts(101325.0) == pytest.approx(1.08783, abs=1e-5)
    assert P51.to_volts(6e5) == pytest.approx(3.98091, abs=1e-5)
    assert P51.to_pascal(P51.to_volts(345678.9)) == pytest.approx(345678.9, rel=1e-12)
    assert P51.gain == pytest.approx(25.0 * PSI)


@pytest.mark.parametrize('volts, ok', [(0.4, True), (0.399, False), (4.6, True), (4.601, False),
                                       (0.0, False), (5.0, False), (2.0, True),
                                       (math.nan, False), (math.inf, False)])
def test_p51_plausibility_band(volts: float, ok: bool) -> None:
    assert P51.in_range(volts) is ok


@pytest.mark.parametrize('direction, counts, y', [(1, 0, 0.222), (1, 1000, 0.232),
                                                  (1, -250, 0.2195), (-1, 1000, 0.212),
                                                  (-1, -250, 0.2245)])
def test_encoder_counts_to_metres(direction: int, counts: int, y: float) -> None:
    cal = EncoderCalibration(resolution=1e-5, offset=0.222, direction=direction)
    assert cal.to_position(counts) == pytest.approx(y, abs=1e-12)
    assert cal.to_counts(y) == counts


def test_encoder_rounds_to_the_nearest_count() -> None:
    cal = EncoderCalibration(resolution=1e-5, offset=0.0, direction=1)
    assert cal.to_counts(0.0123449) == 1234
    assert cal.to_counts(0.0123451) == 1235
    assert math.isnan(cal.to_position(math.nan))


@pytest.mark.parametrize('kwargs', [{'resolution': 0.0, 'offset': 0.0, 'direction': 1},
                                    {'resolution': 1e-5, 'offset': 0.0, 'direction': 0},
                                    {'resolution': 1e-5, 'offset': math.nan, 'direction': 1}])
def test_encoder_calibration_refuses_nonsense(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        EncoderCalibration(**kwargs)


@pytest.mark.parametrize('kwargs', [
    {'v_low': 4.5, 'v_high': 0.5, 'p_low': 0.0, 'p_high': 1e5, 'tolerance': 0.1},
    {'v_low': 0.5, 'v_high': 4.5, 'p_low': 1e5, 'p_high': 1e5, 'tolerance': 0.1},
    {'v_low': 0.5, 'v_high': 4.5, 'p_low': 0.0, 'p_high': 1e5, 'tolerance': -0.1}])
def test_pressure_calibration_refuses_nonsense(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        PressureCalibration(**kwargs)


def test_loop_sample_equals_plant_truth_through_counts_and_volts() -> None:
    """Sim counts/volts through the loop's calibration give back the plant's state."""
    cfg = load_rig('rig_sim')
    backend = SimBackend(cfg, sensors=False)
    loop = RigHardware(cfg, backend, clock=lambda: 0.0)
    loop.start()
    moved = 0.0
    for _ in range(60):
        s = loop.read()
        loop.apply((True, False, False, True))  # fill A, vent B: moves towards +y
        tr = backend.truth
        moved = s.y - 0.222
        assert abs(s.y - tr.y) <= 0.5e-5 + 1e-12
        assert s.pa == pytest.approx(tr.pa, rel=1e-12)
        assert s.pb == pytest.approx(tr.pb, rel=1e-12)
        assert s.ps == pytest.approx(cfg.cylinder.ps, rel=1e-12)
        assert s.t == pytest.approx(tr.t)
    assert moved > 1e-4  # the check covered a moving piston and changing pressures
