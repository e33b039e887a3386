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


"""Studies: spec validation, seeded Monte Carlo, Dask execution, resume, table and report."""

import json

import pytest

from cylinder_files import write_cylinder

from pneumatic_servo.errors import ConfigError
from pneumatic_servo.experiment.cli import main
from pneumatic_servo.model.params import load_cylinder
from pneumatic_servo.studies.execute import FREE_PORT
from pneumatic_servo.studies.perturb import draw_factors, GROUPS, perturb, read_distribution
from pneumatic_servo.studies.spec import load_spec
from pneumatic_servo.studies.table import COLUMNS, Table

distributed = pytest.importorskip('distributed')

TINY = """
name: tiny
grids:
  - name: nominal
    controllers: [smc3, smc7]
    zoh_ms: [0, 5]
  - name: mc
    controllers: smc3
    mass_kg: 3.24
    monte_carlo:
      samples: 2
      seed: 11
      friction: {distribution: uniform, low: 0.8, high: 1.2}
      supply_pressure: {distribution: normal, mean: 1.0, std: 0.02}
"""


def _spec(tmp_path, text=TINY, name='tiny.yaml'):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_tiny_study_table_holds_one_row_per_run_with_the_cli_metrics(tmp_path, capsys):
    spec = _spec(tmp_path)
    table = tmp_path / 'tiny.csv'
    assert main(['study', str(spec), '--table', str(table), '--workers', '1']) == 0
    rows = Table(table).rows()
    assert len(rows) == 6 == len({r['run_id'] for r in rows})
    assert all(r['status'] == 'ok' for r in rows)
    assert (tmp_path / 'tiny.md').is_file()
    capsys.readouterr()
    for controller, zoh in (('smc7', 5), ('smc3', 0)):
        assert main(['simulate', '--controller', controller, '--zoh-ms', str(zoh), '--json',
                     '--bag', str(tmp_path / f'{controller}{zoh}')]) == 0
        cli = json.loads(capsys.readouterr().out)
        row, = [r for r in rows if r['grid'] == 'nominal' and r['controller'] == controller
                and r['zoh_ms'] == zoh]
        for key in ('rmse_mm', 'sps', 'sse_mm', 'ts_s', 'os_mm', 'steps'):
            assert row[key] == cli[key], key


def test_a_perturbed_plant_changes_the_run_and_records_its_factors(tmp_path, client):
    from pneumatic_servo.studies.execute import run_study
    spec = load_spec(_spec(tmp_path))
    table = Table(tmp_path / 't.csv')
    run_study(spec.tasks, table, client)
    mc = [r for r in table.rows() if r['grid'] == 'mc']
    assert [r['mc_sample'] for r in sorted(mc, key=lambda r: r['mc_sample'])] == [0, 1]
    assert all(0.8 <= r['f_friction'] <= 1.2 and r['f_friction'] != 1.0 for r in mc)
    assert all(r['f_dead_volumes'] == 1.0 for r in mc)
    # SMC3 reads no pressure: only the plant's perturbation can make the two runs differ
    assert mc[0]['rmse_mm'] != mc[1]['rmse_mm']


def test_an_interrupted_study_resumes_without_repeating_finished_runs(tmp_path, client):
    from pneumatic_servo.studies.execute import run_study
    spec = load_spec(_spec(tmp_path))
    table = Table(tmp_path / 't.csv')
    calls = []

    class Killed(Exception):
        pass

    original = Table.append

    def dying_append(self, rows):
        calls.append(1)
        if len(calls) == 3:
            raise Killed()
        original(self, rows)

    Table.append = dying_append
    try:
        with pytest.raises(Killed):
            run_study(spec.tasks, table, client)
    finally:
        Table.append = original
    first = table.rows()
    assert len(first) == 2
    with open(table.path, 'a') as f:          # a torn line, as from a kill mid-write
        f.write('deadbeef,nominal,hfc,smc3,0,2.1')
    resumed = Table(table.path)
    outcome = run_study(spec.tasks, resumed, client)
    assert (outcome.skipped, outcome.ran, outcome.failed) == (2, 4, 0)
    rows = resumed.rows()
    assert len(rows) == 6 and len({r['run_id'] for r in rows}) == 6
    assert rows[:2] == first
    assert run_study(spec.tasks, resumed, client).ran == 0


def test_a_failing_run_is_recorded_and_not_retried(tmp_path, client):
    from pneumatic_servo.studies.execute import run_study
    spec = load_spec(_spec(tmp_path, 'grids: [{controllers: dvmpc, zoh_ms: 20}]\n',
                           'dv20.yaml'))
    table = Table(tmp_path / 'dv20.csv')
    assert run_study(spec.tasks, table, client).failed == 1
    row, = table.rows()
    assert row['status'] == 'error' and 'no entry for a 20 ms hold' in row['error']
    assert row['rmse_mm'] is None
    assert run_study(spec.tasks, table, client).ran == 0


