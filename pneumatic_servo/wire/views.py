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
Live and bag views: a PlotJuggler layout and a Foxglove layout made from the interface.

The panels name their series by topic, joint and interface (`Series`); each tool's path is the
index of that joint and interface in the topic's layout of `wire.interface`, so the files in
`config/views/` follow the interface and a test regenerates them and compares. Both tools read
the live topics and the bags (mcap in either; sqlite3 in PlotJuggler) alike. The message stamp
(the sample's time) is each point's time, so late delivery does not bend a curve.

Regenerate the shipped files with `python -m pneumatic_servo.wire.views config/views`.
"""

from __future__ import annotations

from dataclasses import dataclass
import json
from pathlib import Path
import sys
from typing import Sequence
from xml.sax.saxutils import quoteattr

from pneumatic_servo.wire import interface as itf

#: How many of the controller's internals the controller panel plots: every controller has at
#: least these (its `internal_names`, in order; the joint is the controller's name).
CONTROLLER_INTERNALS = 4

PLOTJUGGLER_FILE = 'pneumatic_servo.plotjuggler.xml'
FOXGLOVE_FILE = 'pneumatic_servo.foxglove.json'

_COLORS = ('#1f77b4', '#d62728', '#2ca02c', '#ff7f0e', '#9467bd', '#8c564b', '#e377c2',
           '#7f7f7f')


@dataclass(frozen=True)
class Series:
    """One plotted value: the topic, the joint and interface inside it, and where it sits."""

    topic: str
    joint: str
    interface: str
    joint_index: int
    value_index: int
    label: str

    @property
    def bag_topic(self) -> str:
        """Return the fully qualified topic name a root-namespace graph publishes and records."""
        return '/' + self.topic


@dataclass(frozen=True)
class Panel:
    """One plot: a title, a unit for the axis and its series."""

    title: str
    unit: str
    series: tuple[Series, ...]


def _series(topic: str, layout: Sequence[tuple[str, Sequence[str]]], joint: str,
            interface: str, label: str) -> Series:
    """Locate (joint, interface) in `layout`; KeyError if the layout has no such value."""
    for j, (name, interfaces) in enumerate(layout):
        if name == joint and interface in interfaces:
            return Series(topic, joint, interface, j, tuple(interfaces).index(interface), label)
    raise KeyError(f'{topic} has no {joint}/{interface}')


def panels() -> tuple[Panel, ...]:
    """Return the views' panels, every series resolved against the interface's layouts."""
    s = (itf.TOPIC_SAMPLE, itf.SAMPLE_LAYOUT)
    r = (itf.TOPIC_REFERENCE, itf.REFERENCE_LAYOUT)
    c = (itf.TOPIC_VALVE_COMMAND, itf.COMMAND_LAYOUT)
    tr = (itf.TOPIC_TRUTH, itf.TRUTH_LAYOUT)
    internals = tuple(
        Series(itf.TOPIC_CONTROLLER_STATE, '<controller>', f'internal {i}', 0, i,
               f'controller internal {i}') for i in range(CONTROLLER_INTERNALS))
    return (
        Panel('Position: measured, reference, true', 'm', (
            _series(*s, 'piston', 'position', 'measured y'),
            _series(*r, 'piston', 'position', 'reference y'),
            _series(*tr, 'piston', 'position', 'true y (simulation)'))),
        Panel('Pressures (absolute)', 'Pa', (
            _series(*s, 'chamber_a', 'pressure', 'Pa'),
            _series(*s, 'chamber_b', 'pressure', 'Pb'),
            _series(*s, 'supply', 'pressure', 'Ps'))),
        Panel('Valve commands and true spool states', '0..1',
              tuple(_series(*c, v, 'command', f'{v} command') for v in itf.VALVES)
              + tuple(_series(*tr, v, 'state', f'{v} state (simulation)') for v in itf.VALVES)),
        Panel('Velocity: reference, true', 'm/s', (
            _series(*r, 'piston', 'velocity', 'reference v'),
            _series(*tr, 'piston', 'velocity', 'true v (simulation)'))),
        Panel('Controller internals (names: the controller_state message)', 'SI', internals),
    )


def plotjuggler_name(series: Series) -> str:
    """Return the name PlotJuggler gives a series: the topic, each field, arrays as `[i]`."""
    return (f'{series.bag_topic}/interface_values[{series.joint_index}]'
            f'/values[{series.value_index}]')


def foxglove_path(series: Series) -> str:
    """Return the message path Foxglove gives a series."""
    return (f'{series.bag_topic}.interface_values[{series.joint_index}]'
            f'.values[{series.value_index}]')


def topics() -> tuple[str, ...]:
    """Return every topic of the interface, fully qualified: the views subscribe to all."""
    return tuple(t.name if t.name.startswith('/') else '/' + t.name for t in itf.TOPICS)


#: Topics shown as messages rather than curves (key/value reports), with Foxglove's panel.
_MESSAGE_PANELS = ((itf.TOPIC_METRICS, 'RawMessages'), (itf.TOPIC_TRAJECTORY, 'RawMessages'),
                   (itf.TOPIC_DIAGNOSTICS, 'DiagnosticSummary'), (itf.TOPIC_CLOCK, 'RawMessages'))


def plotjuggler_xml() -> str:
    """Return the PlotJuggler layout: one tab, the panels stacked, the ROS 2 topics selected."""
    shares = ';'.join(f'{1 / len(panels()):.6f}' for _ in panels())
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', '<root>',
             ' <tabbed_widget name="Main Window" parent="main_window">',
             '  <Tab tab_name="pneumatic_servo" containers="1">', '   <Container>',
             f'    <DockSplitter orientation="-" count="{len(panels())}" sizes="{shares}">']
    for panel in panels():
        lines += [f'     <DockArea name={quoteattr(panel.title + " [" + panel.unit + "]")}>',
                  '      <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">',
                  '       <range left="0" right="1" bottom="0" top="1"/>', '       <limitY/>']
        lines += [f'       <curve name={quoteattr(plotjuggler_name(series))} '
                  f'color="{_COLORS[k % len(_COLORS)]}"/>'
                  for k, series in enumerate(panel.series)]
        lines += ['      </plot>', '     </DockArea>']
    lines += ['    </DockSplitter>', '   </Container>', '  </Tab>',
              '  <currentTabIndex index="0"/>', ' </tabbed_widget>',
              ' <use_relative_time_offset enabled="1"/>', ' <Plugins>',
              '  <plugin ID="ROS2 Topic Subscriber">', '   <use_header_stamp value="true"/>',
              '   <selected_topics>']
    lines += [f'    <topic name={quoteattr(t)}/>' for t in topics()]
    lines += ['   </selected_topics>', '  </plugin>',
              '  <plugin ID="DataLoad ROS2 bags">', '   <use_header_stamp value="true"/>',
              '   <selected_topics>']
    lines += [f'    <topic name={quoteattr(t)}/>' for t in topics()]
    lines += ['   </selected_topics>', '  </plugin>', ' </Plugins>', '</root>', '']
    return '\n'.join(lines)


def foxglove_json() -> str:
    """Return the Foxglove layout: a Plot per panel, then the reports as messages, in a column."""
    ids = [f'Plot!ps{i}' for i in range(len(panels()))]
    config: dict[str, dict] = {
        pid: {
            'title': f'{panel.title} [{panel.unit}]',
            'paths': [{'value': foxglove_path(series), 'label': series.label, 'enabled': True,
                       'timestampMethod': 'headerStamp',
                       'color': _COLORS[k % len(_COLORS)]}
                      for k, series in enumerate(panel.series)],
            'showLegend': True, 'legendDisplay': 'floating', 'showXAxisLabels': True,
            'showYAxisLabels': True, 'isSynced': True, 'xAxisVal': 'timestamp',
        } for pid, panel in zip(ids, panels(), strict=True)}
    for k, (topic, kind) in enumerate(_MESSAGE_PANELS):
        name = topic if topic.startswith('/') else '/' + topic
        pid = f'{kind}!msg{k}'
        ids.append(pid)
        config[pid] = ({'topicToRender': name, 'pinnedIds': [], 'sortByLevel': True}
                       if kind == 'DiagnosticSummary' else
                       {'topicPath': name, 'diffEnabled': False, 'expansion': 'all'})

    def column(rest: list[str]) -> str | dict:
        if len(rest) == 1:
            return rest[0]
        return {'first': rest[0], 'second': column(rest[1:]), 'direction': 'column',
                'splitPercentage': 100 / len(rest)}

    layout = {'configById': config, 'globalVariables': {}, 'userNodes': {},
              'playbackConfig': {'speed': 1}, 'layout': column(ids)}
    return json.dumps(layout, indent=2) + '\n'


def write(folder: Path) -> tuple[Path, Path]:
    """Write both layouts into `folder` (made if missing); return their paths."""
    folder.mkdir(parents=True, exist_ok=True)
    pj, fg = folder / PLOTJUGGLER_FILE, folder / FOXGLOVE_FILE
    pj.write_text(plotjuggler_xml(), encoding='utf-8')
    fg.write_text(foxglove_json(), encoding='utf-8')
    return pj, fg


if __name__ == '__main__':
    if len(sys.argv) != 2:
        sys.exit('usage: python -m pneumatic_servo.wire.views <folder>')
    for path in write(Path(sys.argv[1])):
        print(path)
