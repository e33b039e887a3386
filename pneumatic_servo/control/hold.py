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
Zero-order hold of a controller's valve command (thesis 5.2.4).

The valves take about 4 ms to open and 2 ms to close; holding each command for N samples keeps
the switching rate (and the valves' wear) down. The wrapped controller computes a command at
the first sample and then at every N-th; in between it is shown each sample through
`observe` (so its estimators and integrals keep the 1 kHz rate) and the last command is held.
"""

from __future__ import annotations

from pneumatic_servo.control.base import Controller
from pneumatic_servo.signals import ALL_CLOSED, Reference, Sample, Truth, ValveCommand


class ZeroOrderHold(Controller):
    """
    Recompute `inner` every `hold_steps` samples and hold its command in between.

    hold_steps 0 or 1 means no hold. The name is the inner controller's; the internals are the
    inner's plus 'held' (1.0 on a held sample, 0.0 on a computed one): on a held sample the
    decision signals (s, mode) are those of the last computation, while the signals the inner
    tracks at every sample (e, estimates, integral) are current.
    """

    __slots__ = ('inner', 'hold_steps', '_count', '_cmd', '_held')

    def __init__(self, inner: Controller, hold_steps: int):
        if isinstance(hold_steps, bool) or not isinstance(hold_steps, int) or hold_steps < 0:
            raise ValueError(f'hold_steps = {hold_steps!r} must be a non-negative integer')
        super().__init__(inner.name, tuple(inner.internal_names) + ('held',), inner.needs_truth)
        self.inner = inner
        self.hold_steps = max(1, hold_steps)
        self.reset()

    def reset(self) -> None:
        """Reset the inner controller; the next sample computes."""
        self.inner.reset()
        self._count = 0
        self._cmd: ValveCommand = ALL_CLOSED
        self._held = 0.0

    def observe_truth(self, truth: Truth) -> None:
        """Forward the plant's truth to the inner controller."""
        self.inner.observe_truth(truth)

    def applied(self, command: ValveCommand) -> None:
        """Forward another controller's command to the inner controller."""
        self.inner.applied(command)

    def observe(self, sample: Sample, ref: Reference) -> None:
        """Forward a sample that is not answered at all to the inner controller."""
        self.inner.observe(sample, ref)

    def step(self, sample: Sample, ref: Reference) -> ValveCommand:
        """Compute on the first sample of each hold period, else hold the last command."""
        if self._count == 0:
            self._cmd = self.inner.step(sample, ref)
            self._held = 0.0
        else:
            self.inner.observe(sample, ref)
            self._held = 1.0
        self._count += 1
        if self._count >= self.hold_steps:
            self._count = 0
        return self._cmd

    def internals(self) -> dict[str, float]:
        """Return the inner controller's internals of its last computation plus 'held'."""
        d = self.inner.internals()
        d['held'] = self._held
        return d
