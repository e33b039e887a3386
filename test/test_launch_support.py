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

"""The launch files' ROS-free helpers: argument parsing, override files, recorded topics."""

import os
from pathlib import Path
import subprocess
import sys

import pytest
import yaml

from pneumatic_servo.graph.launch_support import (
    bag_topics,
    given,
    override_file,
    param_value,
    parse_bool,
    processes,
    record_command,
)


def test_parse_bool_takes_only_true_or_false():
    assert parse_bool(' True ') is True and parse_bool('false') is False
    with pytest.raises(ValueError, match="got 'yes'"):
        parse_bool('yes')


def test_override_file_names_the_node_so_it_beats_the_wildcard_entry(tmp_path):
    path = override_file({'controller': {'controller': 'smc7', 'zoh_ms': 5}, 'metrics': {}})
    with open(path) as f:
        assert yaml.safe_load(f) == {
            '/controller': {'ros__parameters': {'controller': 'smc7', 'zoh_ms': 5}}}


def test_the_launch_files_are_removed_when_the_launch_process_exits(tmp_path):
    # the launch process writes them for its nodes; every launch left two behind in /tmp
    code = ('import os, sys; from pneumatic_servo.graph.launch_support import override_file, '
            'record_command; cmd = record_command("bag", True); '
            'paths = [override_file({"metrics": {"seed": 1}}), '
            'cmd[cmd.index("--qos-profile-overrides-path") + 1]]; '
            'print(*paths) if all(map(os.path.isfile, paths)) else sys.exit(3)')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, cwd=Path(__file__).parents[1],
                         env={**os.environ, 'TMPDIR': str(tmp_path)}).stdout.split()
    assert len(out) == 2 and all(Path(p).parent == tmp_path for p in out)
    assert list(tmp_path.iterdir()) == []


def test_only_the_arguments_given_override_the_params_file(tmp_path):
    args = given({'controller': 'smc7', 'zoh_ms': '', 'lockstep': ' false '},
                 {'controller': str, 'zoh_ms': int, 'lockstep': parse_bool, 'seed': int})
    assert args == {'controller': 'smc7', 'lockstep': False}
    with pytest.raises(ValueError, match="zoh_ms:='five'"):
        given({'zoh_ms': 'five'}, {'zoh_ms': int})
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters: {cylinder: lfc}\n'
                      'plant:\n  ros__parameters: {lockstep: false}\n')
    assert param_value(params, 'plant', 'lockstep', True) is False
    assert param_value(params, 'plant', 'cylinder', 'hfc') == 'lfc'
    assert param_value(params, 'plant', 'seed', 0) == 0


def test_a_rig_bag_records_no_simulation_only_topic():
    sim, rig = bag_topics(simulated=True), bag_topics(simulated=False)
    assert set(sim) - set(rig) == {'/pneumatic_servo/truth', '/clock'}
    assert '/diagnostics' in rig and '/pneumatic_servo/sample' in rig
    assert '/pneumatic_servo/trajectory' in rig


def test_the_recorder_keeps_a_second_of_every_1_khz_topic():
    cmd = record_command('/tmp/b', simulated=True)
    with open(cmd[cmd.index('--qos-profile-overrides-path') + 1]) as f:
        qos = yaml.safe_load(f)
    assert set(qos) == {'/pneumatic_servo/sample', '/pneumatic_servo/valve_command',
                        '/pneumatic_servo/reference', '/pneumatic_servo/controller_state',
                        '/pneumatic_servo/truth'}
    assert {q['depth'] for q in qos.values()} == {1000}
    assert cmd[-len(bag_topics(True)):] == bag_topics(True)


def test_a_launch_starts_one_host_process_or_one_process_per_node():
    assert processes('daq', distributed=False) == [('realtime', ['daq'], None)]
    assert [name for _, _, name in processes('plant', distributed=True)] == \
        ['plant', 'trajectory', 'controller', 'metrics']
