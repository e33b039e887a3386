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
Real-time factor of the plant: 4 s open-loop runs with random valve modes, per cylinder.

Excitation as in the friction experiments of thesis 3.5: modes 1-3 (all closed, V1+V4, V2+V3)
drawn uniformly, each held 20 ms, seeded. Each figure is the best of several repeats of
reset + 4000 steps (the command list is built beforehand). For scale, the same process times the
plant at 4 internal substeps and a bare explicit-Euler loop of the same equations (no valve
delay, no choke-boundary or stick handling, no sensors): the cheapest pure-Python reference.
Run: `python benchmarks/plant.py [--repeats N] [--seed S]`. Prints figures only.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from pneumatic_servo.model.params import CylinderParams, load_cylinder
from pneumatic_servo.model.plant import Plant

MODES = ((False, False, False, False), (True, False, False, True), (False, True, True, False))
DURATION = 4.0
HOLD = 20


def random_modes(seed: int, steps: int) -> list[tuple[bool, bool, bool, bool]]:
    """Return `steps` commands: modes 1-3 uniform, each held HOLD samples."""
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, 3, size=-(-steps // HOLD))
    return [MODES[int(m)] for m in picks for _ in range(HOLD)][:steps]


def time_plant(cyl: CylinderParams, commands, repeats: int, **kwargs) -> float:
    """Return the best wall time [s] of reset + one step per command."""
    plant = Plant(cyl, **kwargs)
    y0 = 0.5 * (cyl.geometry.y_a0 + cyl.geometry.y_b0)
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        plant.reset(y0)
        step = plant.step
        for u in commands:
            step(u)
        best = min(best, time.perf_counter() - start)
    return best


def time_euler(cyl: CylinderParams, commands, repeats: int) -> float:
    """Return the best wall time [s] of a bare explicit-Euler loop of the same model."""
    g, gas, va, vb = cyl.geometry, cyl.gas, cyl.valves.a, cyl.valves.b
    aa, ab, length, ya0, yb0 = g.area_a, g.area_b, g.length, g.y_a0, g.y_b0
    krt, p0, ps, dt, m = gas.K * gas.R * gas.T, gas.p0, cyl.ps, cyl.dt, cyl.mass
    fric = cyl.friction.as_hfc()
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        y, v, pa, pb = 0.5 * (ya0 + yb0), 0.0, p0, p0
        for u1, u2, u3, u4 in commands:
            ma = mb = 0.0
            if u1:
                ma += va.c_choked_fill * ps if pa < va.zeta_choked * ps else \
                    va.c_fill * math.sqrt(max(ps - pa, 0.0))
            if u2:
                ma -= va.c_dis * (pa - p0)
            if u3:
                mb += vb.c_choked_fill * ps if pb < vb.zeta_choked * ps else \
                    vb.c_fill * math.sqrt(max(ps - pb, 0.0))
            if u4:
                mb -= vb.c_dis * (pb - p0)
            vol_a, vol_b = aa * y, ab * (length - y)
            pa += dt * (krt * ma - gas.K * pa * aa * v) / vol_a
            pb += dt * (krt * mb + gas.K * pb * ab * v) / vol_b
            ff = math.copysign(fric.fc0_p, v) + fric.cv_p * v
            v += dt * (pa * aa - pb * ab - p0 * (aa - ab) - ff) / m
            y += dt * v
            if y < ya0 or y > yb0:
                y, v = min(max(y, ya0), yb0), 0.0
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    """Print the real-time factors."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=7)
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args()
    steps = round(DURATION / 1e-3)
    commands = random_modes(args.seed, steps)
    print(f'{DURATION:g} s open loop, {steps} steps, modes 1-3 uniform held {HOLD} ms, '
          f'seed {args.seed}, best of {args.repeats}')
    print(f'{"cylinder":8} {"variant":28} {"wall ms":>8} {"x real time":>12} {"vs default":>11}')
    for name in ('hfc', 'lfc'):
        cyl = load_cylinder(name)
        rows = [('default, sensors on', time_plant(cyl, commands, args.repeats, sensors=True)),
                ('default, sensors off', time_plant(cyl, commands, args.repeats,
                                                    sensors=False)),
                ('substeps=4, sensors on', time_plant(cyl, commands, args.repeats,
                                                      sensors=True, substeps=4)),
                ('bare Euler loop (reference)', time_euler(cyl, commands, args.repeats))]
        reference = rows[0][1]
        for label, wall in rows:
            print(f'{name:8} {label:28} {wall * 1e3:8.2f} {DURATION / wall:12.0f} '
                  f'{wall / reference:10.2f}x')


if __name__ == '__main__':
    main()
