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

"""Velocity/acceleration estimator: exactness on polynomials, the -3 dB point, quantisation."""

import math

import pytest

from pneumatic_servo.control.estimator import (
    FilteredEstimator,
    IdealEstimator,
    LowPass2,
    make_estimator,
)
from pneumatic_servo.signals import Truth

DT = 1e-3
Q = 1e-5  # encoder resolution (m), notes.md


@pytest.mark.parametrize('fc', [20.0, 50.0, 120.0])
def test_discrete_response_is_minus_3db_at_cutoff(fc):
    lp = LowPass2(fc, DT)
    assert abs(lp.response(0.0)) == pytest.approx(1.0, abs=1e-12)
    assert abs(lp.response(fc)) == pytest.approx(1.0 / math.sqrt(2.0), rel=1e-9)
    # Butterworth: no peaking, monotone decay, zero at Nyquist.
    mags = [abs(lp.response(f)) for f in range(0, 500, 5)]
    assert all(b <= a + 1e-12 for a, b in zip(mags, mags[1:], strict=False))
    assert abs(lp.response(0.5 / DT)) < 1e-9


def test_simulated_sine_at_cutoff_comes_out_at_minus_3db():
    fc = 50.0
    lp = LowPass2(fc, DT)
    out = [lp.step(math.sin(2.0 * math.pi * fc * k * DT)) for k in range(2000)]
    amplitude = max(abs(x) for x in out[1000:])  # 50 whole periods after the transient
    assert amplitude == pytest.approx(1.0 / math.sqrt(2.0), rel=0.01)


def test_cutoff_must_be_below_nyquist():
    with pytest.raises(ValueError, match='Nyquist'):
        LowPass2(500.0, DT)
    with pytest.raises(ValueError):
        LowPass2(0.0, DT)


def _run(est, positions):
    vs, accs = [], []
    for k, y in enumerate(positions):
        est.update(k * DT, y)
        vs.append(est.v)
        accs.append(est.a)
    return vs, accs


def test_ramp_gives_its_slope_after_the_transient():
    slope = 0.137
    vs, accs = _run(FilteredEstimator(DT, 50.0), [0.2 + slope * k * DT for k in range(400)])
    assert vs[0] == 0.0 and accs[0] == 0.0  # first sample: taken to be at rest
    for v, a in zip(vs[200:], accs[200:], strict=True):
        assert v == pytest.approx(slope, rel=1e-8)
        assert abs(a) < 1e-5


def test_parabola_gives_its_acceleration_and_the_documented_lag():
    acc = 2.5
    vs, accs = _run(FilteredEstimator(DT, 50.0),
                    [0.2 + 0.5 * acc * (k * DT) ** 2 for k in range(400)])
    for a in accs[200:]:
        assert a == pytest.approx(acc, rel=1e-6)
    # v lags the true velocity acc*t by sqrt(2)/(2 pi fc) (Butterworth) + dt/2 (difference).
    lag = math.sqrt(2.0) / (2.0 * math.pi * 50.0) + 0.5 * DT
    k = 300
    assert (k * DT - vs[k] / acc) == pytest.approx(lag, abs=1e-4)


def _l1_gain(order):
    """Worst-case gain from a bounded input to the estimate: l1 norm of h * (1 - z^-1)^order."""
    lp = LowPass2(50.0, DT)
    h = [lp.step(1.0 if k == 0 else 0.0) for k in range(3000)]
    for _ in range(order):
        h = [h[0]] + [b - a for a, b in zip(h, h[1:], strict=False)]
    return sum(abs(x) for x in h)


@pytest.mark.parametrize('slope', [0.00337, 0.0123, 0.0517, 0.2031])
def test_quantisation_noise_is_bounded(slope):
    # The estimator is linear and exact on a ramp, so its error is the estimate of the rounding
    # error n (|n| <= q/2) alone: |v_err| <= q/2/dt * ||h*d||_1, |a_err| <= q/2/dt^2 *
    # ||h*d^2||_1 (Young's inequality).
    vs, accs = _run(FilteredEstimator(DT, 50.0),
                    [round((0.2 + slope * k * DT) / Q) * Q for k in range(3000)])
    v_err = max(abs(v - slope) for v in vs[200:])
    a_err = max(abs(a) for a in accs[200:])
    assert v_err <= 0.5 * Q / DT * _l1_gain(1)
    assert a_err <= 0.5 * Q / DT ** 2 * _l1_gain(2)
    # The raw backward difference jumps by q/dt = 10 mm/s; the filter must remove most of it.
    assert v_err < 0.2 * Q / DT
    # Requirement: quantisation alone must not move the sliding variables across a deadband.
    s_smc = a_err / 40.0 ** 2 + 2 * 0.6 / 40.0 * v_err       # m, eps = 0.5 mm
    s_smci = a_err / 5.0 ** 3 + 3 * 5.0 / 5.0 ** 2 * v_err   # m s, eps = 5 mm s
    assert s_smc < 0.5e-3 and s_smci < 5e-3


def test_at_rest_the_estimates_are_exactly_zero():
    vs, accs = _run(FilteredEstimator(DT, 50.0), [0.3] * 100)
    assert set(vs) == {0.0} and set(accs) == {0.0}


def test_reset_forgets_history():
    est = FilteredEstimator(DT, 50.0)
    _run(est, [0.1 * k * DT for k in range(100)])
    est.reset()
    assert est.v == 0.0 and est.a == 0.0
    est.update(0.0, 0.5)
    est.update(DT, 0.5)
    assert est.v == 0.0


def _truth(t, v, a):
    return Truth(t=t, y=0.2, v=v, a=a, pa=2e5, pb=2e5, valve_state=(0.0, 0.0, 0.0, 0.0))


def test_ideal_uses_the_delivered_truth():
    est = IdealEstimator(DT)
    est.observe_truth(_truth(0.004, 0.12, -3.0))
    est.update(0.004, 0.2)
    assert (est.v, est.a) == (0.12, -3.0)


def test_ideal_refuses_to_run_without_truth():
    est = IdealEstimator(DT)
    with pytest.raises(RuntimeError, match="'ideal'.*observe_truth.*none"):
        est.update(0.0, 0.2)
    est.observe_truth(_truth(0.0, 0.1, 0.0))
    est.update(0.0, 0.2)
    with pytest.raises(RuntimeError, match='t = 0.001000'):  # stale truth of the last sample
        est.update(DT, 0.2)


def test_unknown_estimator_is_refused():
    with pytest.raises(ValueError, match="'kalman'.*filtered, ideal"):
        make_estimator('kalman', DT, 50.0)
