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
Identification from bags it did not record: another plant set-up, other experiments.

The bags (`cylinder_files.foreign_runs`) come from a plant unlike the identification model
(10 substeps, another sensor filter, a leak, a drooping supply) running a rig owner's
experiments, in the
base file's frame, with no controller name. Identification starts from config/hfc.yaml with
the true mass (the targets' "mass known").
"""

from __future__ import annotations

from dataclasses import replace
import math
import re

import numpy as np
import pytest
import yaml

from cylinder_files import at_stop, foreign_runs, record, write_cylinder

from pneumatic_servo.experiment import identification as idf
from pneumatic_servo.experiment.cli import main
from pneumatic_servo.experiment.validation import validate
from pneumatic_servo.model.params import load_cylinder
from pneumatic_servo.model.sensors import Sensors
from pneumatic_servo.wire.bag import write_run

TRUTH = {'cylinder.dead_volume_a': 1.5e-5, 'cylinder.dead_volume_b': 0.8e-5,
         'valves.a.c_fill': 3.2e-6, 'valves.a.c_choked_fill': 2.1e-8, 'valves.b.c_dis': 5.5e-9,
         'valves.a.tau_open': 0.005, 'valves.b.tau_close': 0.003, 'friction.fc0_p': 30.0,
         'friction.cv_n': 50.0, 'friction.fs0_p': 50.0, 'friction.beta_p': 1.7e-4}


@pytest.fixture(scope='module')
def foreign(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('foreign')
    truth_file = write_cylinder(tmp, 'hfc', 'truth', TRUTH)
    truth, base = load_cylinder(truth_file), load_cylinder('hfc')
    names = []
    for name, run in foreign_runs(truth, base):
        write_run(tmp / name, run)
        names.append(str(tmp / name))
    bags = idf.read_bags(names)
    return tmp, truth_file, truth, base, bags, idf.identify(bags, base)


def test_no_controller_name_is_needed_the_data_show_each_experiment(foreign):
    _, _, truth, _, bags, result = foreign
    assert {b.controller for b in bags} == {''}
    assert result.stops.seen_a and result.stops.seen_b
    geo = load_cylinder('hfc').geometry
    # the readings are in the base file's frame: the stops read its y_a0 and y_b0
    assert result.stops.y_a == pytest.approx(geo.y_a0, abs=2e-5)
    assert result.stops.y_b == pytest.approx(geo.y_b0, abs=2e-5)
    text = '\n'.join(result.notes)
    assert 'stop_a: ' in text and 'presses the piston on the A stop' in text
    assert 'modes0: ' in text and 'no end-stop contact' in text


def test_standard_errors_are_calibrated_on_a_plant_unlike_the_model(foreign):
    _, _, truth, _, _, result = foreign
    z = {e.field: (e.value - idf.field_value(truth, e.field)) / e.std_error
         for e in result.estimates}
    assert len(z) >= 16
    within = [f for f, v in z.items() if abs(v) <= 3.0]
    assert len(within) >= 0.9 * len(z), z
    errors = {e.field: abs(e.value / idf.field_value(truth, e.field) - 1.0)
              for e in result.estimates}
    for f, err in errors.items():
        key = f.rsplit('.', 1)[1]
        if key.startswith('tau_open'):
            assert abs(result_value(result, f) - idf.field_value(truth, f)) <= 1e-3
        elif key.startswith(('fc0', 'cv', 'beta')):
            assert err <= 0.02, (f, err)           # kinetic friction, mass known: 2 %
        elif key.startswith('fs0'):
            assert err <= 0.04, (f, err)           # static friction: 4 %
        elif key.startswith(('c_', 'dead')):
            assert err <= 0.005, (f, err)          # valves, dead volumes: 0.5 %


def result_value(result, field_path: str) -> float:
    return next(e.value for e in result.estimates if e.field == field_path)


def test_static_friction_comes_from_the_slow_breakaways_and_says_how_many(foreign):
    _, _, _, _, bags, result = foreign
    note = next(n for n in result.notes if n.startswith('static friction:'))
    events = idf.breakaways(bags, load_cylinder('hfc'))
    for key, sel in (('fs0_p', events.direction > 0), ('fs0_n', events.direction < 0)):
        slow = int((np.abs(events.rate[sel]) <= idf.SLOW_RATE).sum())
        assert slow >= idf.MIN_BREAKAWAYS and sel.sum() > slow
        assert f'{key} {slow} slow breakaways used' in note
        assert f'{int(sel.sum()) - slow} fast ones left out' in note


def test_what_the_bags_cannot_give_keeps_the_base_value_and_is_listed(foreign, tmp_path, capsys):
    bag_dir, truth_file, _, _, bags, _ = foreign
    names = [b.name for b in bags]
    out = tmp_path / 'mine.yaml'
    assert main(['identify', *names, '--base', 'hfc', '--out', str(out)]) == 0
    printed = capsys.readouterr().out
    doc = yaml.safe_load(out.read_text(encoding='utf-8'))
    leaf = doc['valves']['a']['tau_close']
    assert leaf['value'] == load_cylinder('hfc').valves.a.tau_close
    assert leaf['source'].startswith('base file (not identifiable from modes0, modes1')
    assert 'record pneumatic-servo excite endstop' in leaf['source']
    assert 'std_error' not in leaf
    table = printed.split('warning: ', 1)[1]
    assert 'valves.a.tau_close' in table and 'valves.b.tau_close' in table
    assert "mass: the base file's 2.14 kg is used" in printed
    # the identified dead volume A moves the frame: printed and in the file
    shift = load_cylinder(out).geometry.y_a0 - load_cylinder('hfc').geometry.y_a0
    assert abs(shift) > 1e-3
    # (printed against the bags' A-stop reading, which lies within a count of the base's y_a0)
    for text in (printed, doc['description']):
        said = float(re.search(r'([+-][0-9.]+) mm in this frame', text).group(1))
        assert said == pytest.approx(shift * 1e3, abs=0.02)
    # --strict keeps the all-or-nothing refusal
    other = tmp_path / 'strict.yaml'
    assert main(['identify', *names, '--base', 'hfc', '--out', str(other), '--strict']) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'tau_close is not identified' in err
    assert not other.exists()
    # validate reads every bag in the frame it records, and fits nearly as well as the truth
    assert main(['validate', str(out), *names, '--json']) == 0
    ours = [yaml.safe_load(line) for line in capsys.readouterr().out.splitlines()]
    assert all(r['frame_offset_mm'] == pytest.approx(shift * 1e3) for r in ours)
    # (target: 2 points each; open loop, a changed stick-slip event moves the position: one
    # random bag's position fit lies 1.8 points below the truth's)
    best = [validate(load_cylinder(truth_file), b)[0] for b in bags]
    for mine, true in zip(ours, best, strict=True):
        for key in ('fit_y_pct', 'fit_pa_pct', 'fit_pb_pct'):
            if math.isfinite(true[key]):
                assert mine[key] >= true[key] - 2.0, (mine['bag'], key, mine[key], true[key])


def test_a_bag_without_a_frame_record_is_placed_by_its_end_stop(foreign, tmp_path):
    _, truth_file, _, _, bags, _ = foreign
    stop = next(b for b in bags if b.name.endswith('stop_a'))
    bare = idf.BagData(**{**stop.__dict__, 'frame': None})
    truth = load_cylinder(truth_file)
    report, _ = validate(truth, bare)
    assert report['frame'] == 'no frame recorded: estimated from the A-stop reading'
    assert report['frame_offset_mm'] == pytest.approx(
        (truth.geometry.y_a0 - load_cylinder('hfc').geometry.y_a0) * 1e3, abs=0.02)


def test_one_end_stop_bag_alone_gives_that_stop_and_no_traceback(foreign, tmp_path, capsys):
    _, _, _, base, bags, _ = foreign
    stop = next(b for b in bags if b.name.endswith('stop_a'))
    result = idf.identify([stop], base)
    assert result.stops.seen_a and not result.stops.seen_b
    assert 'the B stop is missing' in result.stops.note
    assert result.stops.y_b == pytest.approx(result.stops.y_a + base.geometry.stroke)
    assert main(['identify', stop.name, '--base', 'hfc', '--out', str(tmp_path / 'a.yaml')]) \
        in (0, 2)
    # a bag that never moves and never switches: refused in one line, nothing written
    still = idf.BagData(**{**stop.__dict__, 'y': np.full_like(stop.y, stop.y[0]),
                           'u': stop.u & False})
    with pytest.raises(idf.IdentificationError, match='nothing can be identified'):
        idf.identify([still], base)


def test_the_supply_during_each_step_is_the_next_reading_through_the_inverse_filter():
    base = load_cylinder('hfc')
    sensors = Sensors(replace(base.sensors, pressure_noise_std=0.0), base.dt, seed=0)
    supply = np.concatenate([np.full(5, 6e5), np.full(7, 5.94e5), np.full(4, 5.88e5)])
    sensors.reset(0.3, 1e5, 1e5, supply[0])
    # reading k+1 is the filter's answer to the supply of step k (the plant measures after it)
    readings = [supply[0]] + [sensors.measure(0.3, 1e5, 1e5, p)[3] for p in supply[:-1]]
    steps = idf.supply_during_steps(np.array(readings), idf.sensor_alpha(base))
    assert steps[:-1] == pytest.approx(supply[:-1], abs=1e-6)
    assert readings[6] > supply[5] + 1e3        # the raw reading lags the droop by kPa


def test_the_input_noise_is_the_transducers_own_and_a_droop_does_not_raise_it():
    # the supply inputs' noise (the errors in variables of the valves' standard errors) is the
    # transducer's white noise behind its filter, read from the data: a 1 % droop every 50
    # samples (steps of 6 kPa, nine times the noise) must not move it
    base = load_cylinder('hfc')
    sensors = Sensors(base.sensors, base.dt, seed=3)
    supply = 6e5 * (1.0 - 0.01 * ((np.arange(4000) // 50) % 2))
    sensors.reset(0.3, 1e5, 1e5, supply[0])
    readings = [supply[0]] + [sensors.measure(0.3, 1e5, 1e5, p)[3] for p in supply[:-1]]
    bag = idf.BagData(name='supply', t=np.arange(4000) * base.dt, y=np.full(4000, 0.3),
                      pa=np.full(4000, 1e5), pb=np.full(4000, 1e5), ps=np.array(readings),
                      u=np.zeros((4000, 4), dtype=bool), controller='')
    noise = idf.input_noise([bag], idf.sensor_alpha(base))
    assert noise == pytest.approx(base.sensors.pressure_noise_std, rel=0.05)
    # the filtered reading itself varies far less: the inverse filter gives the noise back
    assert np.std(np.diff(readings[1:50])) < 0.6 * noise


def _valves_with_one_difference(tmp_path, **difference):
    """
    Return the noiseless foreign truth and the valves identified from its two end-stop bags.

    The plant differs from the base file's model in `difference` only (substeps, filter_hz,
    leak_tau, droop), without sensor noise: what is left of an error is the method's.
    """
    with_noise = load_cylinder(write_cylinder(tmp_path, 'hfc', 'truth', TRUTH))
    truth = replace(with_noise, sensors=replace(with_noise.sensors, pressure_noise_std=0.0))
    base = load_cylinder('hfc')
    plant = {'substeps': 1, 'filter_hz': base.sensors.pressure_filter_hz,
             'leak_tau': math.inf, 'droop': 0.0, **difference}
    bags = []
    for end in ('b', 'a'):
        program, seconds = at_stop(base, end)
        mid = truth.geometry.y_a0 + 0.5 * truth.geometry.stroke
        run = record(truth, base, program, seconds, mid, 10, **plant)
        bags.append(idf.bag_data(f'stop_{end}', run))
    estimates, _ = idf.identify_valves(bags, base)
    return truth, estimates


def test_a_drooping_supply_read_through_its_filter_leaves_the_choked_flow_unbiased(tmp_path):
    # the foreign plant with its drooping supply as the only difference
    truth, estimates = _valves_with_one_difference(tmp_path, droop=0.01)
    for e in estimates:
        if e.field.endswith('c_choked_fill'):
            assert e.value == pytest.approx(idf.field_value(truth, e.field), rel=5e-4), e.field


def test_a_sensor_filter_other_than_the_base_files_is_fitted_and_the_dead_volumes_keep(tmp_path):
    # the foreign plant with its 100 Hz sensor filter (the base file says 95 Hz) as the only
    # difference: the dead volumes' fast transients are mostly the filter's
    truth, estimates = _valves_with_one_difference(tmp_path, filter_hz=100.0)
    for e in estimates:
        if e.field.startswith('cylinder.dead_volume'):
            assert e.value == pytest.approx(idf.field_value(truth, e.field), rel=1e-3), e.field
            fitted = float(re.search(r'sensor filter fitted at ([0-9.]+) Hz', e.note).group(1))
            assert fitted == pytest.approx(100.0, abs=0.5)
