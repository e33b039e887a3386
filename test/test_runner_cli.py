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

"""The headless runner and the pneumatic-servo CLI: determinism, bag scoring, bad input."""

import json

import pytest

from pneumatic_servo.experiment.cli import main
from pneumatic_servo.experiment.evaluation import score_run, steps_from_reference
from pneumatic_servo.experiment.runner import RunConfig, simulate
from pneumatic_servo.record import run_arrays
from pneumatic_servo.wire.bag import read_run, write_run


@pytest.fixture(scope='module')
def smc3_run():
    return simulate(RunConfig(controller='smc3', seed=3))


def test_same_seed_gives_identical_bag_contents(tmp_path, smc3_run):
    again = simulate(RunConfig(controller='smc3', seed=3))
    write_run(tmp_path / 'a', smc3_run.run)
    write_run(tmp_path / 'b', again.run)
    a, b = read_run(tmp_path / 'a'), read_run(tmp_path / 'b')
    assert a.samples == b.samples and a.commands == b.commands
    assert a.internals == b.internals and a.truths == b.truths


def test_another_seed_gives_other_sensor_noise(smc3_run):
    other = simulate(RunConfig(controller='smc3', seed=4))
    assert [s.pa for s in other.run.samples[:50]] != [s.pa for s in smc3_run.run.samples[:50]]


def test_steps_found_in_the_reference_are_the_trajectory_steps(smc3_run):
    t, y, y_ref, _ = run_arrays(smc3_run.run)
    found = steps_from_reference(t, y, y_ref)
    assert [s[0] for s in found] == pytest.approx([0.0, 1.0, 2.0, 3.0], abs=1e-9)
    assert [s[1] for s in found] == [s[1] for s in smc3_run.trajectory.steps]


def test_evaluate_of_the_runner_bag_equals_the_in_memory_metrics(tmp_path, smc3_run, capsys):
    write_run(tmp_path / 'bag', smc3_run.run)
    assert score_run(read_run(tmp_path / 'bag')) == smc3_run.metrics
    assert main(['evaluate', '--json', str(tmp_path / 'bag')]) == 0
    row = json.loads(capsys.readouterr().out.strip())
    assert set(row) == {'bag', 'rmse_mm', 'sps', 'sse_mm', 'ts_s', 'os_mm', 'steps'}
    assert row['rmse_mm'] == pytest.approx(smc3_run.metrics.rmse * 1e3)
    assert len(row['steps']) == 4
    assert set(row['steps'][0]) == {'sse_mm', 'ts_s', 'os_mm', 'incomplete'}


def test_simulate_writes_its_bag_and_prints_the_table(tmp_path, capsys):
    assert main(['simulate', '--controller', 'smc7', '--zoh-ms', '5', '--mass-kg', '3.24',
                 '--bag', str(tmp_path / 'run')]) == 0
    out = capsys.readouterr().out
    assert 'smc7' in out and 'RMSE' in out
    assert read_run(tmp_path / 'run').controller == 'smc7'


def test_compare_writes_bags_figures_and_one_table(tmp_path, capsys):
    out = tmp_path / 'cmp'
    assert main(['compare', '--controllers', 'smc3,smci7', '--out', str(out)]) == 0
    text = capsys.readouterr().out
    assert 'smc3' in text and 'smci7' in text
    assert {p.name for p in out.iterdir()} == {'smc3', 'smci7', 'smc3.png', 'smci7.png',
                                               'compare.png'}
    assert (out / 'compare.png').read_bytes()[:4] == b'\x89PNG'
    # written under a hidden sibling and renamed, yet with the modes of any new directory
    (tmp_path / 'plain').mkdir()
    assert out.stat().st_mode == (tmp_path / 'plain').stat().st_mode
    assert not [p for p in tmp_path.iterdir() if p.name.startswith('.')]


def _fails(argv, capsys, *words):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    for w in words:
        assert w in err, err
    return err


