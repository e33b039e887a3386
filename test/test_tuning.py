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


"""Auto-tuning and gains files: a toy optimum, resume, the objective, loading everywhere."""

import json
import math
from pathlib import Path

import pytest
import yaml

from cylinder_files import write_cylinder

from pneumatic_servo.errors import ConfigError
from pneumatic_servo.experiment.cli import main
from pneumatic_servo.experiment.gains import (
    GainsFile,
    load_gains_file,
    write_gains_file,
    write_params_file,
)
from pneumatic_servo.graph.node_params import (
    build_controller_config,
    controller_builder,
    controller_specs,
)
from pneumatic_servo.graph.params_file import check_params_file
from pneumatic_servo.resources import share_dir
from pneumatic_servo.studies.spec import load_spec
from pneumatic_servo.studies.tune import load_tuning, Objective, Range

pytest.importorskip('distributed')
optuna = pytest.importorskip('optuna')

TUNED = sorted((share_dir() / 'config' / 'tuned').glob('*_tuned.yaml'))


def toy(gains):
    """Return a bowl with its minimum 0 at a = 1e-2 (log scale) and b = 0.3."""
    return (math.log10(gains['a']) + 2.0) ** 2 + (gains['b'] - 0.3) ** 2


SPACE = [Range('a', 1e-4, 1.0, True), Range('b', -1.0, 1.0, False)]


@pytest.mark.parametrize('sampler', ['tpe', 'cmaes'])
def test_tuning_a_toy_objective_finds_its_known_optimum(tmp_path, client, sampler):
    from pneumatic_servo.studies.tune import make_sampler, open_study, optimize
    study = open_study(None, 'toy', make_sampler(sampler, 0), {'toy': 1})
    ran = optimize(study, SPACE, client, 60, 2, lambda g: [g], toy, lambda r: r[0])
    assert ran == 60 == len(study.trials)
    assert study.best_value < 0.01
    assert math.log10(study.best_params['a']) == pytest.approx(-2.0, abs=0.1)
    assert study.best_params['b'] == pytest.approx(0.3, abs=0.1)


def test_a_tuning_resumes_from_its_storage_and_refuses_another_setting(tmp_path, client):
    from pneumatic_servo.studies.tune import make_sampler, open_study, optimize
    url = f'sqlite:///{tmp_path}/resume.db'
    study = open_study(url, 's', make_sampler('tpe', 1), {'toy': 1})
    assert optimize(study, SPACE, client, 5, 2, lambda g: [g], toy, lambda r: r[0]) == 5
    study.ask()                                 # a trial left running by a killed session
    again = open_study(url, 's', make_sampler('tpe', 1), {'toy': 1})
    states = [t.state for t in again.trials]
    assert states.count(optuna.trial.TrialState.FAIL) == 1
    assert optimize(again, SPACE, client, 9, 2, lambda g: [g], toy, lambda r: r[0]) == 4
    assert [t.state for t in again.trials].count(optuna.trial.TrialState.COMPLETE) == 9
    with pytest.raises(ConfigError, match='toy differ'):
        open_study(url, 's', make_sampler('tpe', 1), {'toy': 2})


def test_the_objective_combines_the_metrics_and_penalises_failures():
    obj = Objective(rmse=0.1, sse=1.0, sps=0.05, ts_na=0.25, penalty=100.0)
    row = {'status': 'ok', 'rmse_mm': 60.0, 'sse_mm': 2.0, 'sps': 10.0,
           'steps': [{'ts_s': None}, {'ts_s': 0.5}, {'ts_s': None}]}
    assert obj.cost(row) == pytest.approx(6.0 + 2.0 + 0.5 + 0.5)
    assert obj.cost({**row, 'status': 'error'}) == 100.0
    assert obj.cost({**row, 'sse_mm': None}) == 100.0
    assert obj.score([row, {**row, 'status': 'error'}]) == pytest.approx((9.0 + 100.0) / 2)


