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
Gains files: one controller's gains (tuned or hand-set) that `--gains FILE` applies.

A gains file names its controller, the setting it was made for and the command that made
it; its `gains` are `{value, unit, source}` leaves in SI units. Loading checks every unit
against the controller's and every value with the controller's own loader (the ranges live
there), so a file that loads here builds a controller everywhere. `write_params_file` turns it
into a ROS 2 params file for the controller node.
"""

from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path
from typing import Any, Mapping

import yaml

from pneumatic_servo.control.registry import available_controllers, gain_table
from pneumatic_servo.errors import ConfigError, shown
from pneumatic_servo.model.params import (
    check_keys,
    cylinder_label,
    cylinder_ref,
    CYLINDERS,
    load_cylinder,
    load_yaml,
    read_quantity,
)

_KEYS = ('controller', 'tuned_for', 'command', 'gains')


@dataclass(frozen=True)
class GainsFile:
    """A controller's gains (SI) and the setting (cylinder, hold) they were made for."""

    controller: str
    #: A preset's name or a cylinder file's absolute path.
    cylinder: str
    zoh_ms: int
    gains: dict[str, float]
    command: str = ''


def _unit(controller: str, gain: str) -> str | None:
    if controller == 'dvmpc':
        from pneumatic_servo.control.dvmpc.controller import setting_unit
        return setting_unit(gain)
    from pneumatic_servo.control import smc
    return smc.gain_unit(controller, gain) if gain in smc.gain_names(controller) else None


def _same_cylinder(a: str, b: str) -> bool:
    if a in CYLINDERS or b in CYLINDERS:
        return a == b
    return Path(a).resolve() == Path(b).resolve()


def mismatch(gains: GainsFile, cylinder: str, zoh_ms: int) -> str | None:
    """Return why `gains` were not made for a run on (cylinder, ZOH), or None if they were."""
    if _same_cylinder(gains.cylinder, cylinder) and gains.zoh_ms == zoh_ms:
        return None
    return (f'{gains.controller} gains tuned for {cylinder_label(gains.cylinder)} ZOH '
            f'{gains.zoh_ms} ms, used on {cylinder_label(cylinder)} ZOH {zoh_ms} ms')


def check_gains(controller: str, cylinder: str, zoh_ms: int, gains: Mapping[str, float],
                where: str) -> None:
    """Check `gains` with the controller's own loader; ConfigError prefixed with `where`."""
    try:
        if controller == 'dvmpc':
            from pneumatic_servo.control.dvmpc.controller import load_settings, weights_for
            table = cylinder if cylinder in CYLINDERS else weights_for(load_cylinder(cylinder))
            load_settings(table, zoh_ms, overrides=dict(gains))
        else:
            from pneumatic_servo.control.smc import load_gains
            load_gains(controller, overrides=dict(gains))
    except ConfigError as exc:
        raise ConfigError(f'{where}: {exc}') from None


def load_gains_file(path: str | Path) -> GainsFile:
    """Read and validate a gains file; ConfigError naming the file, the field and the range."""
    file = Path(path)
    doc = load_yaml(file)
    check_keys(doc, '', _KEYS, file)
    controller = doc.get('controller')
    names = available_controllers()
    if controller not in names:
        raise ConfigError(f'{file}: controller = {shown(controller)} is unknown; choose one of '
                          f'{", ".join(names)}')
    tuned = check_keys(doc, 'tuned_for', ('cylinder', 'zoh_ms'), file)
    cylinder = tuned.get('cylinder')
    if not isinstance(cylinder, str) or not cylinder:
        raise ConfigError(f'{file}: tuned_for.cylinder = {shown(cylinder)} must be a preset '
                          f'({", ".join(CYLINDERS)}) or the path of a cylinder file')
    if cylinder not in CYLINDERS:   # a path, relative to the gains file's folder
        path = cylinder_ref(cylinder, file.parent)
        if not os.path.isfile(path):   # False for a name the system refuses
            raise ConfigError(f'{file}: tuned_for.cylinder = {shown(cylinder)} is neither a '
                              f'preset ({", ".join(CYLINDERS)}) nor an existing cylinder file')
        load_cylinder(path)   # ConfigError naming that file, its field, value and range
        cylinder = path
    zoh_ms = tuned.get('zoh_ms')
    if isinstance(zoh_ms, bool) or not isinstance(zoh_ms, int) or not 0 <= zoh_ms <= 1000:
        raise ConfigError(f'{file}: tuned_for.zoh_ms = {shown(zoh_ms)} must be an integer in '
                          f'[0, 1000] ms')
    raw = doc.get('gains')
    if not isinstance(raw, dict) or not raw:
        raise ConfigError(f'{file}: gains = {shown(raw)} must be a non-empty mapping of gain -> '
                          f'{{value, unit, source}}')
    gains = {}
    for gain in raw:
        unit = _unit(controller, gain)
        if unit is None:
            raise ConfigError(f'{file}: gains.{gain} is not a numeric gain of {controller}')
        value = read_quantity(doc, f'gains.{gain}', unit, float('-inf'), float('inf'), file)
        gains[gain] = int(value) if unit == '1' and value.is_integer() else value
    check_gains(controller, cylinder, zoh_ms, gains, str(file))
    return GainsFile(controller, cylinder, zoh_ms, gains, str(doc.get('command', '')))


