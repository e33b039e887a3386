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

"""SMC3/SMC7/SMCI3/SMCI7: region mapping, the E1 rule, the dwell, anti-windup, gains, registry."""

import math

import pytest

from pneumatic_servo.control.modes import SMC3_MODES, SMC7_MODES
from pneumatic_servo.control.registry import available_controllers, CONTROLLERS, make_controller
from pneumatic_servo.control.smc import load_gains, SlidingModeController
from pneumatic_servo.errors import ConfigError
from pneumatic_servo.model.params import load_cylinder
from pneumatic_servo.signals import Reference, Sample, Truth

DT = 1e-3
P0 = 101325.0
PS = 6e5
# Published gains (notes.md), typed here by hand; SMCI's eps/beta in m s.
SMC = {'omega': 40.0, 'zeta': 0.6, 'eps': 0.5e-3}
SMC7 = dict(SMC, beta=2e-3, tau=0.010)
SMCI = {'omega': 5.0, 'zeta': 5.0, 'eps': 5e-3, 'e_limit': 10e-3}
SMCI7 = dict(SMCI, beta=20e-3, tau=0.010)
GAINS = {'smc3': SMC, 'smc7': SMC7, 'smci3': SMCI, 'smci7': SMCI7}


def _ideal(name, **extra):
    """Return a controller whose e' and e'' are set by hand through the ideal estimator."""
    return SlidingModeController(name, p0=P0, dt=DT, estimator='ideal', **{**GAINS[name], **extra})


def _step(c, t, e, v=0.0, a=0.0, pa=2e5, pb=2e5, ps=PS):
    """Answer one sample with error e = y - y_d (y_d = 0, so e is exact) and true v, a."""
    c.observe_truth(Truth(t=t, y=e, v=v, a=a, pa=pa, pb=pb, valve_state=(0.0,) * 4))
    return c.step(Sample(t=t, y=e, pa=pa, pb=pb, ps=ps), Reference(t=t, y=0.0))


def _mode(table, cmd):
    return table.index(cmd) + 1


@pytest.mark.parametrize('e, v, a, mode', [
    (-0.6e-3, 0.0, 0.0, 2),     # s = e < -eps: push
    (0.6e-3, 0.0, 0.0, 3),      # s > eps: pull
    (0.4e-3, 0.0, 0.0, 1),
    (-0.4e-3, 0.0, 0.0, 1),
    (0.0, 0.01, 0.0, 1),        # s = 2*0.6/40*0.01 = 0.3 mm
    (0.3e-3, 0.01, 0.0, 3),     # s = 0.6 mm
    (0.3e-3, -0.01, 0.0, 1),    # s = 0
    (0.0, 0.0, -1.28, 2),       # s = -1.28/1600 = -0.8 mm
])
def test_smc3_regions(e, v, a, mode):
    c = _ideal('smc3')
    assert _mode(SMC3_MODES, _step(c, 0.0, e, v, a)) == mode
    assert c.internals()['s'] == pytest.approx(a / 1600.0 + 0.03 * v + e, abs=1e-12)


def test_smc3_deadband_is_closed():
    # (4.2.10): -eps <= s <= eps is mode 1.
    c = _ideal('smc3')
    for e in (0.5e-3, -0.5e-3):
        assert _step(c, 0.0, e) == SMC3_MODES[0]


def test_smc3_regions_with_the_filtered_estimator_at_rest():
    # At rest the filtered estimates are exactly zero, so s = e.
    for e, mode in ((-0.7e-3, 2), (0.7e-3, 3), (0.2e-3, 1)):
        c = SlidingModeController('smc3', p0=P0, dt=DT, **SMC)
        for k in range(50):
            cmd = c.step(Sample(k * DT, 0.3 + e, 2e5, 2e5, PS), Reference(k * DT, 0.3))
        assert _mode(SMC3_MODES, cmd) == mode
        assert c.internals()['v_est'] == 0.0


def test_smci_surface_and_regions():
    # s = e''/125 + 0.6 e' + 15 e + I, I = e*dt after the first sample.
    c = _ideal('smci3')
    assert _mode(SMC3_MODES, _step(c, 0.0, 0.4e-3)) == 3          # 6.0 mm s + tiny I
    assert c.internals()['s'] == pytest.approx(15 * 0.4e-3 + 0.4e-3 * DT, rel=1e-12)
    c = _ideal('smci3')
    assert _mode(SMC3_MODES, _step(c, 0.0, 0.3e-3)) == 1          # 4.5 mm s
    c = _ideal('smci3')
    assert _mode(SMC3_MODES, _step(c, 0.0, 0.0, v=-0.01)) == 2    # -6 mm s
    c = _ideal('smci3')
    assert _mode(SMC3_MODES, _step(c, 0.0, 0.0, a=0.7)) == 3      # 5.6 mm s