@pytest.mark.parametrize('text, words', [
    ('grids: [{controllers: [smc3, pid]}]', "grids[0]: controller = 'pid' is unknown"),
    ('grids: [{controllers: smc3, zoh_ms: -5}]', 'grids[0]: zoh_ms = -5 must be an integer'),
    ('grids: [{controllers: smc3, mass_kg: 0}]', 'grids[0]: mass = 0 kg is out of range'),
    ('grids: [{controllers: smc3, masses: [1]}]', 'unknown key(s) masses'),
    ('grids: [{zoh_ms: 5}]', 'grids[0]: missing field controllers'),
    ('grids: []', 'grids = [] must be a non-empty list'),
    ('grids: [{controllers: smc3}, {controllers: smc3}]', 'repeats run 0'),
    ('grids: [{controllers: smc3, monte_carlo: {samples: 0, seed: 1, friction: '
     '{distribution: uniform, low: 0.9, high: 1.1}}}]', 'monte_carlo.samples = 0'),
    ('grids: [{controllers: smc3, monte_carlo: {samples: 2, friction: '
     '{distribution: uniform, low: 0.9, high: 1.1}}}]', 'monte_carlo: missing field seed'),
    ('grids: [{controllers: smc3, monte_carlo: {samples: 2, seed: 1, friction: '
     '{distribution: uniform, low: 1.2, high: 0.9}}}]', 'friction: low = 1.2, high = 0.9'),
    ('grids: [{controllers: smc3, monte_carlo: {samples: 2, seed: 1, friction: '
     '{distribution: normal, mean: 1.0, std: 0.5}}}]', 'friction: mean = 1.0, std = 0.5'),
    ('grids: [{controllers: smc3, monte_carlo: {samples: 2, seed: 1, friction: '
     '{distribution: gamma}}}]', "friction.distribution = 'gamma' is unknown"),
    ('grids: [{controllers: smc3, monte_carlo: {samples: 2, seed: 1, viscosity: '
     '{distribution: uniform, low: 0.9, high: 1.1}}}]', 'unknown key(s) viscosity'),
])
def test_a_bad_spec_is_refused_naming_the_file_and_the_field(tmp_path, capsys, text, words):
    path = _spec(tmp_path, text, 'bad.yaml')
    with pytest.raises(ConfigError, match='bad.yaml') as info:
        load_spec(path)
    assert words in str(info.value)
    assert main(['study', str(path), '--table', str(tmp_path / 'bad.csv')]) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / 'bad.csv').exists()


def test_a_seeded_monte_carlo_draws_the_same_perturbations_twice(tmp_path):
    first = [t.factors for t in load_spec(_spec(tmp_path)).tasks]
    again = [t.factors for t in load_spec(_spec(tmp_path)).tasks]
    assert first == again
    reseeded = _spec(tmp_path, TINY.replace('seed: 11', 'seed: 12'), 'other.yaml')
    other = [t.factors for t in load_spec(reseeded).tasks]
    assert first != other
    # a group's draws do not depend on which other groups are drawn
    u = read_distribution({'distribution': 'uniform', 'low': 0.5, 'high': 1.5}, 'x')
    alone = draw_factors({'friction': u}, 3, 7)
    both = draw_factors({'friction': u, 'dead_volumes': u}, 3, 7)
    assert alone['friction'] == both['friction'] and alone['dead_volumes'] == 1.0


def test_a_normal_factor_is_clipped_at_three_standard_deviations():
    d = read_distribution({'distribution': 'normal', 'mean': 1.0, 'std': 0.1}, 'x')
    draws = [draw_factors({'friction': d}, 0, m)['friction'] for m in range(3000)]
    assert min(draws) >= 0.7 - 1e-12 and max(draws) <= 1.3 + 1e-12
    assert abs(sum(draws) / len(draws) - 1.0) < 0.01


