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
Identification from bags simulated from a known cylinder file, with the realistic sensors.

The bags come from the excitation experiments on a "true" file that differs from the base
file in every identified value; identification starts from the base file. Tolerances, stated
per parameter below, are what the method gives at the default settings (5 experiments,
encoder quantisation, 690 Pa pressure noise behind the 95 Hz filter); a regression of the
method beyond them fails the test.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from cylinder_files import write_cylinder

from pneumatic_servo.control.excitation import make_excitation, run_trajectory
from pneumatic_servo.experiment import identification as idf
from pneumatic_servo.experiment.cli import main
from pneumatic_servo.experiment.runner import RunConfig, simulate
from pneumatic_servo.experiment.validation import validate
from pneumatic_servo.model.params import load_cylinder
from pneumatic_servo.resources import config_path
from pneumatic_servo.wire.bag import write_run

#: Relative tolerances [-] of the identified values (delays: the truth inside the interval).
TOLERANCE = {'c_fill': 0.02, 'c_choked_fill': 0.02, 'c_dis': 0.02, 'dead_volume': 0.02,
             'fc0': 0.03, 'beta': 0.03, 'cv': 0.03, 'fs0': 0.08,
             'fc': 0.03, 'fs': 0.08, 'mass': 0.03}
#: The identified file's replay fit may fall short of the true file's by at most [% points].
FIT_MARGIN = {'fit_y_pct': 10.0, 'fit_pa_pct': 3.0, 'fit_pb_pct': 3.0}


def _experiment(cylinder: str, kind: str, seed: int = 0):
    c = load_cylinder(cylinder)
    gains = {'seed': float(seed)} if kind == 'excite_random' else {}
    params, _ = run_trajectory(make_excitation(kind, c, gains), c)
    return simulate(RunConfig(cylinder=cylinder, controller=kind, seed=seed, gains=gains,
                              trajectory='multistep', trajectory_params=params)).run


def _experiments(cylinder: str) -> list[tuple[str, object]]:
    runs = [(f'random{s}', _experiment(cylinder, 'excite_random', s)) for s in (0, 1, 2)]
    runs.append(('push', _experiment(cylinder, 'excite_push')))
    runs.append(('endstop', _experiment(cylinder, 'excite_endstop')))
    return runs


HFC_TRUTH = {'cylinder.dead_volume_a': 1.5e-5, 'cylinder.dead_volume_b': 0.8e-5,
             'valves.a.c_fill': 3.2e-6, 'valves.a.c_choked_fill': 2.1e-8,
             'valves.b.c_dis': 5.5e-9, 'valves.a.tau_open': 0.005, 'valves.b.tau_close': 0.003,
             'friction.fc0_p': 30.0, 'friction.cv_n': 50.0, 'friction.fs0_p': 50.0,
             'friction.beta_p': 1.7e-4}
LFC_TRUTH = {'cylinder.dead_volume_a': 1.3e-5, 'valves.b.c_fill': 4.0e-6,
             'valves.a.tau_close': 0.0025, 'friction.fs': 22.0, 'friction.fc': 11.0,
             'friction.cv': 60.0, 'cylinder.mass': 3.0}


