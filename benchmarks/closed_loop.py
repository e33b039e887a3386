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
Real-time factor of each controller in closed loop on the 4 s multistep (issue 3's benchmark).

Run: `python benchmarks/closed_loop.py [--repeat N] [--cylinder hfc|lfc]`. Prints, per
controller and hold, the best wall time of N runs of the headless runner's loop (bags are not
written), the real-time factor, and the ratio to a baseline measured in the same process: the
plant alone replaying the valve commands of the SMC3 run, the floor any controller adds to.
Target: >= 100x real time for the sliding-mode family.
"""

import argparse
import time

from pneumatic_servo.control.registry import available_controllers
from pneumatic_servo.experiment.runner import RunConfig, simulate
from pneumatic_servo.model.params import load_cylinder
from pneumatic_servo.model.plant import Plant


def plant_only(cylinder: str, repeat: int) -> float:
    """Best wall time (s) of the plant alone replaying the commands of an SMC3 run."""
    result = simulate(RunConfig(cylinder=cylinder, controller='smc3'))
    commands = result.run.commands
    params = load_cylinder(cylinder)
    best = float('inf')
    for _ in range(repeat):
        plant = Plant(params, seed=0)
        plant.reset(result.trajectory.initial_position)
        start = time.perf_counter()
        for u in commands:
            plant.step(u)
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    """Print the table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--repeat', type=int, default=5)
    p.add_argument('--cylinder', default='hfc', choices=('hfc', 'lfc'))
    p.add_argument('--holds-ms', default='0,5,10')
    args = p.parse_args()
    duration = 4.0
    base = plant_only(args.cylinder, args.repeat)
    print(f'baseline: plant alone replaying the SMC3 commands: {base * 1e3:.1f} ms '
          f'({duration / base:.0f}x real time)')
    print(f'{"controller":<10} {"hold":>5} {"wall [ms]":>10} {"RTF":>6} {"vs baseline":>12}')
    for name in available_controllers():
        for hold in (int(h) for h in args.holds_ms.split(',')):
            cfg = RunConfig(cylinder=args.cylinder, controller=name, zoh_ms=hold)
            try:
                wall = min(simulate(cfg).wall_time for _ in range(args.repeat))
            except ValueError as exc:
                print(f'{name:<10} {hold:>5} skipped: {exc}')
                continue
            print(f'{name:<10} {hold:>5} {wall * 1e3:>10.1f} {duration / wall:>5.0f}x '
                  f'{wall / base:>11.2f}x')


if __name__ == '__main__':
    main()
