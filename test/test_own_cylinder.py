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

"""A user's own cylinder file: accepted wherever a cylinder is named, its mass used, validated."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
import re

import pytest

from cylinder_files import write_cylinder

from pneumatic_servo.errors import ConfigError
from pneumatic_servo.experiment.cli import main
from pneumatic_servo.experiment.runner import RunConfig, simulate
from pneumatic_servo.graph import node_params as npar
from pneumatic_servo.graph import params_file as pfile
from pneumatic_servo.hardware.config import load_rig
from pneumatic_servo.model.params import load_cylinder
from pneumatic_servo.resources import config_path
from pneumatic_servo.wire.bag import read_run

_SHORT = {'trajectory': 'sine', 'trajectory_params': {'duration': 0.6}}


def _own(tmp_path: Path, base: str = 'hfc', name: str = 'mine', **values) -> Path:
    """Write a copy of config/<base>.yaml named `name` with {'a__b': value} leaf values set."""
    return write_cylinder(tmp_path, base, name,
                          {k.replace('__', '.'): v for k, v in values.items()})


def test_the_files_mass_is_the_payload_and_the_model_mass_unless_overridden(tmp_path):
    heavy = _own(tmp_path, cylinder__mass=20.0)
    light = _own(tmp_path, name='light')
    r_heavy = simulate(RunConfig(cylinder=str(heavy), **_SHORT))
    r_light = simulate(RunConfig(cylinder=str(light), **_SHORT))
    assert r_heavy.run.metadata['mass'] == '20.0' and r_heavy.run.metadata['model_mass'] == '20.0'
    # ten times the mass: the piston travels less in the first 0.2 s under the same law
    k = 200
    travel = [abs(r.run.truths[k].y - r.run.truths[0].y) for r in (r_heavy, r_light)]
    assert travel[0] < 0.7 * travel[1]
    # a flag wins over the file, each for its own mass
    r_flag = simulate(RunConfig(cylinder=str(heavy), mass=2.14, **_SHORT))
    assert r_flag.run.metadata['mass'] == '2.14' and r_flag.run.metadata['model_mass'] == '20.0'
    assert abs(r_flag.run.truths[k].y - r_flag.run.truths[0].y) > 1.3 * travel[0]


def test_a_renamed_hfc_file_runs_the_same_plant_as_the_preset(tmp_path):
    mine = _own(tmp_path)
    a = simulate(RunConfig(cylinder=str(mine), controller='smc3', **_SHORT))
    b = simulate(RunConfig(cylinder='hfc', controller='smc3', **_SHORT))
    ya = [t.y for t in a.run.truths]
    yb = [t.y for t in b.run.truths]
    assert max(abs(x - y) for x, y in zip(ya, yb, strict=True)) < 1e-6


def test_cli_simulate_takes_a_cylinder_file(tmp_path, capsys):
    mine = _own(tmp_path, friction__fs0_p=50.0)
    assert main(['simulate', '--controller', 'smc3', '--cylinder', str(mine), '--trajectory',
                 'sine', '--mass-kg', '3.0', '--bag', str(tmp_path / 'b')]) == 0
    assert read_run(tmp_path / 'b').controller == 'smc3'
    assert 'RMSE' in capsys.readouterr().out


def test_cli_refuses_a_bad_cylinder_file_in_one_line(tmp_path, capsys):
    bad = _own(tmp_path, gas__T=20.0)
    assert main(['simulate', '--controller', 'smc3', '--cylinder', str(bad),
                 '--bag', str(tmp_path / 'b')]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert str(bad) in err and 'gas.T = 20.0 K' in err and '[223.15, 373.15]' in err
    assert not (tmp_path / 'b').exists()
    assert main(['simulate', '--controller', 'smc3', '--cylinder', 'nofile.yaml',
                 '--bag', str(tmp_path / 'b')]) == 2
    assert 'neither a preset' in capsys.readouterr().err


def _text(tmp_path: Path, text: str) -> Path:
    f = tmp_path / 'c.yaml'
    f.write_text(text, encoding='utf-8')
    return f


def test_duplicate_keys_are_refused_naming_the_key_and_both_lines(tmp_path):
    text = config_path('hfc').read_text(encoding='utf-8')
    text = text.replace('  mass: {value: 2.14', '  mass: {value: 200.0, unit: kg, source: x}\n'
                        '  mass: {value: 2.14', 1)
    with pytest.raises(ConfigError, match=r"duplicate key 'mass' \(first at line \d+\)"):
        load_cylinder(_text(tmp_path, text))


@pytest.mark.parametrize('written', ['6.0e5', '6e5', '6.0E+5', '600000'])
def test_exponent_without_sign_or_dot_is_the_number_meant(tmp_path, written):
    text = config_path('hfc').read_text(encoding='utf-8')
    text = text.replace('ps: {value: 600000.0,', f'ps: {{value: {written},', 1)
    assert load_cylinder(_text(tmp_path, text)).ps == 600000.0


@pytest.mark.parametrize('base, values, words', [
    ('hfc', {'gas__T': 20.0}, ['gas.T = 20.0 K', '[223.15, 373.15]']),
    ('hfc', {'friction__fc0_p': 60.0}, ['friction.fc0_p = 60.0 N', '[0, 56.7]', 'fs0_p']),
    ('hfc', {'friction__fc0_n': 57.0}, ['friction.fc0_n = 57.0 N', '[0, 56.9]']),
    ('lfc', {'friction__fc': 19.0}, ['friction.fc = 19.0 N', '[0, 18]', 'static']),
    ('hfc', {'simulation__dt': 0.02}, ['simulation.dt = 0.02 s', '(0, 0.01)', 'estimator.cutoff']),
])
def test_implausible_values_are_refused_naming_file_field_value_and_range(
        tmp_path, base, values, words):
    f = _own(tmp_path, base, **values)
    with pytest.raises(ConfigError) as info:
        load_cylinder(f)
    message = str(info.value)
    assert message.startswith(str(f)) and '\n' not in message
    for w in words:
        assert w in message, message


def test_graph_params_take_a_file_and_its_mass(tmp_path):
    mine = _own(tmp_path, cylinder__mass=5.0)
    values = {s.name: s.default for s in npar.plant_specs()}
    values['cylinder'] = str(mine)
    assert npar.build_plant_config(values).run.mass == 5.0
    values['mass_kg'] = 3.0
    assert npar.build_plant_config(values).run.mass == 3.0
    specs = npar.controller_specs(str(mine))
    ctrl = {s.name: s.default for s in specs}
    ctrl['cylinder'] = str(mine)
    assert npar.build_controller_config(ctrl, ctrl).model_mass == 5.0
    run = pfile.run_config_from_params({'plant': {'cylinder': str(mine), 'mass_kg': 0.0}})
    assert run.mass is None


def test_rig_config_names_a_cylinder_file_beside_it(tmp_path):
    _own(tmp_path, cylinder__mass=4.0)
    text = config_path('rig_sim').read_text(encoding='utf-8')
    rig_file = tmp_path / 'rig.yaml'
    rig_file.write_text(re.sub(r'^cylinder: hfc$', 'cylinder: mine.yaml', text, flags=re.M),
                        encoding='utf-8')
    rig = load_rig(rig_file)
    assert rig.cylinder.mass == 4.0
    assert rig.cylinder_ref == str((tmp_path / 'mine.yaml').resolve())
    assert load_cylinder(rig.cylinder_ref) == replace(rig.cylinder)


def test_the_python_api_takes_a_loaded_file_of_any_name(tmp_path):
    mine = load_cylinder(_own(tmp_path, name='my_rig', cylinder__stroke=0.4))
    result = simulate(RunConfig(controller='smc3'), cylinder=mine)
    ys = [t.y for t in result.run.truths]
    geo = mine.geometry
    # the default multistep fits the file's 400 mm stroke (HFC steps as fractions of it)
    assert geo.y_a0 < min(ys) and max(ys) < geo.y_b0
    assert max(r.y for r in result.run.references) < geo.y_a0 + 0.75 * geo.stroke
    from pneumatic_servo.experiment.trajectories import make_trajectory
    with pytest.raises(ValueError) as info:
        make_trajectory('sine', 'xfc')
    assert len(str(info.value)) < 120


def test_dvmpc_takes_the_weights_of_the_preset_with_the_same_friction(tmp_path):
    from pneumatic_servo.control.dvmpc.controller import load_settings, weights_for
    from pneumatic_servo.control.registry import make_controller
    rod = load_cylinder(_own(tmp_path, 'lfc', name='my_rod'))
    rodless = load_cylinder(_own(tmp_path, 'hfc', name='my_rodless'))
    assert weights_for(rod) == 'lfc' and weights_for(rodless) == 'hfc'
    dvmpc = make_controller('dvmpc', rod, hold_ms=5)
    assert dvmpc.inner.settings == load_settings('lfc', 5)