def test_perturb_scales_each_group_and_nothing_else():
    hfc = load_cylinder('hfc')
    f = dict(zip(GROUPS, (1.1, 0.5, 2.0, 0.9, 0.95)))
    p = perturb(hfc, f)
    assert p.friction.fs0_p == pytest.approx(1.1 * hfc.friction.fs0_p)
    assert p.friction.beta_n == pytest.approx(1.1 * hfc.friction.beta_n)
    assert p.friction.vs_p == hfc.friction.vs_p
    assert p.geometry.dead_volume_b == pytest.approx(0.5 * hfc.geometry.dead_volume_b)
    assert p.valves.a.tau_open == pytest.approx(2.0 * hfc.valves.a.tau_open)
    assert p.valves.b.c_dis == pytest.approx(0.9 * hfc.valves.b.c_dis)
    assert p.valves.b.zeta_choked == hfc.valves.b.zeta_choked
    assert p.ps == pytest.approx(0.95 * hfc.ps)
    assert (p.mass, p.geometry.area_a, p.sensors) == (hfc.mass, hfc.geometry.area_a,
                                                      hfc.sensors)
    lfc = load_cylinder('lfc')
    assert perturb(lfc, {'friction': 2.0}).friction.fc == pytest.approx(2 * lfc.friction.fc)
    assert perturb(lfc, {}) == lfc


def test_a_table_of_another_layout_is_refused(tmp_path):
    path = tmp_path / 'other.csv'
    path.write_text('a,b,c\n1,2,3\n')
    with pytest.raises(ConfigError, match='not a study table'):
        Table(path)
    assert path.read_text() == 'a,b,c\n1,2,3\n'


def test_the_report_holds_the_thesis_cells_and_the_figures(tmp_path, client):
    from pneumatic_servo.studies.execute import run_study
    from pneumatic_servo.studies.report import write_report
    payload = '  - {name: payload, controllers: smc3, zoh_ms: 5, mass_kg: [0.95, 3.24]}\n'
    spec = load_spec(_spec(tmp_path, TINY + payload))
    table = Table(tmp_path / 't.csv')
    run_study(spec.tasks, table, client)
    rows = table.rows()
    out = write_report(rows, tmp_path / 'r.md', 'tiny')
    text = out.read_text()
    r, = [r for r in rows if r['grid'] == 'nominal' and r['controller'] == 'smc3'
          and r['zoh_ms'] == 5]
    assert '| SMC3 | ' in text and f'{r["rmse_mm"]:.2f} / {r["sps"]:.1f} / ' in text
    assert '| controller | no hold | ZOH 5 ms |' in text
    assert '## Monte Carlo (mc)' in text and '| SMC3 | 2 |' in text
    # the payload mismatch: the nominal 2.14 kg run beside the grid's two others
    assert '## Payload mismatch: HFC, ZOH 5 ms, model 2.14 kg, multistep' in text
    assert '| controller | 0.95 kg | 2.14 kg | 3.24 kg |' in text
    figures = sorted(p.name for p in (tmp_path / 'r_figures').iterdir())
    assert sum(f.startswith('mismatch') for f in figures) == 1
    assert sum(f.startswith('bars') for f in figures) == 3   # one per payload
    assert len(figures) == 5 and all(f in text for f in figures)


def test_the_chapter5_spec_holds_the_70_settings_of_the_thesis():
    from pneumatic_servo.resources import config_path
    tasks = load_spec(config_path('studies/chapter5')).tasks
    settings = {(t.config.cylinder, t.config.controller, t.config.zoh_ms, t.config.mass)
                for t in tasks}
    assert len(tasks) == len(settings) == 70
    smc = ('smc3', 'smc7', 'smci3', 'smci7')
    assert {(c, z) for cyl, c, z, m in settings if cyl == 'hfc' and m == 2.14
            and c in smc} == {(c, z) for c in smc for z in (0, 5, 10)}
    assert {('dvmpc', 5), ('dvmpc', 10)} <= {(c, z) for cyl, c, z, m in settings
                                             if cyl == 'hfc'}
    assert {m for cyl, c, z, m in settings if cyl == 'hfc' and z == 5} == {0.95, 2.14, 3.24}
    assert {(z, m) for cyl, c, z, m in settings if cyl == 'lfc' and c == 'dvmpc'} == \
        {(z, m) for z in (5, 10, 20) for m in (0.95, 2.14, 3.24)}
    assert all(t.config.model_mass == 2.14 and t.mc_sample == -1 for t in tasks)
    assert COLUMNS[0] == 'run_id'


def test_bags_are_written_only_on_request_and_hold_the_tabled_run(tmp_path, client):
    from pneumatic_servo.experiment.evaluation import score_run
    from pneumatic_servo.studies.execute import run_study
    from pneumatic_servo.studies.table import metric_cells
    from pneumatic_servo.wire.bag import read_run
    spec = load_spec(_spec(tmp_path, 'grids: [{controllers: smc3}]\n', 'one.yaml'))
    run_study(spec.tasks, Table(tmp_path / 'a.csv'), client)
    assert sorted(p.name for p in tmp_path.iterdir()) == ['a.csv', 'one.yaml']
    run_study(spec.tasks, Table(tmp_path / 'b.csv'), client, bag_dir=str(tmp_path / 'bags'))
    row, = Table(tmp_path / 'b.csv').rows()
    cells = metric_cells(score_run(read_run(tmp_path / 'bags' / row['run_id'])))
    assert all(cells[k] == row[k] for k in cells)


