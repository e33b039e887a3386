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
The interface every controller implements, so the runner, nodes and bags treat them alike.

One call of `step` answers one measured sample with one valve command. A controller that is
not asked for a command at some sample (a zero-order hold in between its recomputations) is
shown that sample through `observe`, so that its estimators and integrators keep running at
the sampling rate.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Optional

from pneumatic_servo.signals import Reference, Sample, Truth, ValveCommand


@dataclass(frozen=True)
class Gain:
    """
    One setting a controller's loader accepts: its name, default, SI unit and range.

    The controller's own table (`gain_table` of its module) is the one home of these facts;
    the nodes' `<controller>.<gain>` parameters and the tuner derive from it. `low`/`high`
    are the loader's bounds (open where `low_open`/`high_open`), None where unbounded;
    `choices` the allowed strings of a string setting.
    """

    name: str
    default: bool | int | float | str
    unit: str = ''
    low: Optional[float] = None
    high: Optional[float] = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] = ()


class Controller(abc.ABC):
    """
    A discrete-time position controller: measured sample + reference -> valve command.

    `name` is the registry name, e.g. 'smc7', and the joint name of the `controller_state`
    topic. `internal_names` are the keys of `internals()` in their fixed order, known before the
    first step so that a bag or topic schema can be made from them. `needs_truth` is True if the
    controller needs the simulated plant's `Truth` through `observe_truth` before every
    `step`/`observe` (only the 'ideal' estimator).
    """

    __slots__ = ('name', 'internal_names', 'needs_truth')

    def __init__(self, name: str, internal_names: tuple[str, ...], needs_truth: bool = False):
        self.name = name
        self.internal_names = internal_names
        self.needs_truth = needs_truth

    @abc.abstractmethod
    def reset(self) -> None:
        """Forget all history (filters, integrals, dwell timers) before a new run."""

    @abc.abstractmethod
    def step(self, sample: Sample, ref: Reference) -> ValveCommand:
        """Return the valve command answering `sample` (taken at sample.t) for reference `ref`."""

    @abc.abstractmethod
    def internals(self) -> dict[str, float]:
        """Return the signals of the last step as floats, keyed by `internal_names` in order."""

    def observe(self, sample: Sample, ref: Reference) -> None:
        """
        Track a sample that will not be answered (it falls inside a zero-order hold).

        The default does nothing; controllers with estimators or integrators update them here.
        """

    def applied(self, command: ValveCommand) -> None:
        """
        Be told the command that answered the next observed sample, chosen by another controller.

        A swap's warm-up (`loop.switching`) calls it before each `observe`, so the last call
        names the command still applied when this controller takes over. The default ignores
        it; DVMPC replays its valve states under it and, solving ahead, holds it first.
        """

    def observe_truth(self, truth: Truth) -> None:
        """
        Receive the simulated plant's true state for the coming sample (simulation only).

        Only controllers with `needs_truth` use it; the default ignores it.
        """
