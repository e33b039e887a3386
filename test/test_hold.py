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

"""Zero-order hold: holds exactly N-1 samples, recomputes at the boundary; hold_ms rules."""

import math

import pytest

from pneumatic_servo.control.base import Controller
from pneumatic_servo.control.hold import ZeroOrderHold
from pneumatic_servo.control.modes import SMC7_MODES
from pneumatic_servo.control.registry import hold_steps, make_controller
from pneumatic_servo.model.params import load_cylinder
from pneumatic_servo.signals import Reference, Sample

HFC = load_cylinder('hfc')


class _Counter(Controller):
    """Answers each computed sample with the next SMC7 mode, records what it was shown."""

    def __init__(self):
        super().__init__('counter', ('n',))
        self.reset()

    def reset(self):
        self.computed, self.observed = [], []

    def step(self, sample, ref):
        self.computed.append(sample.t)
        return SMC7_MODES[len(self.computed) % 7]

    def observe(self, sample, ref):
        self.observed.append(sample.t)

    def internals(self):
        return {'n': float(len(self.computed))}


def _samples(n):
    return [(Sample(k * 1e-3, 0.3, 2e5, 2e5, 6e5), Reference(k * 1e-3, 0.3)) for k in range(n)]


@pytest.mark.parametrize('n', [2, 5, 10, 20])
def test_holds_n_minus_1_samples_and_recomputes_at_the_boundary(n):
    inner = _Counter()
    zoh = ZeroOrderHold(inner, n)
    cmds, held = [], []
    for sample, ref in _samples(3 * n + 1):
        cmds.append(zoh.step(sample, ref))
        held.append(zoh.internals()['held'])
    for block in range(3):
        k0 = block * n
        assert held[k0] == 0.0 and cmds[k0] == SMC7_MODES[(block + 1) % 7]
        assert cmds[k0 + 1:k0 + n] == [cmds[k0]] * (n - 1)
        assert held[k0 + 1:k0 + n] == [1.0] * (n - 1)
        assert cmds[k0 + n] != cmds[k0]
    assert inner.computed == pytest.approx([k * n * 1e-3 for k in range(4)])
    assert len(inner.observed) == 3 * (n - 1)   # every held sample is still shown to it


@pytest.mark.parametrize('n', [0, 1])
def test_zero_or_one_is_no_hold(n):
    inner = _Counter()
    zoh = ZeroOrderHold(inner, n)
    for sample, ref in _samples(6):
        zoh.step(sample, ref)
        assert zoh.internals()['held'] == 0.0
    assert len(inner.computed) == 6 and not inner.observed


def test_name_and_internals_pass_through():
    zoh = ZeroOrderHold(_Counter(), 5)
    assert zoh.name == 'counter' and zoh.internal_names == ('n', 'held')
    assert tuple(zoh.internals()) == zoh.internal_names


def test_reset_restarts_the_period():
    inner = _Counter()
    zoh = ZeroOrderHold(inner, 5)
    for sample, ref in _samples(3):
        zoh.step(sample, ref)
    zoh.reset()
    sample, ref = _samples(1)[0]
    zoh.step(sample, ref)
    assert inner.computed == [0.0] and zoh.internals()['held'] == 0.0


def test_estimator_keeps_the_sampling_rate_inside_the_hold():
    # Held or not, the SMC's velocity estimate sees every sample, so at each recomputation it
    # equals that of an unheld controller fed the same ramp.
    held = make_controller('smc3', HFC, hold_ms=5)
    free = make_controller('smc3', HFC)
    for k in range(100):
        s = Sample(k * 1e-3, 0.3 + 0.05 * k * 1e-3, 2e5, 2e5, 6e5)
        r = Reference(k * 1e-3, 0.4)
        held.step(s, r)
        free.step(s, r)
        if k % 5 == 0:
            assert held.internals()['v_est'] == free.internals()['v_est']
    assert free.internals()['v_est'] == pytest.approx(0.05, rel=1e-6)


@pytest.mark.parametrize('hold_ms, steps', [(0, 1), (1, 1), (5, 5), (10, 10), (20, 20), (5.0, 5)])
def test_hold_ms_to_steps(hold_ms, steps):
    assert make_controller('smc7', HFC, hold_ms=hold_ms).hold_steps == steps
    assert hold_steps(hold_ms, 1e-3) == hold_ms


@pytest.mark.parametrize('hold_ms', [2.5, -5, math.nan, math.inf, True, '5'])
def test_bad_hold_ms_is_refused(hold_ms):
    with pytest.raises(ValueError, match=r'hold_ms = .*non-negative integer multiple.*1 ms'):
        make_controller('smc3', HFC, hold_ms=hold_ms)


def test_bad_hold_steps_is_refused():
    with pytest.raises(ValueError, match='hold_steps'):
        ZeroOrderHold(_Counter(), -1)
