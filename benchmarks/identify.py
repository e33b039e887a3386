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
Crosscheck of identification on bags it did not record, with its time against a baseline.

The bags come from a plant unlike the identification model (test/cylinder_files.py: this
package's plant with 10 pressure substeps, a 100 Hz sensor filter where the base file says 95
Hz, a chamber leak of 200 s time constant, a supply that droops 1 % per open fill valve) whose
parameters are a "true" file differing from the preset (config/hfc.yaml, config/lfc.yaml)
in valves, dead volumes and friction (mass known; the LFC's classical friction). Two sets:
`excite`'s experiments (two random, push, endstop) and a rig owner's (three random-mode runs
of a 50 ms hold, one bag at each end stop, slow pushes of other pulses), no controller name.
For each set: per leaf the truth, the estimate, the error, the standard error and the error in
standard errors; what is missing and why; then `validate`'s fits of the identified and of the
true file on the same bags. The first identification includes numba's compilation; the
baseline is one plant replay of the same bags.
Run: `python benchmarks/identify.py` (`--cylinder lfc`, repeatable; `--seed S` shifts the
experiments' and plants' seeds). Prints figures only.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import tempfile
import time

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))

from cylinder_files import excite_runs, foreign_runs, write_cylinder  # noqa: E402

from pneumatic_servo.experiment import identification as idf  # noqa: E402
from pneumatic_servo.experiment.validation import replay, validate  # noqa: E402
from pneumatic_servo.model.params import load_cylinder  # noqa: E402
from pneumatic_servo.resources import config_path  # noqa: E402

#: Per preset: the true file's differences from it and the friction model identified.
TRUTHS = {
    'hfc': ({'cylinder.dead_volume_a': 1.5e-5, 'cylinder.dead_volume_b': 0.8e-5,
             'valves.a.c_fill': 3.2e-6, 'valves.a.c_choked_fill': 2.1e-8,
             'valves.b.c_dis': 5.5e-9, 'valves.a.tau_open': 0.005, 'valves.b.tau_close': 0.003,
             'friction.fc0_p': 30.0, 'friction.cv_n': 50.0, 'friction.fs0_p': 50.0,
             'friction.beta_p': 1.7e-4}, 'hfc'),
    'lfc': ({'cylinder.dead_volume_a': 1.3e-5, 'cylinder.dead_volume_b': 0.9e-5,
             'valves.b.c_fill': 4.0e-6, 'valves.a.c_choked_fill': 2.1e-8,
             'valves.a.tau_open': 0.005, 'friction.fs': 22.0, 'friction.fc': 11.0,
             'friction.cv': 60.0}, 'classical'),
}


def crosscheck(label: str, bags: list[idf.BagData], preset: str, truth_file: Path,
               tmp: Path) -> None:
    """Identify from `bags`, print every leaf against the truth and the validation fits."""
    base, truth = load_cylinder(preset), load_cylinder(truth_file)
    wall, cpu = time.perf_counter(), time.process_time()
    result = idf.identify(bags, base, friction_model=TRUTHS[preset][1])
    print(f'\n{label}: {sum(b.t.size for b in bags) * base.dt:.1f} s of data; identify wall '
          f'{time.perf_counter() - wall:.2f} s, CPU {time.process_time() - cpu:.2f} s')
    wall = time.perf_counter()
    for bag in bags:
        replay(truth, bag)
    print(f'baseline, one plant replay of the bags: wall {time.perf_counter() - wall:.2f} s')
    print(f'{"parameter":<26} {"truth":>11} {"estimate":>11} {"error":>8} {"std err":>8} '
          f'{"err/se":>7}')
    inside = 0
    for e in result.estimates:
        true = idf.field_value(truth, e.field)
        z = (e.value - true) / e.std_error
        inside += abs(z) <= 3.0
        print(f'{e.field:<26} {true:>11.5g} {e.value:>11.5g} {e.value / true - 1:>+8.2%} '
              f'{e.std_error / abs(true):>8.2%} {z:>+7.1f}')
    print(f'within 3 standard errors: {inside} of {len(result.estimates)}')
    for m in result.missing:
        print(f'not identified: {m.field}: {m.reason}')
    for note in result.notes:
        if note.startswith(('static friction', 'end stops')):
            print(note)
    doc, result = idf.checked_document(config_path(preset), base, result, 'identified')
    mine = tmp / f'{label}.yaml'
    mine.write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')
    print(f'{"validate on":<18} {"fit y (ours/true)":>18} {"fit Pa":>14} {"fit Pb":>14}')
    for bag in bags:
        ours, _ = validate(load_cylinder(mine), bag)
        best, _ = validate(truth, bag)
        keys = ('fit_y_pct', 'fit_pa_pct', 'fit_pb_pct')
        cells = [f'{ours[k]:6.1f}/{best[k]:6.1f}' for k in keys]
        print(f'{Path(bag.name).name:<18} {cells[0]:>18} {cells[1]:>14} {cells[2]:>14}')


def main() -> None:
    """Simulate both sets of bags of each cylinder and cross-check the identification on each."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--cylinder', action='append', choices=sorted(TRUTHS),
                        help='preset whose true file is crosschecked (repeatable; default hfc)')
    parser.add_argument('--seed', type=int, default=0,
                        help="shift of the experiments' and plants' seeds (default 0: the "
                             'documented figures)')
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for preset in dict.fromkeys(args.cylinder or ['hfc']):
            truth_file = write_cylinder(folder, preset, f'truth_{preset}', TRUTHS[preset][0])
            truth, base = load_cylinder(truth_file), load_cylinder(preset)
            for label, runs in (('excite experiments', excite_runs(truth, base, args.seed)),
                                ('other experiments', foreign_runs(truth, base, args.seed))):
                bags = [idf.bag_data(name, run) for name, run in runs]
                crosscheck(f'{preset}_{label.replace(" ", "_")}', bags, preset, truth_file,
                           folder)


if __name__ == '__main__':
    main()
