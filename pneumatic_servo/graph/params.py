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
A node's ROS parameters as plain data: specs, their checks, and changes as a whole.

The node shells turn `ParamSpec`s into rclpy declarations (description, unit, range,
read-only) and call `ParamSet.propose` from their on-set-parameters callback, so a set of
parameters given together applies together or not at all. Units: SI unless the name says
otherwise (`zoh_ms`, `*_kg`, `*_ms`), the thesis's edge units, as on the CLI.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Callable, Generic, Mapping, Sequence, TypeVar


from pneumatic_servo.errors import ConfigError

T = TypeVar('T')


class ParamError(ValueError):
    """A rejected parameter value; the message names the parameter, the value and the rule."""


@dataclass(frozen=True)
class ParamSpec:
    """
    One ROS parameter: name, default (its type fixes the ROS type), unit, range, meaning.

    `low`/`high` are inclusive bounds (numbers), `choices` the allowed strings; `read_only`
    parameters are set at start (launch, params file) and refused at runtime.
    """

    name: str
    default: bool | int | float | str
    description: str
    unit: str = ''
    read_only: bool = False
    choices: tuple[str, ...] = ()
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    range_note: str = ''

    @property
    def kind(self) -> type:
        """Return the Python type of the value: bool, int, float or str."""
        return type(self.default)

    def range_text(self) -> str:
        """Return the allowed values as text, e.g. '[0, 1000] ms' or 'one of smc3, smc7'."""
        if self.choices:
            return 'one of ' + ', '.join(c or "''" for c in self.choices)
        if self.range_note:
            return self.range_note
        if self.kind is bool:
            return 'true or false'
        if self.kind is str:
            return 'a string'
        unit = f' {self.unit}' if self.unit else ''
        low = '-inf' if self.low is None else f'{self.low:g}'
        high = 'inf' if self.high is None else f'{self.high:g}'
        left, right = '(' if self.low_open else '[', ')' if self.high_open else ']'
        return f'{left}{low}, {high}{right}{unit}'

    def check(self, value: Any) -> Any:
        """Return value as this parameter's type; ParamError naming name, value and range."""
        kind = self.kind
        if kind is bool:
            if not isinstance(value, bool):
                raise ParamError(f'{self.name} = {value!r} must be true or false')
            return value
        if kind is str:
            if not isinstance(value, str):
                raise ParamError(f'{self.name} = {value!r} must be a string')
            if self.choices and value not in self.choices:
                raise ParamError(f'{self.name} = {value!r} is not allowed: '
                                 f'{self.range_text()}')
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParamError(f'{self.name} = {value!r} must be a number ({self.range_text()})')
        if kind is int:
            if isinstance(value, float) and not value.is_integer():
                raise ParamError(f'{self.name} = {value!r} must be an integer')
            value = int(value)
        else:
            value = float(value)
            if not math.isfinite(value):
                raise ParamError(f'{self.name} = {value!r} must be finite')
        if (self.low is not None and (value < self.low or self.low_open and value == self.low)) \
                or (self.high is not None and (value > self.high
                                               or self.high_open and value == self.high)):
            raise ParamError(f'{self.name} = {value!r} is out of range {self.range_text()}')
        return value

    def descriptor_text(self) -> str:
        """Return the description shown by `ros2 param describe`: meaning, unit and range."""
        unit = f' [{self.unit}]' if self.unit else ''
        ro = ' Read-only: set at start.' if self.read_only else ''
        return f'{self.description}{unit}. Allowed: {self.range_text()}.{ro}'


@dataclass(frozen=True)
class Proposal(Generic[T]):
    """The outcome of proposing parameter changes: all apply together, or none."""

    ok: bool
    reason: str
    values: dict[str, Any]
    config: T | None


class ParamSet(Generic[T]):
    """
    The accepted values of a node's parameters and the rule that turns them into a config.

    `propose(changes)` checks every changed value against its spec, then builds the whole
    candidate configuration with `build(values)`, which raises ValueError/ConfigError for
    combinations that the core refuses. Only if all of that succeeds is the proposal ok;
    `commit` then makes it current. Nothing changes on a refusal.
    """

    def __init__(self, specs: Sequence[ParamSpec], build: Callable[[dict[str, Any]], T],
                 values: Mapping[str, Any] | None = None):
        self.specs = {s.name: s for s in specs}
        if len(self.specs) != len(specs):
            raise ValueError('duplicate parameter names in specs')
        self._build = build
        start = {s.name: s.default for s in specs}
        if values:
            unknown = sorted(set(values) - set(start))
            if unknown:
                raise ParamError(f'unknown parameter(s) {", ".join(unknown)}; known: '
                                 f'{", ".join(sorted(start))}')
            start.update({k: self.specs[k].check(v) for k, v in values.items()})
        self.values = start
        self.config: T = build(dict(start))

    def propose(self, changes: Mapping[str, Any], *, at_start: bool = False) -> Proposal[T]:
        """Check a set of changes as one; read-only parameters refuse unless at_start."""
        candidate = dict(self.values)
        try:
            for name, value in changes.items():
                spec = self.specs.get(name)
                if spec is None:
                    raise ParamError(f'{name} is not a parameter of this node')
                if spec.read_only and not at_start and value != self.values[name]:
                    raise ParamError(f'{name} is read-only at runtime (set it at start in the '
                                     f'launch file or params file); it stays '
                                     f'{self.values[name]!r}')
                candidate[name] = spec.check(value)
            config = self._build(dict(candidate))
        except (ValueError, ConfigError) as exc:
            return Proposal(False, _one_line(exc), dict(self.values), None)
        return Proposal(True, '', candidate, config)

    def commit(self, proposal: Proposal[T]) -> T:
        """Make an accepted proposal current and return its configuration."""
        if not proposal.ok or proposal.config is None:
            raise ValueError(f'cannot commit a refused proposal: {proposal.reason}')
        self.values = dict(proposal.values)
        self.config = proposal.config
        return proposal.config


def _one_line(exc: BaseException) -> str:
    return ' '.join(str(exc).split())