def typed_gains(controller: str, cylinder: str, zoh_ms: int,
                gains: Mapping[str, float]) -> dict[str, float | int | bool]:
    """
    Return `gains` typed as the controller's own table types them (`registry.gain_table`).

    The table's defaults are what the controller node declares its parameters with, and a
    ROS 2 parameter refuses another type: a count (DVMPC's node_budget) must be 4500, not the
    4500.0 that --gain gives, a flag a bool, and SMC's dimensionless zeta stays a float.
    """
    kinds = {g.name: type(g.default)
             for g in gain_table(controller, load_cylinder(cylinder), zoh_ms)}
    out: dict[str, float | int | bool] = {}
    for name, value in gains.items():
        kind = kinds.get(name)
        out[name] = bool(value) if kind is bool else \
            int(value) if kind is int and float(value).is_integer() else value
    return out


def write_gains_file(path: str | Path, gains: GainsFile, source: str,
                     header: str = '', sources: Mapping[str, str] | None = None) -> None:
    """
    Write `gains` as a gains file after checking them.

    Each leaf's source is `source`, or its entry in `sources` (tune: the gains the command
    fixed with --gain, which were not tuned).
    """
    check_gains(gains.controller, gains.cylinder, gains.zoh_ms, gains.gains, str(path))
    cylinder = gains.cylinder
    if cylinder not in CYLINDERS:   # relative: the file and its cylinder may move together
        cylinder = os.path.relpath(Path(cylinder).resolve(), Path(path).resolve().parent)
    doc: dict[str, Any] = {
        'controller': gains.controller,
        'tuned_for': {'cylinder': cylinder, 'zoh_ms': gains.zoh_ms},
        'command': gains.command,
        'gains': {g: {'value': v, 'unit': _unit(gains.controller, g),
                      'source': (sources or {}).get(g, source)}
                  for g, v in typed_gains(gains.controller, gains.cylinder, gains.zoh_ms,
                                          gains.gains).items()},
    }
    comment = ''.join(f'# {line}\n' for line in header.splitlines())
    Path(path).write_text(comment + yaml.safe_dump(doc, sort_keys=False, width=10_000))


def params_document(gains: GainsFile) -> dict[str, Any]:
    """Return the ROS 2 params document that runs the controller node with these gains."""
    return {
        '/**': {'ros__parameters': {'cylinder': gains.cylinder}},
        'controller': {'ros__parameters': {
            'controller': gains.controller, 'zoh_ms': gains.zoh_ms,
            gains.controller: typed_gains(gains.controller, gains.cylinder, gains.zoh_ms,
                                          gains.gains)}},
    }


def write_params_file(path: str | Path, gains: GainsFile) -> None:
    """Write the params file of `params_document` (for `--params-file` or `params_file:=`)."""
    header = (f'# ROS 2 params file: the controller node runs {gains.controller} with the gains '
              f'of a gains file\n# (made for {cylinder_label(gains.cylinder)}, ZOH '
              f'{gains.zoh_ms} ms).\n')
    Path(path).write_text(header + yaml.safe_dump(params_document(gains), sort_keys=False))