def test_the_shipped_tuning_config_is_valid_and_its_held_out_set_is_disjoint():
    tuning = load_tuning()
    assert not set(tuning.tuning.mass_kg) & set(tuning.held_out.mass_kg)
    assert not set(tuning.tuning.seeds) & set(tuning.held_out.seeds)
    assert tuning.tuning.mc_seed != tuning.held_out.mc_seed
    assert set(tuning.space) == {'smc3', 'smc7', 'smci3', 'smci7', 'dvmpc'}


def _gains(tmp_path, controller='smc3', **gains):
    path = tmp_path / f'{controller}.yaml'
    write_gains_file(path, GainsFile(controller, 'hfc', 0, gains or {'omega': 30.0, 'eps': 1e-3},
                                     'test'), 'test')
    return path


def test_a_gains_file_loads_in_simulate_compare_study_and_the_node(tmp_path, capsys):
    path = _gains(tmp_path)
    g = load_gains_file(path)
    assert g.gains == {'omega': 30.0, 'eps': 1e-3}
    args = ['--controller', 'smc3', '--json']
    assert main(['simulate', *args, '--gains', str(path), '--bag', str(tmp_path / 'a')]) == 0
    by_file = json.loads(capsys.readouterr().out)
    assert main(['simulate', *args, '--gain', 'omega=30', '--gain', 'eps=0.001',
                 '--bag', str(tmp_path / 'b')]) == 0
    by_flags = json.loads(capsys.readouterr().out)
    assert main(['simulate', *args, '--bag', str(tmp_path / 'c')]) == 0
    published = json.loads(capsys.readouterr().out)
    del by_file['bag'], by_flags['bag'], published['bag']
    assert by_file == by_flags != published
    # --gain overrides the file
    assert main(['simulate', *args, '--gains', str(path), '--gain', 'omega=40',
                 '--gain', 'eps=0.0005', '--bag', str(tmp_path / 'd')]) == 0
    overridden = json.loads(capsys.readouterr().out)
    del overridden['bag']
    assert overridden == published
    assert main(['compare', '--controllers', 'smc3', '--gains', str(path),
                 '--out', str(tmp_path / 'cmp')]) == 0
    capsys.readouterr()
    spec = tmp_path / 's.yaml'
    spec.write_text(f'grids: [{{controllers: [smc3, smc7], gains: [{path.name}]}}]\n')
    tasks = load_spec(spec).tasks
    assert [t.config.gains for t in tasks] == [g.gains, {}]
    spec.write_text('grids: [{controllers: [smc3, smc7]}]\n')
    assert [t.config.gains for t in load_spec(spec, [g]).tasks] == [g.gains, {}]
    params = tmp_path / 'p.yaml'
    write_params_file(params, g)
    values = check_params_file(params, ['controller'])['controller']
    specs = controller_specs()
    defaults = {s.name: s.default for s in specs}
    config = build_controller_config({**defaults, **values},
                                     {s.name: s.default for s in specs if '.' in s.name})
    assert config.controller == 'smc3' and config.overrides() == g.gains
    assert controller_builder(specs)({**defaults, **values}).overrides() == g.gains


def test_a_dvmpc_gains_file_keeps_counts_as_integers_and_names_what_was_fixed(tmp_path):
    # tune gets --gain values as floats; rclpy refuses a double for an integer parameter
    path, params = tmp_path / 'dvmpc.yaml', tmp_path / 'dvmpc.params.yaml'
    g = GainsFile('dvmpc', 'hfc', 0, {'node_budget': 4200.0, 'beam_decel': 5.0, 'w_du': 2e-3})
    fixed = {'node_budget': 'fixed: x', 'beam_decel': 'fixed: x'}
    write_gains_file(path, g, 'tuned: x', sources=fixed)
    write_params_file(params, g)
    doc = yaml.safe_load(path.read_text())['gains']
    assert doc['node_budget']['value'] == 4200 and type(doc['node_budget']['value']) is int
    assert type(doc['beam_decel']['value']) is float and type(doc['w_du']['value']) is float
    assert [doc[k]['source'] for k in ('node_budget', 'beam_decel', 'w_du')] == \
        ['fixed: x', 'fixed: x', 'tuned: x']
    node = yaml.safe_load(params.read_text())['controller']['ros__parameters']['dvmpc']
    assert type(node['node_budget']) is int and node['node_budget'] == 4200
    smc = GainsFile('smci3', 'hfc', 0, {'zeta': 5.0, 'omega': 5.0, 'eps': 5e-3})
    write_params_file(params, smc)         # SMC's zeta (unit 1) is a float parameter
    node = yaml.safe_load(params.read_text())['controller']['ros__parameters']['smci3']
    assert type(node['zeta']) is float and type(node['omega']) is float
    assert load_gains_file(path).gains == {'node_budget': 4200, 'beam_decel': 5.0, 'w_du': 2e-3}