@pytest.mark.parametrize('e, pa, pb, ps, mode', [
    (-1e-3, 2e5, 2e5, PS, 2),   # E1 = 701325 - 4e5 > 0: A fills, B closed
    (-1e-3, 4e5, 4e5, PS, 4),   # E1 = -98675 < 0: A closed, B vents
    (1e-3, 2e5, 2e5, PS, 5),    # E1 > 0: A closed, B fills
    (1e-3, 4e5, 4e5, PS, 3),    # E1 < 0: A vents, B closed
    (-1e-3, 3.2e5, 3.2e5, 6e5, 2),   # E1 = 61325 with the measured Ps ...
    (-1e-3, 3.2e5, 3.2e5, 5e5, 4),   # ... and -38675 when the supply reads 0.5 MPa
    (-2e-3, 2e5, 2e5, PS, 2),   # s = -beta is still the small-force region
    (2e-3, 4e5, 4e5, PS, 3),    # s = beta likewise
    (-2.1e-3, 2e5, 2e5, PS, 6),
    (2.1e-3, 2e5, 2e5, PS, 7),
    (0.5e-3, 2e5, 2e5, PS, 1),
])
def test_smc7_e1_rule(e, pa, pb, ps, mode):
    c = _ideal('smc7')
    assert _mode(SMC7_MODES, _step(c, 0.0, e, pa=pa, pb=pb, ps=ps)) == mode
    assert c.internals()['e1'] == pytest.approx((ps + P0) - (pa + pb))


@pytest.mark.parametrize('name', ['smc7', 'smci7'])
def test_smc7_dwell_refuses_a_candidate_change_inside_tau(name):
    c = _ideal(name)
    e = -1e-3   # s = -1 mm (SMC7) or -15 mm s (SMCI7): inside -beta <= s < -eps for both
    low, high = {'pa': 2e5, 'pb': 2e5}, {'pa': 4e5, 'pb': 4e5}   # E1 > 0, E1 < 0
    assert _mode(SMC7_MODES, _step(c, 0.0, e, **low)) == 2
    for k in range(1, 10):       # E1 now asks for mode 4, but mode 2 began only k ms ago
        assert _mode(SMC7_MODES, _step(c, k * DT, e, **high)) == 2
    assert _mode(SMC7_MODES, _step(c, 10 * DT, e, **high)) == 4   # held for tau = 10 ms
    assert _mode(SMC7_MODES, _step(c, 11 * DT, e, **low)) == 4
    # A change of region is never delayed.
    assert _mode(SMC7_MODES, _step(c, 12 * DT, -e, **low)) == 5
    assert _mode(SMC7_MODES, _step(c, 13 * DT, -e, **high)) == 5
    assert _mode(SMC7_MODES, _step(c, 14 * DT, 0.0, **high)) == 1


def test_smc7_tau_zero_switches_at_once():
    c = _ideal('smc7', tau=0.0)
    assert _mode(SMC7_MODES, _step(c, 0.0, -1e-3, pa=2e5, pb=2e5)) == 2
    assert _mode(SMC7_MODES, _step(c, DT, -1e-3, pa=4e5, pb=4e5)) == 4


@pytest.mark.parametrize('name', ['smci3', 'smci7'])
def test_integral_stays_bounded_over_a_long_constant_error(name):
    c = SlidingModeController(name, p0=P0, dt=DT, **GAINS[name])
    limit = GAINS[name]['e_limit']
    for k in range(10000):       # 10 s at e = +50 mm: unbounded, the integral would be 0.5 m s
        c.step(Sample(k * DT, 0.35, 2e5, 2e5, PS), Reference(k * DT, 0.3))
        assert abs(c.internals()['e_int']) <= limit
    assert c.internals()['e_int'] == limit
    # Clamping, not hidden windup: the integral unwinds on the first sample of opposite error.
    c.step(Sample(10.0, 0.25, 2e5, 2e5, PS), Reference(10.0, 0.3))
    assert c.internals()['e_int'] == pytest.approx(limit - 0.05 * DT, rel=1e-12)


def test_smc_has_no_integral_and_fixed_internal_names():
    assert _ideal('smc3').internal_names == ('s', 'mode', 'e', 'v_est', 'a_est')
    assert _ideal('smc7').internal_names == ('s', 'mode', 'e', 'v_est', 'a_est', 'e1')
    assert _ideal('smci3').internal_names == ('s', 'mode', 'e', 'v_est', 'a_est', 'e_int')
    c = _ideal('smci7')
    assert tuple(c.internals()) == c.internal_names == (
        's', 'mode', 'e', 'v_est', 'a_est', 'e1', 'e_int')
    _step(c, 0.0, 1e-3)
    assert all(isinstance(x, float) for x in c.internals().values())