def test_study_on_an_existing_scheduler_and_report_from_its_table(tmp_path, capsys):
    spec = _spec(tmp_path, 'grids: [{controllers: [smc3, smci3], zoh_ms: 10}]\n', 'two.yaml')
    table = tmp_path / 'two.csv'
    with distributed.LocalCluster(processes=False, n_workers=1, protocol='tcp',
                                  dashboard_address=None, scheduler_kwargs=FREE_PORT
                                  ) as cluster:
        assert main(['study', str(spec), '--table', str(table), '--no-report',
                     '--scheduler', cluster.scheduler_address]) == 0
    assert len(Table(table).rows()) == 2 and not (tmp_path / 'two.md').exists()
    assert main(['report', str(table)]) == 0
    text = (tmp_path / 'two.md').read_text()
    assert '| SMCI3 | ' in text and text.startswith('# Study two\n')   # as the study's own
    capsys.readouterr()
    assert main(['report', str(tmp_path / 'none.csv')]) == 2
    assert 'none.csv does not exist' in capsys.readouterr().err


def test_the_shipped_monte_carlo_spec_compares_controllers_on_the_same_plants():
    from pneumatic_servo.resources import config_path
    tasks = load_spec(config_path('studies/monte_carlo')).tasks
    assert len(tasks) == 250
    plants = {}
    for t in tasks:
        plants.setdefault(t.config.controller, []).append(t.factors)
    assert len(plants) == 5 and all(len(p) == 50 for p in plants.values())
    assert all(p == plants['smc3'] for p in plants.values())
    assert len({f['dead_volumes'] for f in plants['smc3']}) == 50


def test_the_shipped_1_ms_dvmpc_spec_runs_the_tuned_gains_on_the_monte_carlo_plants():
    from pneumatic_servo.experiment.gains import load_gains_file
    from pneumatic_servo.resources import config_path
    mc = [t.factors for t in load_spec(config_path('studies/monte_carlo')).tasks
          if t.config.controller == 'dvmpc']
    tasks = load_spec(config_path('studies/dvmpc_1ms')).tasks
    assert len(tasks) == 200
    grids: dict = {}
    for t in tasks:
        grids.setdefault(t.grid, []).append(t)
    assert len(grids) == 4 and all([t.factors for t in g] == mc for g in grids.values())
    for grid in grids.values():
        c = grid[0].config
        if c.zoh_ms == 5:
            assert c.gains == {}                            # the published weights
        else:
            tuned = load_gains_file(config_path(f'tuned/dvmpc_{c.cylinder}_zoh0_tuned'))
            assert c.zoh_ms == 0 and c.gains == tuned.gains


def test_a_cylinder_file_in_a_spec_is_found_beside_the_spec_from_any_directory(
        tmp_path, monkeypatch):
    folder = tmp_path / 'study'
    folder.mkdir()
    write_cylinder(folder, 'hfc', 'mine', {'cylinder.mass': 3.0})
    spec = _spec(folder, 'grids: [{controllers: smc3, cylinders: [mine.yaml, hfc]}]\n')
    monkeypatch.chdir(tmp_path)
    tasks = load_spec(spec).tasks
    assert [t.config.cylinder for t in tasks] == [str(folder / 'mine.yaml'), 'hfc']
    assert tasks[0].config.mass == 3.0   # the file's mass, resolved at load
    monkeypatch.chdir(folder)
    ids = [t.run_id for t in tasks]
    assert [t.run_id for t in load_spec(spec.name).tasks] == ids
    # the file counts by its content: a moved study folder resumes, an edited file runs again
    moved = tmp_path / 'moved'
    folder.rename(moved)
    assert [t.run_id for t in load_spec(moved / spec.name).tasks] == ids
    write_cylinder(moved, 'hfc', 'mine', {'cylinder.mass': 3.5})
    again = [t.run_id for t in load_spec(moved / spec.name).tasks]
    assert again[0] != ids[0] and again[1] == ids[1]


def test_the_embedded_cluster_needs_no_fixed_port():
    """Check a study beside another cluster (port 8787 taken) starts without a warning."""
    import socket
    import warnings
    from pneumatic_servo.studies.execute import dask_client
    with socket.socket() as other, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        try:
            other.bind(('127.0.0.1', 8787))
            other.listen()
        except OSError:
            pass   # taken already: the case itself
        with dask_client(None, 1) as c:
            assert c.submit(abs, -3).result() == 3
    assert not [w for w in caught if 'already in use' in str(w.message)]
