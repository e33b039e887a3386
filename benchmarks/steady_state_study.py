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
Why the sliding-mode controllers hunt at steady state on the HFC: one assumption at a time.

Run: `python benchmarks/steady_state_study.py [--cylinder hfc] [--zoh-ms 0]`. Each row changes
one thing against the published model with our choices for its gaps (the first row), and prints
per controller the mean steady-state error (SSE, thesis 5.2.3, mm), the worst |e| over the last
0.4 s of the four steps (mm) and the switches per second per valve. Rows marked 'diagnosis'
alter a published value or remove a physical effect: they locate the cause, they are not
offered as the model.
"""

import argparse
from dataclasses import replace

import numpy as np

from pneumatic_servo.control.registry import available_controllers
from pneumatic_servo.experiment.runner import RunConfig, simulate
from pneumatic_servo.model.params import CylinderParams, HfcFriction, load_cylinder
from pneumatic_servo.record import run_arrays

SMC = ('smc3', 'smc7', 'smci3', 'smci7')


def variants(base: CylinderParams) -> list[tuple[str, CylinderParams, dict]]:
    """(label, plant parameters, RunConfig changes) of each row."""
    g, v, s = base.geometry, base.valves, base.sensors
    rows = [
        ('as published + our gap choices', base, {}),
        ('ideal estimator (true v, a)', base, {'estimator': 'ideal'}),
        ('ideal sensors (no quantisation, noise)', base, {'sensors': False}),
        ('estimator cut-off 150 Hz (gap)', base, {'gains': {'cutoff': 150.0}}),
        ('pressure noise 0 (gap)', replace(base, sensors=replace(s, pressure_noise_std=0.0)),
         {}),
        ('dead volumes x0.3 (gap)', replace(base, geometry=replace(
            g, dead_volume_a=0.3 * g.dead_volume_a, dead_volume_b=0.3 * g.dead_volume_b)), {}),
        ('dead volumes x3 (gap)', replace(base, geometry=replace(
            g, dead_volume_a=3 * g.dead_volume_a, dead_volume_b=3 * g.dead_volume_b)), {}),
        ('diagnosis: valves open/close in 1 ms', replace(base, valves=replace(
            v, a=replace(v.a, tau_open=base.dt, tau_close=base.dt),
            b=replace(v.b, tau_open=base.dt, tau_close=base.dt))), {}),
    ]
    f = base.friction
    if isinstance(f, HfcFriction):
        rows.append(('diagnosis: no stiction (Fs = Fc)', replace(base, friction=replace(
            f, fs0_p=f.fc0_p, fs0_n=f.fc0_n, alpha_p=f.beta_p, alpha_n=f.beta_n)), {}))
    return rows


def late_error(result) -> float:
    """Worst |e| in the last 0.4 s before each step ends (mm)."""
    t, y, y_ref, _ = run_arrays(result.run)
    e = np.abs(y - y_ref)
    steps = [s[0] for s in result.trajectory.steps] + [result.trajectory.duration]
    worst = max(e[(t >= end - 0.4) & (t < end)].max() for end in steps[1:])
    return float(worst) * 1e3


def main() -> None:
    """Print the study table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--cylinder', default='hfc', choices=('hfc', 'lfc'))
    p.add_argument('--zoh-ms', type=int, default=0)
    args = p.parse_args()
    base = load_cylinder(args.cylinder)
    names = [n for n in SMC if n in available_controllers()]
    print(f'{args.cylinder.upper()} multistep, ZOH {args.zoh_ms} ms, nominal mass; per '
          f'controller: SSE mean [mm] / worst late |e| [mm] / SPS [1/s]')
    print(f'{"variant":<42}' + ''.join(f'{n:>22}' for n in names))
    for label, params, changes in variants(base):
        cells = []
        for name in names:
            cfg = RunConfig(cylinder=args.cylinder, controller=name, zoh_ms=args.zoh_ms,
                            **changes)
            r = simulate(cfg, params)
            sse = 'N/A' if r.metrics.sse is None else f'{r.metrics.sse * 1e3:.2f}'
            cells.append(f'{sse} / {late_error(r):.2f} / {r.metrics.sps:.1f}')
        print(f'{label:<42}' + ''.join(f'{c:>22}' for c in cells))


if __name__ == '__main__':
    main()
