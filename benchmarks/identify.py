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
Time to identify a cylinder from five excitation bags, and the recovered-parameter errors.

The bags are simulated (realistic sensors, seeded) from a "true" HFC file that differs from
config/hfc.yaml in its valves, dead volumes and friction: three 4 s random-mode runs, one 4 s
push run and one end-stop run (its settings fix it at 11.2 s). `identify` starts from hfc.yaml.
The first call includes numba's compilation of the valve model; the second is warm. For
scale, the same process replays the same five bags once with the plant (`validate`'s open-loop
replay, pure Python), the cheapest full use of the model. Target: identification under 30 s.
Run: `python benchmarks/identify.py`. Prints figures only.
"""

from __future__ import annotations

import math
from pathlib import Path
import tempfile
import time

import yaml

from pneumatic_servo.control.excitation import make_excitation, run_trajectory
from pneumatic_servo.experiment import identification as idf
from pneumatic_servo.experiment.runner import RunConfig, simulate
from pneumatic_servo.experiment.validation import replay
from pneumatic_servo.model.params import load_cylinder
from pneumatic_servo.resources import config_path

TRUTH = {'cylinder.dead_volume_a': 1.5e-5, 'cylinder.dead_volume_b': 0.8e-5,
         'valves.a.c_fill': 3.2e-6, 'valves.a.c_choked_fill': 2.1e-8, 'valves.b.c_dis': 5.5e-9,
         'valves.a.tau_open': 0.005, 'valves.b.tau_close': 0.003, 'friction.fc0_p': 30.0,
         'friction.cv_n': 50.0, 'friction.fs0_p': 50.0, 'friction.beta_p': 1.7e-4}


def true_file(directory: Path) -> Path:
    """Write the true cylinder file: hfc.yaml with the TRUTH values."""
    doc = yaml.safe_load(config_path('hfc').read_text(encoding='utf-8'))
    doc['name'] = 'truth'
    for path, value in TRUTH.items():
        *parents, key = path.split('.')
        node = doc
        for part in parents:
            node = node[part]
        node[key]['value'] = value
    out = directory / 'truth.yaml'
    out.write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')
    return out


def experiment(cylinder: str, kind: str, seed: int) -> idf.BagData:
    """Simulate one excitation experiment and return its arrays."""
    c = load_cylinder(cylinder)
    gains = {'seed': float(seed)} if kind == 'excite_random' else {}
    params, _ = run_trajectory(make_excitation(kind, c, gains), c)
    run = simulate(RunConfig(cylinder=cylinder, controller=kind, seed=seed, gains=gains,
                             trajectory='multistep', trajectory_params=params)).run
    return idf.bag_data(f'{kind}_{seed}', run)


def main() -> None:
    """Simulate the bags, time the identification twice and the baseline replay, print."""
    with tempfile.TemporaryDirectory() as tmp:
        truth = true_file(Path(tmp))
        bags = [experiment(str(truth), 'excite_random', s) for s in (0, 1, 2)]
        bags += [experiment(str(truth), 'excite_push', 0),
                 experiment(str(truth), 'excite_endstop', 0)]
        true_cyl = load_cylinder(truth)
    base = load_cylinder('hfc')
    seconds = sum(b.t.size for b in bags) * base.dt
    print(f'five bags, {seconds:.1f} s of data at 1 kHz; load the machine shares shows in wall')
    result = None
    for label in ('first (compiles)', 'second (warm)'):
        wall, cpu = time.perf_counter(), time.process_time()
        result = idf.identify(bags, base)
        print(f'identify, {label}: wall {time.perf_counter() - wall:.2f} s, '
              f'CPU {time.process_time() - cpu:.2f} s (target: under 30 s)')
    wall, cpu = time.perf_counter(), time.process_time()
    for bag in bags:
        replay(true_cyl, bag)
    print(f'baseline, one plant replay of the five bags: wall {time.perf_counter() - wall:.2f} s, '
          f'CPU {time.process_time() - cpu:.2f} s')
    print(f'{"parameter":<26} {"identified":>12} {"true":>12} {"error":>8} {"error/se":>9}')
    for e in result.estimates:
        true = idf.field_value(true_cyl, e.field)
        err = (e.value - true) / true
        z = (e.value - true) / e.std_error if e.std_error > 0 else math.inf
        print(f'{e.field:<26} {e.value:>12.5g} {true:>12.5g} {err:>+8.2%} {z:>+9.1f}')
    print('friction fit R^2: ' + ', '.join(f'{k} {v:.3f}' for k, v in result.r2.items()))


if __name__ == '__main__':
    main()