@pytest.mark.parametrize('change, words', [
    ({'omega': {'value': -1.0}}, 'omega = -1.0 rad/s is out of range [0.1, 10000]'),
    ({'eps': {'value': 0.5}}, 'eps = 0.5 m is out of range (0, 0.1]'),
    ({'eps': {'unit': 'mm'}}, 'eps'),
    ({'kp': {'value': 1.0, 'unit': '1', 'source': 'x'}}, 'gains.kp is not a numeric gain'),
])
def test_a_gains_file_with_a_gain_out_of_range_is_refused_clearly(tmp_path, capsys, change,
                                                                  words):
    path = _gains(tmp_path)
    doc = yaml.safe_load(path.read_text())
    for gain, leaf in change.items():
        doc['gains'][gain] = {**doc['gains'].get(gain, {}), **leaf}
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError, match='smc3.yaml') as info:
        load_gains_file(path)
    assert words in str(info.value)
    assert main(['simulate', '--controller', 'smc3', '--gains', str(path),
                 '--bag', str(tmp_path / 'bag')]) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / 'bag').exists()


def test_a_gains_file_of_another_controller_is_refused_by_simulate(tmp_path, capsys):
    path = _gains(tmp_path)
    assert main(['simulate', '--controller', 'smc7', '--gains', str(path),
                 '--bag', str(tmp_path / 'bag')]) == 2
    assert 'holds smc3 gains, --controller is smc7' in capsys.readouterr().err


@pytest.mark.parametrize('path', TUNED, ids=[p.name for p in TUNED])
def test_every_shipped_tuned_file_loads_and_has_its_params_file(path):
    g = load_gains_file(path)
    assert path.name.startswith(f'{g.controller}_{g.cylinder}_zoh{g.zoh_ms}_tuned')
    assert g.command.startswith('pneumatic-servo tune ')
    params = path.with_name(path.stem + '.params.yaml')
    values = check_params_file(params, ['controller'])['controller']
    assert {k.split('.', 1)[1]: v for k, v in values.items() if '.' in k} == g.gains


def test_tune_writes_a_gains_file_and_its_held_out_comparison(tmp_path, capsys):
    doc = yaml.safe_load((share_dir() / 'config' / 'tuning.yaml').read_text())
    doc['scenarios'] = {'tuning': {'mass_kg': [2.14], 'seeds': [0], 'mc_samples': 0,
                                   'mc_seed': 0},
                        'held_out': {'mass_kg': [3.0], 'seeds': [1], 'mc_samples': 0,
                                     'mc_seed': 0}}
    del doc['space']['smc3']['eps']                 # eps fixed by --gain below, not tuned
    config = tmp_path / 'tuning.yaml'
    config.write_text(yaml.safe_dump(doc))
    out = tmp_path / 'smc3_tuned.yaml'
    assert main(['tune', '--controller', 'smc3', '--trials', '3', '--workers', '1',
                 '--tuning-config', str(config), '--optuna-storage', f'sqlite:///{tmp_path}/t.db',
                 '--gain', 'eps=0.001', '--out', str(out)]) == 0
    printed = capsys.readouterr().out
    assert '| default + fixed |' in printed and '| tuned |' in printed   # eps fixed in both
    assert '| default + fixed |' in out.read_text()   # the held-out table heads the file
    g = load_gains_file(out)
    assert set(g.gains) == {'omega', 'zeta', 'eps'} and g.command.startswith('pneumatic-servo')
    sources = {k: v['source'] for k, v in yaml.safe_load(out.read_text())['gains'].items()}
    assert g.gains['eps'] == 0.001
    assert sources['eps'].startswith('fixed (--gain or --gains, not tuned): ')
    assert sources['omega'].startswith('tuned: ') and sources['zeta'].startswith('tuned: ')
    assert Path(str(out).replace('.yaml', '.params.yaml')).is_file()
    assert main(['tune', '--controller', 'smc3', '--trials', '3', '--out', str(out)]) == 2