@pytest.mark.parametrize('argv, words', [
    (['simulate', '--controller', 'pid'], ['controller', 'pid', 'smc3']),
    (['simulate', '--controller', 'smc3', '--cylinder', 'xfc'], ['cylinder', 'xfc']),
    (['simulate', '--controller', 'smc3', '--zoh-ms', '-5'], ['zoh-ms', '-5']),
    (['simulate', '--controller', 'smc3', '--mass-kg', '-1'], ['--mass-kg: mass = -1']),
    (['simulate', '--controller', 'smc3', '--model-mass-kg', '500'],
     ['--model-mass-kg: model_mass = 500']),
    (['compare', '--controllers', 'smc3,foo'], ['controller', 'foo']),
    (['simulate', '--controller', 'smc3', '--gain', 'eps=-1'], ['eps', '-1', 'range']),
    (['simulate', '--controller', 'smc3', '--gain', 'beta=0.003'], ['beta', 'smc3']),
    (['simulate', '--controller', 'smc3', '--gain', 'eps'], ['--gain', 'NAME=VALUE']),
    (['simulate', '--controller', 'dvmpc', '--zoh-ms', '5', '--gain', 'node_budget=0'],
     ['node_budget', '0', 'integer in [1, ']),
])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, argv, words):
    bag = tmp_path / 'never'
    extra = ['--bag', str(bag)] if argv[0] == 'simulate' else ['--out', str(bag)]
    _fails(argv + extra, capsys, *words)
    assert not bag.exists()


def test_existing_output_paths_are_refused_and_kept(tmp_path, capsys):
    (tmp_path / 'taken').mkdir()
    (tmp_path / 'taken' / 'keep.txt').write_text('mine')
    _fails(['simulate', '--controller', 'smc3', '--bag', str(tmp_path / 'taken')], capsys,
           'exists')
    _fails(['compare', '--out', str(tmp_path / 'taken')], capsys, 'exists')
    assert [p.name for p in (tmp_path / 'taken').iterdir()] == ['keep.txt']


def test_evaluate_says_why_a_run_without_steps_has_no_step_metrics(tmp_path, capsys):
    assert main(['simulate', '--controller', 'smc3', '--trajectory', 'sine',
                 '--trajectory-param', 'duration=0.5', '--bag', str(tmp_path / 's')]) == 0
    capsys.readouterr()
    assert main(['evaluate', str(tmp_path / 's')]) == 0
    *table, note = capsys.readouterr().out.strip().splitlines()
    assert table[-1].split()[-3:] == ['N/A', 'N/A', 'N/A']
    assert note.startswith(f'{tmp_path / "s"}: its reference holds no set-point step')


def test_evaluate_names_missing_corrupt_and_foreign_bags(tmp_path, capsys):
    _fails(['evaluate', str(tmp_path / 'nothing')], capsys, 'nothing', 'no such bag')
    (tmp_path / 'junk').mkdir()
    (tmp_path / 'junk' / 'metadata.yaml').write_text('rosbag2_bagfile_information: 3')
    _fails(['evaluate', str(tmp_path / 'junk')], capsys, 'junk')


def test_a_gain_override_changes_the_controller_and_is_recorded(tmp_path):
    wide = simulate(RunConfig(controller='smc3', gains={'eps': 0.02}))
    # A 20 mm deadband leaves the piston short of the first 200 mm step by about that much.
    assert 0.005 < abs(wide.metrics.steps[0].sse) <= 0.03
    assert wide.run.metadata['gains'] == "{'eps': 0.02}"


def test_a_cli_gain_sets_an_integer_dvmpc_setting(tmp_path):
    assert main(['simulate', '--controller', 'dvmpc', '--zoh-ms', '10', '--gain',
                 'node_budget=300', '--bag', str(tmp_path / 'b')]) == 0
    run = simulate(RunConfig(controller='dvmpc', zoh_ms=10, gains={'node_budget': 300.0})).run
    solves = [i for i in run.internals if i['nodes'] > 0]
    assert solves and all(i['budget_hit'] == 1.0 for i in solves)   # 300 steps cannot hold it


