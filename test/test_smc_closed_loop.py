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
Closed loop: each SMC on the multistep of both cylinders, with payload mismatch and a ZOH.

Bounds from physics, not from the code's output:

- Within a few mm of every setpoint. With on/off valves and stiction the piston does not come
  to rest at the target: it sticks, the pressures build until the static friction breaks, and
  the excess over the kinetic friction, (Fs - Fc) / M, accelerates it until the controller has
  seen the motion (estimator lag ~5 ms), the reversing valves are open (4 ms, plus up to the
  ZOH period) and the pressures have turned (~5 ms): t ~ 14-19 ms. One such jump is about
  a t^2: HFC (Fs - Fc ~ 57 - 26 N, M = 2.14 kg, a ~ 14 m/s^2) 2.8-5 mm; LFC (18 - 13 N,
  a ~ 2.3 m/s^2) 0.5-0.8 mm. The error in the last 0.4 s of each 1 s step must stay within
  one such jump: 6 mm (HFC) and 1.5 mm (LFC).
- Bounded error: no overshoot beyond the step's range by more than 25 mm (a stability check:
  with 3.24 kg at ~0.5 m/s the reaction distance alone is ~7 mm and the pneumatic braking
  needs tens of ms more), and no end stop is approached within 5 mm.
"""

import pytest

from pneumatic_servo.control.registry import make_controller
from pneumatic_servo.experiment.trajectories import multistep_for
from pneumatic_servo.model.params import load_cylinder
from pneumatic_servo.model.plant import Plant
from pneumatic_servo.signals import Reference

SETTLE_BAND = {'hfc': 6e-3, 'lfc': 1.5e-3}   # m
OVERSHOOT_BOUND = 25e-3                       # m
STOP_MARGIN = 5e-3                            # m
CYLINDERS = {name: load_cylinder(name) for name in ('hfc', 'lfc')}


def _run(controller_name, cylinder_name, mass, hold_ms):
    """Run the cylinder's multistep in lockstep; return (trajectory, dt, true positions)."""
    cyl = CYLINDERS[cylinder_name]
    traj = multistep_for(cylinder_name)
    t, yd, vd, ad = traj.sample_arrays(cyl.dt)
    refs = [Reference(float(a), float(b), float(c), float(d))
            for a, b, c, d in zip(t, yd, vd, ad, strict=True)]
    plant = Plant(cyl, mass=mass)
    controller = make_controller(controller_name, cyl, hold_ms=hold_ms)
    sample = plant.reset(traj.initial_position)
    ys = []
    for ref in refs:
        u = controller.step(sample, ref)
        ys.append(plant.truth.y)
        sample = plant.step(u)
    return traj, cyl, ys


CASES = ([(c, 'hfc', m, h) for c in ('smc3', 'smc7', 'smci3', 'smci7')
          for m in (2.14, 0.95, 3.24) for h in (0, 5)]
         + [(c, 'lfc', 2.14, h) for c in ('smc3', 'smc7', 'smci3', 'smci7') for h in (0, 5)])


@pytest.mark.parametrize('controller, cylinder, mass, hold_ms', CASES)
def test_multistep_reaches_every_setpoint(controller, cylinder, mass, hold_ms):
    traj, cyl, ys = _run(controller, cylinder, mass, hold_ms)
    dt = cyl.dt
    geo = cyl.geometry
    assert min(ys) > geo.y_a0 + STOP_MARGIN and max(ys) < geo.y_b0 - STOP_MARGIN
    previous = traj.initial_position
    for t_step, target in traj.steps:
        k0 = round(t_step / dt)
        segment = ys[k0:k0 + round(1.0 / dt)]
        low, high = min(previous, target), max(previous, target)
        assert max(segment) - high < OVERSHOOT_BOUND and low - min(segment) < OVERSHOOT_BOUND
        tail = segment[round(0.6 / dt):]
        worst = max(abs(y - target) for y in tail)
        assert worst <= SETTLE_BAND[cylinder], (
            f'step to {target * 1e3:.0f} mm at t = {t_step:g} s: |e| reached '
            f'{worst * 1e3:.2f} mm in its last 0.4 s')
        previous = target
