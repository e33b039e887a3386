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
Velocity and acceleration estimates for the sliding surfaces.

The thesis names a 50 Hz low-pass but not its design (notes.md lists it as a gap). Two
estimators are offered:

- `'filtered'` (default, what a rig can run): the backward difference of the quantised encoder
  position, v_raw[k] = (y[k] - y[k-1]) / dt, through a second-order Butterworth low-pass at the
  cut-off (bilinear transform pre-warped so that the discrete filter is -3 dB exactly at the
  cut-off); the acceleration is the backward difference of that filtered velocity,
  a[k] = (v[k] - v[k-1]) / dt, so it shares the same single filter.
  Lag: at low frequency the Butterworth delays by sqrt(2) / (2 pi f_c) = 4.5 ms at 50 Hz, the
  backward difference by dt/2 = 0.5 ms, so v lags the true velocity by about 5.0 ms and a the
  true acceleration by about 5.5 ms (a ramp's velocity is exact after the transient, a
  parabola's acceleration too). The Butterworth's double zero at Nyquist removes the
  alternating part of the encoder's quantisation steps.
  The first sample is taken to be at rest (v = a = 0), as the piston is at the start of a run.
- `'ideal'`: the simulated plant's true v and a, handed over by `observe_truth` before each
  sample. For simulation diagnosis only (how much does the estimator cost?); it refuses to run
  if no truth for the current sample was delivered.
"""

from __future__ import annotations

import cmath
import math

from pneumatic_servo.signals import Truth

#: Estimator kinds accepted by `make_estimator`.
ESTIMATORS = ('filtered', 'ideal')


class LowPass2:
    """
    Second-order Butterworth low-pass (direct form I), discretised by pre-warped bilinear map.

    H(z) = b0 (1 + 2 z^-1 + z^-2) / (1 + a1 z^-1 + a2 z^-2), unity gain at DC, |H| = 1/sqrt(2)
    at the cut-off, zero at Nyquist.
    """

    __slots__ = ('cutoff_hz', 'dt', 'b0', 'a1', 'a2', '_x1', '_x2', '_y1', '_y2')

    def __init__(self, cutoff_hz: float, dt: float):
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'sample period dt = {dt!r} s must be finite and > 0')
        nyquist = 0.5 / dt
        if not (math.isfinite(cutoff_hz) and 0.0 < cutoff_hz < nyquist):
            raise ValueError(f'low-pass cut-off = {cutoff_hz!r} Hz must lie in (0, {nyquist:g}) Hz'
                             f' (the Nyquist frequency at dt = {dt:g} s)')
        self.cutoff_hz = float(cutoff_hz)
        self.dt = float(dt)
        k = math.tan(math.pi * cutoff_hz * dt)
        norm = 1.0 / (1.0 + math.sqrt(2.0) * k + k * k)
        self.b0 = k * k * norm
        self.a1 = 2.0 * (k * k - 1.0) * norm
        self.a2 = (1.0 - math.sqrt(2.0) * k + k * k) * norm
        self.reset(0.0)

    def reset(self, x: float = 0.0) -> None:
        """Set the filter to its steady state for a constant input x."""
        self._x1 = self._x2 = self._y1 = self._y2 = float(x)

    def step(self, x: float) -> float:
        """Filter one input sample and return the output sample."""
        y = (self.b0 * (x + 2.0 * self._x1 + self._x2)
             - self.a1 * self._y1 - self.a2 * self._y2)
        self._x2 = self._x1
        self._x1 = x
        self._y2 = self._y1
        self._y1 = y
        return y

    def response(self, f_hz: float) -> complex:
        """Return the discrete frequency response H(exp(j 2 pi f dt)) at frequency f_hz."""
        z1 = cmath.exp(-2j * math.pi * f_hz * self.dt)
        return self.b0 * (1.0 + z1) ** 2 / (1.0 + self.a1 * z1 + self.a2 * z1 * z1)


class FilteredEstimator:
    """Encoder-only estimate: backward differences through a 2nd-order Butterworth low-pass."""

    kind = 'filtered'
    needs_truth = False
    __slots__ = ('dt', '_lp', '_y_prev', '_started', 'v', 'a')

    def __init__(self, dt: float, cutoff_hz: float):
        self.dt = float(dt)
        self._lp = LowPass2(cutoff_hz, dt)
        self.reset()

    def reset(self) -> None:
        """Forget the history; the next sample is taken as the piston at rest."""
        self._lp.reset(0.0)
        self._y_prev = 0.0
        self._started = False
        self.v = 0.0
        self.a = 0.0

    def observe_truth(self, truth: Truth) -> None:
        """Ignore the plant's truth: this estimator uses the encoder only."""

    def update(self, t: float, y: float) -> None:
        """Take the measured position y (m) of sample time t (s); update v (m/s) and a (m/s^2)."""
        if not self._started:
            self._started = True
            self._y_prev = y
            return
        v = self._lp.step((y - self._y_prev) / self.dt)
        self.a = (v - self.v) / self.dt
        self.v = v
        self._y_prev = y


class IdealEstimator:
    """The simulated plant's true velocity and acceleration (diagnosis only, never on a rig)."""

    kind = 'ideal'
    needs_truth = True
    __slots__ = ('dt', '_truth', 'v', 'a')

    def __init__(self, dt: float):
        self.dt = float(dt)
        self.reset()

    def reset(self) -> None:
        """Forget the last truth received."""
        self._truth: Truth | None = None
        self.v = 0.0
        self.a = 0.0

    def observe_truth(self, truth: Truth) -> None:
        """Receive the plant's true state for the coming sample."""
        self._truth = truth

    def update(self, t: float, y: float) -> None:
        """Copy the true v and a of sample time t; RuntimeError if that truth was not delivered."""
        truth = self._truth
        if truth is None or abs(truth.t - t) > 0.5 * self.dt:
            got = 'none' if truth is None else f'only one for t = {truth.t:.6f} s'
            raise RuntimeError(
                f"estimator 'ideal' needs the simulated plant's truth for every sample through "
                f'observe_truth(), but for the sample at t = {t:.6f} s it got {got}; it is for '
                f"simulation diagnosis only: use estimator 'filtered' on a rig or where no "
                f'truth is delivered')
        self.v = truth.v
        self.a = truth.a


def make_estimator(kind: str, dt: float, cutoff_hz: float) -> FilteredEstimator | IdealEstimator:
    """Build estimator `kind` ('filtered' or 'ideal') for sample period dt (s)."""
    if kind == 'filtered':
        return FilteredEstimator(dt, cutoff_hz)
    if kind == 'ideal':
        return IdealEstimator(dt)
    raise ValueError(f'estimator = {kind!r} is unknown: valid estimators are '
                     f'{", ".join(ESTIMATORS)}')
