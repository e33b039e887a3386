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
Every command the README and docs/ show still parses against what it names.

`pneumatic-servo ...` lines go through the CLI's own parser; `ros2 run` names an executable
of setup.py; `ros2 launch` a launch file and arguments it declares; `ros2 param set` a node's
declared parameter; `ros2 lifecycle set` a managed node and a transition of the ROS 2
lifecycle; `python benchmarks/...` a benchmark and flags it defines. Commands are taken from
fenced shell blocks (continuation lines joined) and from inline code spans.
"""

import argparse
from pathlib import Path
import re
import shlex

import pytest

from pneumatic_servo.experiment.cli import parser
from pneumatic_servo.graph import node_params
from pneumatic_servo.graph.lifecycle import TRANSITIONS

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / 'README.md', *sorted((ROOT / 'docs').glob('*.md'))]
PREFIXES = ('pneumatic-servo ', 'ros2 run pneumatic_servo ', 'ros2 launch pneumatic_servo ',
            'ros2 param set ', 'ros2 lifecycle ', 'python benchmarks/')
NODE_SPECS = {'/controller': node_params.controller_specs, '/plant': node_params.plant_specs,
              '/trajectory': node_params.trajectory_specs, '/daq': node_params.daq_specs,
              '/metrics': node_params.metrics_specs}
#: The managed (lifecycle) nodes.
MANAGED = ('/daq', '/plant')


def _commands(text: str) -> list[str]:
    """Return the shown command lines: fenced shell blocks, then inline code spans."""
    found = []
    for block in re.findall(r'```(?:bash|sh|console)\n(.*?)```', text, re.S):
        for line in block.replace('\\\n', ' ').splitlines():
            found += re.split(r'\s(?:&&|\|\||;|\|)\s', line.strip().removeprefix('$ '))
    for span in re.findall(r'`([^`]+)`', re.sub(r'```.*?```', '', text, flags=re.S)):
        found.append(' '.join(span.split()))  # a span may wrap onto the next line
    words = []
    for command in found:
        command = command.strip()
        while re.match(r'^[A-Z_]+=\S*\s', command):  # an environment assignment before it
            command = command.split(None, 1)[1]
        if command.startswith(PREFIXES):
            words.append(command)
    return words


CASES = [(page.relative_to(ROOT).as_posix(), command)
         for page in PAGES for command in _commands(page.read_text(encoding='utf-8'))]


def test_the_pages_show_commands():
    assert sum(c.startswith('pneumatic-servo ') for _, c in CASES) >= 10


def _subcommands() -> set[str]:
    sub, = (a for a in parser()._actions if isinstance(a, argparse._SubParsersAction))
    return set(sub.choices)


def _console_scripts() -> set[str]:
    text = (ROOT / 'setup.py').read_text(encoding='utf-8')
    return set(re.findall(r"'([\w-]+) = pneumatic_servo\.", text))


@pytest.mark.parametrize('page,command', CASES)
def test_a_shown_command_parses(page, command):
    words = shlex.split(command, comments=True)
    if words[0] == 'pneumatic-servo':
        if len(words) == 2:  # the prose names a subcommand
            assert words[1] in _subcommands(), f'{page}: no subcommand {words[1]}'
            return
        parser().parse_args(words[1:])  # raises UsageError naming what no longer parses
    elif words[:2] == ['ros2', 'run']:
        assert words[3] in _console_scripts(), f'{page}: no executable {words[3]}'
    elif words[:2] == ['ros2', 'launch']:
        source = (ROOT / 'launch' / words[3]).read_text(encoding='utf-8')
        for arg in words[4:]:
            name = arg.split(':=', 1)[0]
            assert ':=' in arg and f"'{name}'" in source, f'{page}: {words[3]} has no {name}'
    elif words[:2] == ['ros2', 'lifecycle']:
        assert words[2] in ('set', 'get', 'list', 'nodes'), f'{page}: ros2 lifecycle {words[2]}?'
        if len(words) > 3:   # not only the prose naming the command
            assert words[3] in MANAGED, f'{page}: {words[3]} is not a managed node'
        if words[2] == 'set' and len(words) > 3:
            assert words[4] in TRANSITIONS, f'{page}: no lifecycle transition {words[4]}'
    elif words[:3] == ['ros2', 'param', 'set']:
        names = {spec.name for spec in NODE_SPECS[words[3]]()}
        assert words[4] in names, f'{page}: {words[3]} declares no parameter {words[4]}'
    else:
        script = ROOT / words[1]
        source = script.read_text(encoding='utf-8')
        for flag in (w.split('=', 1)[0] for w in words[2:] if w.startswith('--')):
            assert f"'{flag}'" in source, f'{page}: {words[1]} has no {flag}'
