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

"""The shipped PlotJuggler and Foxglove layouts: only values the interface has, every topic."""

import json
from pathlib import Path
import re
import xml.etree.ElementTree as ET

import pytest

from pneumatic_servo.control.registry import available_controllers, make_controller
from pneumatic_servo.model.params import load_cylinder
from pneumatic_servo.wire import interface as itf
from pneumatic_servo.wire import views

VIEWS = Path(__file__).resolve().parents[1] / 'config' / 'views'
REGENERATE = 'regenerate them: python -m pneumatic_servo.wire.views config/views'

#: Each data topic's layout as the interface defines it: (joint, interfaces) in message order.
LAYOUTS = {
    '/' + itf.TOPIC_SAMPLE: itf.SAMPLE_LAYOUT,
    '/' + itf.TOPIC_REFERENCE: itf.REFERENCE_LAYOUT,
    '/' + itf.TOPIC_VALVE_COMMAND: itf.COMMAND_LAYOUT,
    '/' + itf.TOPIC_TRUTH: itf.TRUTH_LAYOUT,
}
ALL_TOPICS = {t.name if t.name.startswith('/') else '/' + t.name for t in itf.TOPICS}


def _resolve(topic: str, joint_index: int, value_index: int) -> str:
    """Name the value a layout path points at; fail if the interface has none there."""
    if topic == '/' + itf.TOPIC_CONTROLLER_STATE:
        cylinder = load_cylinder('hfc')
        for name in available_controllers():
            names = make_controller(name, cylinder).internal_names
            assert joint_index == 0 and value_index < len(names), (name, value_index)
        return f'internal {value_index}'
    layout = LAYOUTS[topic]
    joint, interfaces = layout[joint_index]
    return f'{joint}/{interfaces[value_index]}'


@pytest.mark.parametrize('name,make', [(views.PLOTJUGGLER_FILE, views.plotjuggler_xml),
                                       (views.FOXGLOVE_FILE, views.foxglove_json)])
def test_the_shipped_layouts_are_the_generated_ones(name, make):
    assert (VIEWS / name).read_text(encoding='utf-8') == make(), REGENERATE


def test_every_plotjuggler_curve_is_a_value_of_the_interface():
    root = ET.parse(VIEWS / views.PLOTJUGGLER_FILE).getroot()
    curves = [c.get('name') for c in root.iter('curve')]
    pattern = re.compile(r'^(/.+)/interface_values\[(\d+)\]/values\[(\d+)\]$')
    resolved = set()
    for curve in curves:
        m = pattern.match(curve)
        assert m, curve
        resolved.add(_resolve(m[1], int(m[2]), int(m[3])))
    # position, the three pressures, the valve commands and states, the controller's internals
    assert {'piston/position', 'chamber_a/pressure', 'chamber_b/pressure', 'supply/pressure',
            'v1/command', 'v4/command', 'v1/state', 'internal 0'} <= resolved
    for plugin in root.iter('plugin'):
        assert {t.get('name') for t in plugin.iter('topic')} == ALL_TOPICS, plugin.get('ID')


def test_every_foxglove_path_is_a_value_of_the_interface_and_every_topic_is_shown():
    layout = json.loads((VIEWS / views.FOXGLOVE_FILE).read_text(encoding='utf-8'))
    pattern = re.compile(r'^(/[^.]+)\.interface_values\[(\d+)\]\.values\[(\d+)\]$')
    shown = set()
    labels = {}
    for pid, config in layout['configById'].items():
        for path in config.get('paths', ()):
            m = pattern.match(path['value'])
            assert m, path['value']
            labels[_resolve(m[1], int(m[2]), int(m[3]))] = path['label']
            shown.add(m[1])
        shown.add(config.get('topicPath') or config.get('topicToRender') or '')

    def panel_ids(node):
        return [node] if isinstance(node, str) else panel_ids(node['first']) + panel_ids(
            node['second'])

    assert sorted(panel_ids(layout['layout'])) == sorted(layout['configById'])
    assert ALL_TOPICS <= shown
    assert labels['piston/position'] == 'true y (simulation)'  # the last series of that value
    assert labels['chamber_b/pressure'] == 'Pb'


def test_a_renamed_field_breaks_the_views(monkeypatch):
    monkeypatch.setattr(itf, 'SAMPLE_LAYOUT', (('rod', ('position',)),) + itf.SAMPLE_LAYOUT[1:])
    with pytest.raises(KeyError, match='piston/position'):
        views.panels()