def test_tune_on_a_cylinder_file_names_it_so_that_its_gains_load_from_anywhere(
        tmp_path, capsys, monkeypatch):
    """Check a tuning of a file cylinder: default storage, tuned_for by path, used elsewhere."""
    doc = yaml.safe_load((share_dir() / 'config' / 'tuning.yaml').read_text())
    one = {'mass_kg': [2.14], 'seeds': [0], 'mc_samples': 0, 'mc_seed': 0}
    doc['scenarios'] = {'tuning': one, 'held_out': {**one, 'seeds': [1]}}
    rig = tmp_path / 'rig'
    rig.mkdir()
    (rig / 'tuning.yaml').write_text(yaml.safe_dump(doc))
    write_cylinder(rig, 'hfc', 'mine', {'cylinder.mass': 3.0})
    monkeypatch.chdir(rig)
    assert main(['tune', '--controller', 'smc3', '--cylinder', './mine.yaml', '--trials', '2',
                 '--workers', '1', '--tuning-config', 'tuning.yaml',
                 '--out', 'g.yaml']) == 0
    assert (rig / 'tune_smc3_mine_zoh0.db').is_file()   # the default storage, by the stem
    assert 'SMC3 gains tuned for the MINE' in (rig / 'g.yaml').read_text()
    monkeypatch.chdir(tmp_path)
    g = load_gains_file(rig / 'g.yaml')
    assert g.cylinder == str(rig / 'mine.yaml')
    # written relative to the gains file: the two may move together
    assert yaml.safe_load((rig / 'g.yaml').read_text())['tuned_for']['cylinder'] == 'mine.yaml'
    capsys.readouterr()
    assert main(['simulate', '--controller', 'smc3', '--cylinder', 'rig/mine.yaml',
                 '--gains', 'rig/g.yaml', '--bag', 'a']) == 0
    assert 'warning' not in capsys.readouterr().err
    # made for the file: applied to a preset or another hold, it says so (and still runs)
    assert main(['simulate', '--controller', 'smc3', '--gains', 'rig/g.yaml', '--zoh-ms', '5',
                 '--bag', 'b']) == 0
    assert capsys.readouterr().err.strip().splitlines() == [
        'warning: --gains rig/g.yaml: smc3 gains tuned for mine ZOH 0 ms, used on hfc ZOH 5 ms']
    spec = tmp_path / 's.yaml'
    spec.write_text('grids: [{controllers: smc3, cylinders: [rig/mine.yaml, hfc], '
                    'gains: [rig/g.yaml]}]\n')
    assert load_spec(spec).warnings == (
        f'{spec}: grids[0]: smc3 gains tuned for mine ZOH 0 ms, used on hfc ZOH 0 ms',)
    params = check_params_file(rig / 'g.params.yaml', ['controller'])['controller']
    assert params['cylinder'] == str(rig / 'mine.yaml')   # the node's check loads the file


def test_a_gains_file_names_its_cylinder_file_relative_to_itself_and_checks_it(tmp_path):
    write_cylinder(tmp_path, 'lfc', 'mine', {})
    path = _gains(tmp_path)
    doc = yaml.safe_load(path.read_text())
    doc['tuned_for']['cylinder'] = 'mine.yaml'
    path.write_text(yaml.safe_dump(doc))
    assert load_gains_file(path).cylinder == str(tmp_path / 'mine.yaml')
    doc['tuned_for']['cylinder'] = 'gone.yaml'
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError, match=r"tuned_for.cylinder = 'gone.yaml' is neither a "
                                          r'preset \(hfc, lfc\) nor an existing cylinder file'):
        load_gains_file(path)