def test_runner_bag_has_the_simulated_graphs_topics_and_its_final_report(tmp_path, smc3_run):
    from rosbags.highlevel import AnyReader

    from pneumatic_servo.wire.bag import TYPESTORE
    write_run(tmp_path / 'bag', smc3_run.run)
    with AnyReader([tmp_path / 'bag'], default_typestore=TYPESTORE) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        (conn,) = [c for c in reader.connections if c.topic.endswith('/metrics')]
        (_, _, raw), = list(reader.messages(connections=[conn]))
        report = reader.deserialize(raw, conn.msgtype).status[0]
    assert topics == {
        '/pneumatic_servo/sample': 'control_msgs/msg/DynamicJointState',
        '/pneumatic_servo/valve_command': 'control_msgs/msg/DynamicJointState',
        '/pneumatic_servo/reference': 'control_msgs/msg/DynamicJointState',
        '/pneumatic_servo/controller_state': 'control_msgs/msg/DynamicJointState',
        '/pneumatic_servo/truth': 'control_msgs/msg/DynamicJointState',
        '/pneumatic_servo/metrics': 'diagnostic_msgs/msg/DiagnosticArray',
        '/clock': 'rosgraph_msgs/msg/Clock'}
    values = {kv.key: kv.value for kv in report.values}
    assert float(values['rmse_m']) == smc3_run.metrics.rmse
    assert values['step_0_sse_m'] == repr(smc3_run.metrics.steps[0].sse)


def test_help_describes_the_command(capsys):
    with pytest.raises(SystemExit):
        main(['--help'])
    out = capsys.readouterr().out
    assert 'simulate, evaluate and compare controllers' in out
    with pytest.raises(SystemExit):
        main(['evaluate', '--help'])
    assert 'score bags with the thesis metrics' in capsys.readouterr().out


def test_compare_takes_the_trajectory_and_its_parameters(tmp_path, capsys):
    out = tmp_path / 'cmp'
    assert main(['compare', '--controllers', 'smc3', '--trajectory', 'square',
                 '--trajectory-param', 'period=1.0', '--trajectory-param', 'duration=2.0',
                 '--out', str(out)]) == 0
    assert 'trajectory square' in capsys.readouterr().out
    run = read_run(out / 'smc3')
    # A 1 s square wave over 2 s: four half periods of 0.5 s, 2000 samples.
    assert len(run.samples) == 2000
    assert len({r.y for r in run.references}) == 2


def test_a_bad_trajectory_parameter_is_one_line(tmp_path, capsys):
    _fails(['simulate', '--controller', 'smc3', '--trajectory', 'sine', '--trajectory-param',
            'amplitude=-1', '--bag', str(tmp_path / 'b')], capsys, 'amplitude', '-1', 'range')
    _fails(['compare', '--trajectory-param', 'duration', '--out', str(tmp_path / 'c')], capsys,
           'NAME=VALUE')
    # 0.5 m of amplitude leaves the HFC's 20.4-620.4 mm stroke: refused before simulating.
    _fails(['simulate', '--controller', 'smc3', '--trajectory', 'sine', '--trajectory-param',
            'amplitude=0.5', '--bag', str(tmp_path / 'b')], capsys, 'stroke limits')
    # Shorter than one sample: found when the run is built; the bag's start is removed.
    _fails(['simulate', '--controller', 'smc3', '--trajectory', 'sine', '--trajectory-param',
            'duration=0.0005', '--bag', str(tmp_path / 'b')], capsys, 'dt = 0.001 s')
    assert list(tmp_path.iterdir()) == []


def test_compare_says_on_stdout_which_controller_it_skipped(tmp_path, capsys):
    assert main(['compare', '--zoh-ms', '7', '--controllers', 'smc3,dvmpc',
                 '--out', str(tmp_path / 'c')]) == 0
    out = capsys.readouterr().out
    assert 'dvmpc: skipped' in out and '7 ms hold' in out
    names = sorted(p.name for p in (tmp_path / 'c').iterdir())
    assert names == ['compare.png', 'smc3', 'smc3.png']
