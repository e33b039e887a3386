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
ROS 2 params files as rcl resolves them, checked against the nodes' specs, and their run.

The launch files read what a params file gives a node where the launch itself needs a value;
the tests check that the shipped params files load into the nodes and the CLI's defaults.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import yaml

from pneumatic_servo.experiment.runner import RunConfig
from pneumatic_servo.graph.node_params import (
    controller_specs,
    daq_specs,
    DEFAULTS,
    mass_or_file,
    metrics_specs,
    parse_trajectory_params,
    plant_specs,
    RUN_FIELDS,
    trajectory_specs,
)
from pneumatic_servo.graph.params import _one_line, ParamError, ParamSpec


def _flatten(prefix: str, mapping: Mapping[str, Any], out: dict[str, Any]) -> None:
    for key, value in mapping.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            _flatten(name + '.', value, out)
        else:
            out[name] = value


def _is_wildcard(pattern: str) -> bool:
    return pattern.strip() in ('/**', '**', '/*', '*')


def _node_matches(pattern: str, node: str) -> bool:
    """Return True if a params-file key (/**, /*, /node, node, /ns/node) names node `node`."""
    return _is_wildcard(pattern) or pattern.strip().lstrip('/').split('/')[-1] == node


def _entries(path: str | Path, node: str) -> list[tuple[bool, dict[str, Any]]]:
    """Return the (is_wildcard, flattened parameters) entries of a params file for `node`."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ParamError(f'{path}: cannot read params file ({_one_line(exc)})') from None
    if not isinstance(doc, dict):
        raise ParamError(f'{path}: a params file is a mapping of node names to ros__parameters')
    out = []
    for key, entry in doc.items():
        if not isinstance(entry, dict) or set(entry) != {'ros__parameters'} or \
                not isinstance(entry['ros__parameters'], dict):
            raise ParamError(f'{path}: entry {key!r} must hold exactly one mapping '
                             "'ros__parameters'")
        if _node_matches(str(key), node):
            flat: dict[str, Any] = {}
            _flatten('', entry['ros__parameters'], flat)
            out.append((_is_wildcard(str(key)), flat))
    return out


def read_params_file(path: str | Path, node: str) -> dict[str, Any]:
    """
    Return the parameters a ROS 2 params file gives node `node` (dotted names).

    As rcl resolves overrides: the wildcard entries (`/**`, `/*`) first, then the entries
    naming the node, each group in file order (later overrides earlier); so a node's own entry
    wins over a wildcard wherever it stands. Raises ParamError naming the file for a malformed
    document.
    """
    out: dict[str, Any] = {}
    entries = _entries(path, node)
    for wildcard in (True, False):
        for is_wildcard, flat in entries:
            if is_wildcard == wildcard:
                out.update(flat)
    return out


#: The node names of the simulated graph and their parameter specs.
SIM_NODES: dict[str, Callable[[], list[ParamSpec]]] = {
    'plant': plant_specs,
    'trajectory': trajectory_specs,
    'controller': controller_specs,
    'metrics': metrics_specs,
}
#: The node names of the rig's graph (the daq node instead of the plant).
RIG_NODES: dict[str, Callable[[], list[ParamSpec]]] = {
    'daq': daq_specs,
    'trajectory': trajectory_specs,
    'controller': controller_specs,
    'metrics': metrics_specs,
}
ALL_NODES = {**SIM_NODES, **RIG_NODES}


def check_params_file(path: str | Path, nodes: Iterable[str] = SIM_NODES) -> dict[str, dict]:
    """
    Read a params file for each node and check every value against the node's specs.

    Returns node -> {name: value}. A name in a node's own entry that the node does not declare
    is an error (a typo would otherwise be ignored by ROS); a wildcard entry (/**) may hold
    names that only some nodes declare, as ROS ignores overrides of undeclared parameters.
    """
    result = {}
    for node in nodes:
        specs = {s.name: s for s in ALL_NODES[node]()}
        values = {}
        entries = _entries(path, node)
        ordered = [e for e in entries if e[0]] + [e for e in entries if not e[0]]
        for wildcard, flat in ordered:
            for name, value in flat.items():
                if name == 'use_sim_time' or (wildcard and name not in specs):
                    continue
                if name not in specs:
                    raise ParamError(f'{path}: node {node} has no parameter {name!r}; it has '
                                     f'{", ".join(sorted(specs))}')
                try:
                    values[name] = specs[name].check(value)
                except ParamError as exc:
                    raise ParamError(f'{path}: node {node}: {exc}') from None
        result[node] = values
    return result


def run_config_from_params(node_values: Mapping[str, Mapping[str, Any]]) -> RunConfig:
    """
    Return the RunConfig a graph with these node parameters simulates (defaults where unset).

    Each run field is owned by one node: the plant's mass, seed, sensors; the controller's
    controller, zoh_ms, model mass, estimator; the trajectory node's trajectory; all agree on
    the cylinder (ParamError if not).
    """
    owners = {
        'plant': ('mass_kg', 'seed', 'sensors'),
        'controller': ('controller', 'zoh_ms', 'model_mass_kg', 'estimator'),
        'trajectory': ('trajectory', 'trajectory_params'),
    }
    changes: dict[str, Any] = {}
    for node, names in owners.items():
        values = node_values.get(node, {})
        for name in names:
            if name in values:
                value = values[name]
                if name == 'trajectory_params':
                    value = parse_trajectory_params(value)
                elif name in ('mass_kg', 'model_mass_kg'):
                    value = mass_or_file(value)
                changes[RUN_FIELDS[name]] = value
    cylinders = {v['cylinder'] for v in node_values.values() if 'cylinder' in v}
    if len(cylinders) > 1:
        raise ParamError(f'the nodes disagree on the cylinder: {", ".join(sorted(cylinders))}')
    if cylinders:
        changes['cylinder'] = cylinders.pop()
    run = replace(DEFAULTS, **changes)
    run.validate()
    return run