def test_reset_returns_to_mode_1_and_clears_the_integral():
    c = _ideal('smci7')
    for k in range(100):
        _step(c, k * DT, 5e-3)
    c.reset()
    assert c.internals()['mode'] == 1.0 and c.internals()['e_int'] == 0.0


def test_config_holds_the_published_gains():
    for name, gains in GAINS.items():
        loaded = load_gains(name)
        assert loaded == pytest.approx({**gains, 'cutoff': 50.0}, rel=1e-12)


def _write(tmp_path, text):
    path = tmp_path / 'controllers.yaml'
    path.write_text(text)
    return path


_GOOD = """
estimator:
  cutoff: {value: 50.0, unit: Hz, source: s}
smc7:
  omega: {value: 40.0, unit: rad/s, source: s}
  zeta: {value: 0.6, unit: '1', source: s}
  eps: {value: EPS, unit: UNIT, source: s}
  beta: {value: 0.002, unit: m, source: s}
  tau: {value: 0.01, unit: s, source: s}
"""


@pytest.mark.parametrize('eps, unit, match', [
    ('-0.0005', 'm', r'controllers.yaml: smc7.eps = -0.0005 m is out of range \(0, 0.1\]'),
    ('.nan', 'm', r'smc7.eps = nan m is out of range'),
    ('0.0005', 'mm', r"smc7.eps has unit 'mm', expected 'm'"),
    ('0.003', 'm', r'smc7.beta = 0.002 m must exceed smc7.eps = 0.003 m'),
])
def test_bad_config_values_are_config_errors(tmp_path, eps, unit, match):
    path = _write(tmp_path, _GOOD.replace('EPS', eps).replace('UNIT', unit))
    with pytest.raises(ConfigError, match=match):
        load_gains('smc7', path)


def test_config_refuses_unknown_and_missing_gains(tmp_path):
    good = _GOOD.replace('EPS', '0.0005').replace('UNIT', 'm')
    assert load_gains('smc7', _write(tmp_path, good))['eps'] == 0.0005
    with pytest.raises(ConfigError, match='unknown key.*e_limit'):
        extra = '  e_limit: {value: 1, unit: m s, source: s}\n'
        load_gains('smc7', _write(tmp_path, good + extra))
    with pytest.raises(ConfigError, match='missing field smc7.tau'):
        load_gains('smc7', _write(tmp_path, good.replace('  tau:', '  #')))


HFC = load_cylinder('hfc')


def test_overrides_apply_in_si_and_are_validated():
    c = make_controller('smc3', HFC, estimator='ideal', overrides={'eps': 1e-3})
    assert _mode(SMC3_MODES, _step(c, 0.0, 0.8e-3)) == 1     # inside the wider deadband
    with pytest.raises(ConfigError, match=r'overrides.*eps = -1.0 m is out of range \(0, 0.1\]'):
        make_controller('smc3', HFC, overrides={'eps': -1.0})
    with pytest.raises(ConfigError, match="unknown gain 'beta' for smc3"):
        make_controller('smc3', HFC, overrides={'beta': 1e-3})
    with pytest.raises(ConfigError, match='smci7.beta.*must exceed'):
        make_controller('smci7', HFC, overrides={'beta': 1e-3})
    with pytest.raises(ConfigError, match='Nyquist'):
        make_controller('smc3', HFC, overrides={'cutoff': 600.0})


def test_registry_lists_and_refuses():
    assert CONTROLLERS[:4] == ('smc3', 'smc7', 'smci3', 'smci7') and 'dvmpc' in CONTROLLERS
    available = available_controllers()
    assert set(available[:4]) == {'smc3', 'smc7', 'smci3', 'smci7'}
    with pytest.raises(ValueError, match="'pid' is unknown.*smc3, smc7, smci3, smci7"):
        make_controller('pid', HFC)
    with pytest.raises(ValueError, match="estimator = 'kalman'"):
        make_controller('smc3', HFC, estimator='kalman')
    for mass in (0.0, -1.0, math.nan, True):
        with pytest.raises(ValueError, match='model_mass'):
            make_controller('smc3', HFC, model_mass=mass)


def test_ideal_estimator_via_registry_needs_truth():
    c = make_controller('smc7', HFC, estimator='ideal')
    assert c.needs_truth
    with pytest.raises(RuntimeError, match='observe_truth'):
        c.step(Sample(0.0, 0.3, 2e5, 2e5, PS), Reference(0.0, 0.3))
    assert not make_controller('smc7', HFC).needs_truth
