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

"""Config validation: every broken cylinder file is refused with a message that names the fault."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from pneumatic_servo.errors import ConfigError
from pneumatic_servo.model.params import (
    ClassicalFriction,
    HfcFriction,
    load_cylinder,
    read_quantity,
)
from pneumatic_servo.resources import config_path


def _broken_copy(tmp_path: Path, name: str, path: str, edit) -> Path:
    """Write config/<name>.yaml to tmp_path with `edit(parent, key)` applied at `path`."""
    doc = yaml.safe_load(config_path(name).read_text(encoding='utf-8'))
    *parents, key = path.split('.')
    node = doc
    for part in parents:
        node = node[part]
    edit(node, key)
    out = tmp_path / f'{name}_broken.yaml'
    out.write_text(yaml.safe_dump(doc), encoding='utf-8')
    return out


def _set_value(value):
    def edit(node, key):
        node[key]['value'] = value
    return edit


def _set_unit(unit):
    def edit(node, key):
        node[key]['unit'] = unit
    return edit


def _delete(node, key):
    del node[key]


def _add_key(node, key):
    node[key] = {'value': 1.0, 'unit': '1', 'source': 'x'}


def test_published_configs_load():
    hfc, lfc = load_cylinder('hfc'), load_cylinder('lfc')
    assert isinstance(hfc.friction, HfcFriction)
    assert isinstance(lfc.friction, ClassicalFriction)
    assert hfc.geometry.area_a == hfc.geometry.area_b            # rodless
    assert lfc.geometry.area_b < lfc.geometry.area_a             # rod on the B side
    assert hfc.ps == 600e3 and lfc.ps == 600e3
    # a 25 mm bore and a 10 mm rod, by hand
    assert hfc.geometry.area_a == pytest.approx(math.pi * 0.0125 ** 2, rel=1e-12)
    assert lfc.geometry.area_b == pytest.approx(math.pi * (0.0125 ** 2 - 0.005 ** 2), rel=1e-12)
    for cyl, stroke in ((hfc, 0.6), (lfc, 0.3)):
        g = cyl.geometry
        assert g.y_b0 - g.y_a0 == pytest.approx(stroke)
        assert g.volume_a(g.y_a0) == pytest.approx(g.dead_volume_a)
        assert g.volume_b(g.y_b0) == pytest.approx(g.dead_volume_b)
    # the thesis multistep (222..422 mm) lies inside the HFC stroke
    assert hfc.geometry.y_a0 < 0.222 and 0.422 < hfc.geometry.y_b0


def test_load_by_path_equals_load_by_name():
    assert load_cylinder(config_path('lfc')) == load_cylinder('lfc')
    assert load_cylinder(str(config_path('hfc'))) == load_cylinder('hfc')


BROKEN = [
    # (cylinder, field path, edit, fragments the message must contain)
    ('hfc', 'valves.a.c_fill', _delete, ['missing field valves.a.c_fill']),
    ('hfc', 'cylinder.dead_volume_a', _set_value(-1e-6),
     ['cylinder.dead_volume_a', '-1e-06', 'm^3', '(0, 0.001]']),
    ('hfc', 'cylinder.dead_volume_b', _set_value(0.0), ['cylinder.dead_volume_b', '(0, 0.001]']),
    ('hfc', 'friction.fs0_p', _set_value(float('nan')), ['friction.fs0_p', 'nan']),
    ('hfc', 'supply.ps', _set_value(float('inf')), ['supply.ps', 'inf']),
    ('hfc', 'supply.ps', _set_value(90000.0), ['supply.ps', '90000', '(101325, 2e+06]']),
    ('hfc', 'supply.ps', _set_unit('kPa'), ['supply.ps', "'kPa'", "expected 'Pa'"]),
    ('hfc', 'valves.b.c_dis', _set_unit('m*s'), ['valves.b.c_dis', "expected 'm s'"]),
    ('hfc', 'cylinder.mass', _set_value(0.0), ['cylinder.mass', '[0.001, 1000]']),
    ('hfc', 'cylinder.mass', _set_value(-2.14), ['cylinder.mass', '-2.14']),
    ('hfc', 'cylinder.mass', _set_value('heavy'), ['cylinder.mass', "'heavy'", 'not a number']),
    ('hfc', 'cylinder.mass', _set_value(True), ['cylinder.mass', 'not a number']),
    ('lfc', 'cylinder.area_b', _set_value(6e-4), ['cylinder.area_b', '0.0006', '0.000490874']),
    ('hfc', 'valves.b.tau_open', _set_value(0.0), ['valves.b.tau_open', '(0, 1]']),
    ('hfc', 'valves.a.tau_close', _set_value(-0.002), ['valves.a.tau_close', '-0.002']),
    ('hfc', 'valves.a.zeta_choked', _set_value(1.0), ['valves.a.zeta_choked', '(0, 1)']),
    ('hfc', 'valves.b.zeta_choked', _set_value(0.0), ['valves.b.zeta_choked', '(0, 1)']),
    ('hfc', 'simulation.substeps', _set_value(0), ['simulation.substeps', '[1, 1000]']),
    ('hfc', 'simulation.substeps', _set_value(1.5), ['simulation.substeps', '1.5']),
    ('hfc', 'simulation.dt', _set_value(0.0), ['simulation.dt', '[1e-05, 0.1]']),
    ('hfc', 'gas.K', _set_value(1.0), ['gas.K', '(1, 2]']),
    ('hfc', 'friction.vs_n', _set_value(0.0), ['friction.vs_n', '(0, 10]']),
    ('lfc', 'friction.cv', _set_value(-44.0), ['friction.cv', '-44']),
    ('hfc', 'sensors.pressure_filter_hz', _set_value(0.0), ['sensors.pressure_filter_hz']),
    ('hfc', 'sensors.encoder_resolution', _set_unit('mm'), ["expected 'm'"]),
    ('hfc', 'extra_section', _add_key, ['unknown key(s) extra_section', 'top level']),
    ('hfc', 'valves.a.c_leak', _add_key, ['unknown key(s) c_leak', 'valves.a']),
    ('lfc', 'friction.alpha_p', _add_key, ['unknown key(s) alpha_p', 'friction']),
    ('hfc', 'gas.T.tolerance', lambda n, k: n.__setitem__(k, 0.1),
     ['unknown key(s) tolerance', 'gas.T']),
    ('hfc', 'gas.T.source', lambda n, k: n.__setitem__(k, ' '), ['gas.T.source']),
    ('hfc', 'gas.T.unit', _delete, ['missing field gas.T.unit']),
    ('hfc', 'cylinder.mass', lambda n, k: n.__setitem__(k, 2.14),
     ['cylinder.mass', 'must be a mapping']),
    ('hfc', 'friction.model', lambda n, k: n.__setitem__(k, 'coulomb'),
     ['friction.model', "'coulomb'", 'hfc, classical']),
    ('hfc', 'sensors.enabled', lambda n, k: n.__setitem__(k, 'yes'),
     ['sensors.enabled', 'true or false']),
    ('hfc', 'name', lambda n, k: n.__setitem__(k, ''), ['name']),
]


@pytest.mark.parametrize('cyl,path,edit,fragments', BROKEN,
                         ids=[f'{c}:{p}:{i}' for i, (c, p, _, _) in enumerate(BROKEN)])
def test_broken_config_is_refused(tmp_path, cyl, path, edit, fragments):
    broken = _broken_copy(tmp_path, cyl, path, edit)
    with pytest.raises(ConfigError) as info:
        load_cylinder(broken)
    message = str(info.value)
    assert str(broken) in message
    for fragment in fragments:
        assert fragment in message, message


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match='cannot read'):
        load_cylinder(tmp_path / 'nope.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('gas: [1, 2\n', encoding='utf-8')
    with pytest.raises(ConfigError, match='invalid YAML') as err:
        load_cylinder(bad)
    # PyYAML's three-line message becomes one line with the file, line and column (libyaml
    # words the problem "did not find expected ...", pure-Python PyYAML "expected ..., but")
    text = str(err.value)
    assert text.startswith(f'{bad}: invalid YAML at line 2, column 1 (') and '\n' not in text
    assert "expected ',' or ']'" in text
    listing = tmp_path / 'list.yaml'
    listing.write_text('- 1\n- 2\n', encoding='utf-8')
    with pytest.raises(ConfigError, match='top level must be a mapping'):
        load_cylinder(listing)
    with pytest.raises(ValueError):    # ConfigError is a ValueError for generic callers
        load_cylinder(listing)


def test_read_quantity_bounds():
    doc = {'g': {'x': {'value': 1.0, 'unit': 's', 'source': 'test'}}}
    assert read_quantity(doc, 'g.x', 's', 0.0, 1.0, 'f.yaml') == 1.0
    with pytest.raises(ConfigError, match=r'f\.yaml: g\.x = 1\.0 s is out of range \[0, 1\)'):
        read_quantity(doc, 'g.x', 's', 0.0, 1.0, 'f.yaml', high_open=True)
    with pytest.raises(ConfigError, match=r'out of range \(1, 2\]'):
        read_quantity(doc, 'g.x', 's', 1.0, 2.0, 'f.yaml', low_open=True)
    assert read_quantity(doc, 'g.x', 's', 1.0, 2.0, 'f.yaml') == 1.0
    with pytest.raises(ConfigError, match='missing field g.y'):
        read_quantity(doc, 'g.y', 's', 0.0, 1.0, 'f.yaml')
    with pytest.raises(ConfigError, match=r'g\.x\.value must be a mapping, got 1\.0'):
        read_quantity(doc, 'g.x.value.z', 's', 0.0, 1.0, 'f.yaml')