@pytest.fixture(scope='module')
def hfc_case(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('hfc')
    truth = write_cylinder(tmp, 'hfc', 'true_hfc', HFC_TRUTH)
    runs = _experiments(str(truth))
    for name, run in runs:
        write_run(tmp / name, run)
    bags = [idf.bag_data(n, r) for n, r in runs]
    result = idf.identify(bags, load_cylinder('hfc'), groups=('valves', 'friction'))
    return tmp, truth, bags, result


@pytest.fixture(scope='module')
def lfc_case(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('lfc')
    truth = write_cylinder(tmp, 'lfc', 'true_lfc', LFC_TRUTH)
    bags = [idf.bag_data(n, r) for n, r in _experiments(str(truth))]
    result = idf.identify(bags, load_cylinder('lfc'), groups=('valves', 'friction', 'mass'),
                          friction_model='classical')
    return tmp, truth, bags, result


def _check_estimates(result, truth: Path) -> set[str]:
    cyl = load_cylinder(truth)
    checked = set()
    for e in result.estimates:
        true = idf.field_value(cyl, e.field)
        key = e.field.rsplit('.', 1)[1]
        if key.startswith('tau_'):
            half_width = math.sqrt(3.0) * e.std_error    # uniform interval of equal fits
            assert abs(e.value - true) <= half_width + 1e-12, (e.field, e.value, true)
        else:
            tol = TOLERANCE[key.rsplit('_', 1)[0] if key[-2:] in ('_a', '_b', '_p', '_n')
                            else key]
            assert abs(e.value - true) <= tol * abs(true), (e.field, e.value, true)
            # the stated standard error covers the actual error, and is small against the value
            assert abs(e.value - true) <= 3.0 * e.std_error, (e.field, e.value, true, e.std_error)
            assert 0.0 < e.std_error < 0.2 * abs(e.value), (e.field, e.std_error)
        checked.add(e.field)
    return checked


def test_hfc_every_identified_value_is_within_its_tolerance(hfc_case):
    _, truth, _, result = hfc_case
    checked = _check_estimates(result, truth)
    expected = {f'valves.{s}.{k}' for s in 'ab' for k in
                ('c_fill', 'c_choked_fill', 'c_dis', 'tau_open', 'tau_close')}
    expected |= {'cylinder.dead_volume_a', 'cylinder.dead_volume_b'}
    expected |= {f'friction.{k}_{d}' for k in ('fs0', 'fc0', 'beta', 'cv') for d in 'pn'}
    assert checked == expected
    assert min(result.r2.values()) > 0.85     # the thesis fit gave 0.87 and 0.88 (3.5)


def test_lfc_classical_friction_and_mass_are_within_tolerance(lfc_case):
    _, truth, _, result = lfc_case
    checked = _check_estimates(result, truth)
    assert {'friction.fs', 'friction.fc', 'friction.cv', 'cylinder.mass'} <= checked
    assert min(result.r2.values()) > 0.85     # the thesis fit gave 0.87 and 0.88 (3.5)


@pytest.mark.parametrize('case', ['hfc_case', 'lfc_case'])
def test_identified_file_replays_a_fresh_bag_nearly_as_well_as_the_truth(case, request):
    tmp, truth, _, result = request.getfixturevalue(case)
    base = 'hfc' if case == 'hfc_case' else 'lfc'
    doc = idf.cylinder_document(config_path(base), load_cylinder(base), result, 'identified')
    mine = tmp / 'identified.yaml'
    mine.write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')
    fresh = idf.bag_data('fresh', _experiment(str(truth), 'excite_random', seed=7))
    ours, _ = validate(load_cylinder(mine), fresh)
    best, _ = validate(load_cylinder(truth), fresh)
    for key, margin in FIT_MARGIN.items():
        assert ours[key] >= best[key] - margin, (key, ours[key], best[key])
    # the base file, which the bags do not come from, replays clearly worse
    theirs, _ = validate(load_cylinder(base), fresh)
    assert theirs['fit_pa_pct'] < best['fit_pa_pct'] - 5.0


def test_the_written_file_names_its_bags_and_keeps_unidentified_values(hfc_case):
    _, _, _, result = hfc_case
    doc = idf.cylinder_document(config_path('hfc'), load_cylinder('hfc'), result, 'x')
    leaf = doc['valves']['a']['c_fill']
    assert leaf['source'].startswith('identified from random0, random1, random2, push, endstop')
    assert leaf['std_error'] > 0.0
    assert doc['friction']['alpha_p']['value'] == load_cylinder('hfc').friction.alpha_p
    assert doc['valves']['a']['zeta_choked']['source'].startswith('thesis')


def test_too_little_excitation_keeps_the_base_value_and_says_why(hfc_case):
    _, _, bags, _ = hfc_case
    base = load_cylinder('hfc')
    random_only = [b for b in bags if b.controller == 'excite_random']
    # random modes break away fast only: the static level from the slowest of them, with their
    # lag in the standard error; and said
    fast = idf.identify(random_only, base, groups=('friction',))
    assert not fast.missing
    note = next(n for n in fast.notes if n.startswith('static friction: '))
    assert 'slowest breakaways used' in note and '0 under 150 N/s' in note
    slow = idf.identify([b for b in bags if b.controller == 'excite_push'], base,
                        groups=('friction',))
    se_fast, se_slow = ({e.field: e.std_error for e in r.estimates} for r in (fast, slow))
    assert se_fast['friction.fs0_p'] > se_slow['friction.fs0_p']
    short = [idf.BagData(name=b.name, t=b.t[:400], y=b.y[:400], pa=b.pa[:400], pb=b.pb[:400],
                         ps=b.ps[:400], u=b.u[:400], controller=b.controller)
             for b in random_only[:1]]
    # nothing at all: still refused, with every reason
    with pytest.raises(idf.IdentificationError, match=r'nothing can be identified: .*at least '
                                                      r'\d+ needed'):
        idf.identify(short, base, groups=('friction',))
    held = [idf.BagData(name='closed', t=b.t, y=b.y, pa=b.pa, pb=b.pb, ps=b.ps, u=b.u & False,
                        controller='smc3') for b in bags[:1]]
    with pytest.raises(idf.IdentificationError, match='chamber A has 0 samples of unchoked'):
        idf.identify(held, base, groups=('valves',))
    valves = idf.identify(random_only, base, groups=('valves',))
    why = {m.field: m for m in valves.missing}['valves.a.tau_close']
    assert 'more than 50%' in why.reason and 'excite endstop' in why.record
    with pytest.raises(idf.IdentificationError,
                       match=r'random2: \S+ is not identified .* excite endstop'):
        idf.identify(random_only, base, groups=('valves',), strict=True)
    # equal areas: the mass is not identifiable without added masses, and identify says so
    mass = idf.identify(bags, base, groups=('friction', 'mass'))
    assert [m.field for m in mass.missing] == ['cylinder.mass']
    assert 'added mass' in mass.missing[0].record
    assert any("base file's 2.14 kg is used" in n for n in mass.notes)


def test_identify_validate_simulate_from_the_cli(tmp_path, capsys, hfc_case):
    bag_dir, _, bags, _ = hfc_case
    # the fixture's bags, written by the same writer as `pneumatic-servo excite` (tested there)
    names = [str(bag_dir / b.name) for b in bags]
    out = tmp_path / 'mine.yaml'
    assert main(['identify', *names, '--base', 'hfc', '--out', str(out)]) == 0
    assert load_cylinder(out).name == 'mine'
    (tmp_path / 'plain.yaml').write_text('')   # the modes of any new file (not mkstemp's 0600)
    assert out.stat().st_mode == (tmp_path / 'plain.yaml').stat().st_mode
    assert sorted(p.name for p in tmp_path.iterdir()) == ['mine.yaml', 'plain.yaml']
    # each estimate is printed beside the base file's value (where the truth differs from it)
    rows = [line.split() for line in capsys.readouterr().out.splitlines()
            if line.startswith('valves.')]
    assert rows
    for field_path, base_text, identified_text, *_ in rows:
        base, mine = (idf.field_value(load_cylinder(f), field_path) for f in ('hfc', out))
        assert float(base_text) == pytest.approx(base, rel=1e-4)
        assert float(identified_text) == pytest.approx(mine, rel=1e-4)
        if field_path in HFC_TRUTH:
            assert not math.isclose(base, mine, rel_tol=1e-3)
    assert any(r[0] in HFC_TRUTH for r in rows)
    assert main(['validate', str(out), names[0], '--json', '--figures',
                 str(tmp_path / 'figs')]) == 0
    report = yaml.safe_load(capsys.readouterr().out)
    assert report['fit_pa_pct'] > 90.0
    assert (tmp_path / 'figs' / '00_random0.png').read_bytes()[:4] == b'\x89PNG'
    assert main(['simulate', '--cylinder', str(out), '--controller', 'smc3',
                 '--bag', str(tmp_path / 'closed')]) == 0
    # bad input: one line, exit 2, the existing file untouched
    before = out.read_bytes()
    capsys.readouterr()
    assert main(['identify', *names, '--base', 'hfc', '--out', str(out)]) == 2
    assert main(['identify', str(tmp_path / 'nobag'), '--base', 'hfc',
                 '--out', str(tmp_path / 'other.yaml')]) == 2
    assert main(['identify', *names, '--base', 'hfc', '--only', 'valves', '--mass',
                 '--out', str(tmp_path / 'other.yaml')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert main(['identify', *names, '--base', 'hfc', '--cutoff-hz', '600',
                 '--out', str(tmp_path / 'other.yaml')]) == 2
    assert len(err) == 3 and 'exists' in err[0] and 'nobag' in err[1] and '--mass' in err[2]
    assert '--cutoff-hz = 600' in capsys.readouterr().err
    assert out.read_bytes() == before and not (tmp_path / 'other.yaml').exists()


def test_a_closed_loop_bag_validates_too(tmp_path):
    run = simulate(RunConfig(controller='smc3', trajectory='sine')).run
    write_run(tmp_path / 'b', run)
    bag = idf.read_bags([tmp_path / 'b'])[0]
    report, _ = validate(load_cylinder('hfc'), bag)
    assert report['fit_pa_pct'] > 95.0 and report['fit_y_pct'] > 80.0


def test_bags_with_a_known_added_mass_separate_the_mass_on_equal_areas(tmp_path, capsys):
    truth = write_cylinder(tmp_path, 'hfc', 'heavy', {'cylinder.mass': 3.0,
                                                      'friction.fc0_p': 30.0})
    names = []
    for seed, added in ((0, 0.0), (1, 0.0), (2, 4.0), (3, 4.0)):
        c = load_cylinder(truth)
        gains = {'seed': float(seed)}
        params, _ = run_trajectory(make_excitation('excite_random', c, gains), c)
        run = simulate(RunConfig(cylinder=str(truth), controller='excite_random', seed=seed,
                                 gains=gains, mass=3.0 + added, trajectory='multistep',
                                 trajectory_params=params)).run
        write_run(tmp_path / f'r{seed}', run)
        names.append(str(tmp_path / f'r{seed}'))
    out = tmp_path / 'mine.yaml'
    assert main(['identify', *names[:2], '--added-mass-kg', '4', *names[2:], '--base', 'hfc',
                 '--only', 'friction', '--mass', '--out', str(out)]) == 0
    mine = load_cylinder(out)
    assert mine.mass == pytest.approx(3.0, rel=0.03)
    assert mine.friction.fc0_p == pytest.approx(30.0, rel=0.03)
    assert "mass: the base file's" not in capsys.readouterr().out
    # the same bags without the record of the added mass: the base mass is used, and said
    assert main(['identify', *names[:2], '--base', 'hfc', '--only', 'friction', '--mass',
                 '--out', str(tmp_path / 'plain.yaml')]) == 0
    printed = capsys.readouterr().out
    assert "mass: the base file's 2.14 kg is used; the kinetic friction absorbs" in printed
    assert 'cylinder.mass' in printed.split('warning: ', 1)[1]
    for bad, word in ((['--added-mass-kg', '-1', names[0]], "'-1' is out of range [0, 1000]"),
                      (['--added-mass-kg', 'x', names[0]], "--added-mass-kg = 'x'"),
                      (['--added-mass-kg', '2'], 'name the bags')):
        assert main(['identify', *bad, '--base', 'hfc', '--out', str(tmp_path / 'b.yaml')]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and word in err, err
    assert not (tmp_path / 'b.yaml').exists()


@pytest.mark.parametrize('value, std_error', [(1.2e-6, math.inf), (math.nan, 1e-8),
                                              (math.inf, math.nan)])
def test_an_undetermined_leaf_is_named_without_a_non_finite_number(value, std_error):
    # found by benchmarks/fuzz.py --mutations independent --seed 11, case 53: the warning
    # said 'standard error inf'
    est = idf.Estimate('valves.b.c_dis', value, 'm^3/(s Pa)', std_error, 'fit')
    keep, out = idf.plausible([est])
    assert keep == [] and [m.field for m in out] == ['valves.b.c_dis']
    text = out[0].reason
    assert 'not determined' in text
    assert not any(word in text.lower() for word in ('inf', 'nan'))
