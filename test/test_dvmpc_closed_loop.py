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

"""DVMPC in closed loop with the simulated plant: stability under payload mismatch, determinism."""

import numpy as np
import pytest

from pneumatic_servo.experiment.runner import RunConfig, simulate
from pneumatic_servo.model.params import load_cylinder

#: The thesis's mismatch study: plant masses with the controller's model fixed at 2.14 kg.
MASSES = (0.95, 2.14, 3.24)


@pytest.mark.parametrize('cylinder', ['hfc', 'lfc'])
@pytest.mark.parametrize('mass', MASSES)
def test_multistep_is_stable_at_hold_5ms(cylinder, mass):
    result = simulate(RunConfig(cylinder=cylinder, controller='dvmpc', zoh_ms=5, mass=mass,
                                model_mass=2.14, seed=0))
    geo = load_cylinder(cylinder).geometry
    y = np.array([s.y for s in result.run.samples])
    t = np.array([s.t for s in result.run.samples])
    y_ref = np.array([r.y for r in result.run.references])
    # bounded, and the end stops are never reached
    assert np.all(np.isfinite(y))
    assert y.min() > geo.y_a0 + 1e-3 and y.max() < geo.y_b0 - 1e-3
    # within a few mm of every setpoint over the last 0.2 s of each 1 s step: 5 mm, because at
    # 0.95 kg the piston can come to rest up to 4 mm off (the optimal plan postpones the
    # breakaway by a step, and the receding horizon repeats it: README, DVMPC results)
    for t_step, target in result.trajectory.steps:
        window = (t >= t_step + 0.8) & (t < t_step + 1.0)
        assert np.max(np.abs(y[window] - target)) < 5e-3, (t_step, target)
    # overshoot stays bounded: never more than 25 mm beyond the span of the references
    assert y.max() < y_ref.max() + 0.025 and y.min() > y_ref.min() - 0.025


def test_same_seed_gives_the_same_run():
    cfg = RunConfig(cylinder='hfc', controller='dvmpc', zoh_ms=5, seed=3,
                    trajectory='multistep')
    a = simulate(cfg).run
    b = simulate(cfg).run
    assert a.commands == b.commands
    assert [s.y for s in a.samples] == [s.y for s in b.samples]
    keys = [k for k in a.internals[0] if k != 'solve_time']
    assert [[i[k] for k in keys] for i in a.internals] == \
        [[i[k] for k in keys] for i in b.internals]
