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
The controller node's core: run one controller, swap it for another at a sample boundary.

A change of configuration (another controller, other gains, another hold, estimator or model
mass) is requested at any time, from the parameter callback; it takes effect at the start of the
next sample, as a whole, and the sample is answered by the new controller. Between a request
and the boundary, a later request replaces the earlier one (the last accepted configuration
wins, never a mix).

Bumpless transfer (the swap must not kick the piston):

- Carried over, by letting the new controller observe the last `warmup` samples (and their
  references) before it answers, as if it had run in the background: the velocity and
  acceleration estimates. The 50 Hz Butterworth of the filtered estimator has poles of radius
  0.80 at 1 kHz, so after 100 samples its state is that of a controller that had run all along
  to 1e-9; without this it would start 'at rest' (v = a = 0) and the first sliding variable
  would be wrong by c1*v + c2*a, i.e. a wrong mode at speed.
- Carried over: the valve command. The last command stays applied until the new controller's
  first one, which answers the boundary sample itself, so no sample goes unanswered. The
  warm-up tells the new controller which command answered each sample it observes
  (`Controller.applied`): DVMPC replays its valve states under them and, solving ahead, holds
  the last one for its first hold while it solves the next.
- Restarts: the integral of e (SMCI) starts from the window's integral, not the old
  controller's: the old one belongs to another surface (SMC has none; another e_limit bounds it
  differently), and starting it afresh avoids carrying a wound-up value into new gains.
- Restarts: the SMC7/SMCI7 dwell timer and mode memory (they belong to the old mode table);
  the zero-order hold phase (the new controller computes at the boundary, then every N).
"""

from __future__ import annotations

import bisect
from collections import deque
from dataclasses import dataclass
import itertools
from typing import Callable, Generic, TypeVar

from pneumatic_servo.control.base import Controller
from pneumatic_servo.signals import Reference, Sample, Truth, ValveCommand

C = TypeVar('C')


@dataclass(frozen=True)
class Switch(Generic[C]):
    """A swap that happened: at which sample time, from which config to which controller."""

    t: float
    old: C
    new: C
    warmup_samples: int
    #: The name of the controller that took over (answers the sample at t on).
    controller: str
    #: The number `ControllerCore.request` returned for the configuration that took over.
    request: int = 0


class ControllerCore(Generic[C]):
    """
    One active controller, a pending configuration, and the history for warm-up.

    `build(config)` makes a fresh controller (e.g. `make_controller(...)` wrapped in its hold)
    and `warmup(config)` says how many past samples it observes before taking over.
    """

    def __init__(self, config: C, build: Callable[[C], Controller],
                 warmup: Callable[[C], int], history: int = 10_000):
        self._build = build
        self._warmup = warmup
        self.config = config
        self.controller = build(config)
        self.controller.reset()
        #: The pending request, at most one: a list, since its pop (the loop) and slice
        #: assignment (a request) are each atomic, so a request made while the loop takes
        #: the previous one is never lost.
        self._pending: list[tuple[C, Controller, int]] = []
        self._numbers = itertools.count(1)
        #: The last samples, references, truths and commands, for a warm-up: flat tuples of
        #: floats (a truth is None outside simulation), which the garbage collector stops
        #: tracking, not Sample and Reference objects; 10 000 of those made every full
        #: collection of a real-time process 1.6 ms longer here.
        self._history: deque[tuple] = deque(maxlen=history)
        self.switches: list[Switch[C]] = []
        self._first_name = self.controller.name

    @property
    def pending(self) -> C | None:
        """Return the configuration waiting for the next sample boundary, if any."""
        pending = self._pending[:]
        return pending[0][0] if pending else None

    def request(self, config: C) -> int:
        """
        Take effect at the next sample: build now (so errors surface here), swap then.

        Returns the request's number, which its `Switch` carries (`switch_for`): a swap of an
        earlier request that ends while this one is made is not this one's.
        """
        controller = self._build(config)
        number = next(self._numbers)
        self._pending[:] = [(config, controller, number)]
        return number

    def switch_for(self, number: int, since: int = 0) -> Switch[C] | None:
        """Return the swap of request `number` (from `switches[since]` on), None if not yet."""
        for sw in self.switches[since:]:
            if sw.request == number:
                return sw
        return None

    def step(self, sample: Sample, ref: Reference, truth: Truth | None = None) -> ValveCommand:
        """Answer one sample; a pending configuration takes over first, warmed up."""
        if self._pending:
            self._swap(sample.t)
        controller = self.controller
        if truth is not None and controller.needs_truth:
            controller.observe_truth(truth)
        u = controller.step(sample, ref)
        self._history.append((sample.t, sample.y, sample.pa, sample.pb, sample.ps,
                              ref.t, ref.y, ref.v, ref.a, u, truth))
        return u

    def internals(self) -> dict[str, float]:
        """Return the active controller's internals of its last step."""
        return self.controller.internals()

    def controller_at(self, t: float) -> str:
        """
        Return the name of the controller that answered the sample at time `t`.

        For a recorder that lags the loop (the hosted recording thread): the active controller
        may already be the next one when an earlier period is published. Sample times never
        decrease over a core's life (one clock per process), so the swap times are ordered.
        """
        k = bisect.bisect_right(self.switches, t, key=lambda sw: sw.t)
        return self.switches[k - 1].controller if k else self._first_name

    def reset(self) -> None:
        """Start a new run: the active controller forgets everything, the history too."""
        self.controller.reset()
        self._history.clear()

    def _swap(self, t: float) -> None:
        config, controller, number = self._pending.pop()   # only this thread pops
        controller.reset()
        n = min(self._warmup(config), len(self._history))
        past = list(self._history)[len(self._history) - n:]
        for *values, u, truth in past:
            if controller.needs_truth:
                if truth is None:
                    continue
                controller.observe_truth(truth)
            controller.applied(u)
            controller.observe(Sample(*values[:5]), Reference(*values[5:]))
        if self._history:        # the command still applied, warm-up or not
            *_, last, _ = self._history[-1]
            controller.applied(last)
        self.switches.append(Switch(t, self.config, config, n, controller.name, number))
        self.config = config
        self.controller = controller
