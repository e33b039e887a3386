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
Sensor chain of the rig: quantised encoder, noisy pressure transducers behind 95 Hz RC filters.

Pressure readings (Pa, Pb and Ps) are `filtered += alpha*(true + noise - filtered)`, the exact
zero-order-hold discretisation of a first-order RC low-pass at the sampling period, with
alpha = 1 - exp(-2*pi*f_c*dt). The noise is white Gaussian (std from SensorParams), drawn from a
seeded numpy generator in blocks so the per-sample path stays pure Python. The encoder rounds the
true position to the nearest count in the thesis frame (y = 0 at Va = 0).
"""

from __future__ import annotations

import math

import numpy as np

from pneumatic_servo.model.params import SensorParams

#: Samples per noise block (times 3 channels); refilled from the same generator when used up.
NOISE_BLOCK = 4096


def rc_alpha(cutoff_hz: float, dt: float) -> float:
    """Return the exact discrete gain of a first-order low-pass with cut-off f_c at period dt."""
    return 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt)


def quantize(y: float, resolution: float) -> float:
    """Return y rounded to the nearest encoder count of size `resolution`."""
    return round(y / resolution) * resolution


class Sensors:
    """Seeded measurement chain; `enabled=False` makes it a transparent pass-through."""

    __slots__ = ('enabled', '_res', '_alpha', '_std', '_seed', '_rng', '_noise', '_i',
                 '_fa', '_fb', '_fs')

    def __init__(self, params: SensorParams, dt: float, seed: int,
                 enabled: bool | None = None) -> None:
        self.enabled = params.enabled if enabled is None else bool(enabled)
        self._res = params.encoder_resolution
        self._alpha = rc_alpha(params.pressure_filter_hz, dt)
        self._std = params.pressure_noise_std
        self._seed = seed
        self._rng = np.random.default_rng(seed)
        self._noise: list[float] = []
        self._i = 0
        self._fa = self._fb = self._fs = 0.0

    def _refill(self) -> None:
        self._noise = (self._rng.standard_normal(3 * NOISE_BLOCK) * self._std).tolist()
        self._i = 0

    def reset(self, y: float, pa: float, pb: float,
              ps: float) -> tuple[float, float, float, float]:
        """
        Restart the noise stream from the seed, settle the filters on the true pressures.

        Restarting makes a run a pure function of (params, seed, reset state, commands).
        """
        self._rng = np.random.default_rng(self._seed)
        self._refill()
        self._fa, self._fb, self._fs = pa, pb, ps
        if not self.enabled:
            return y, pa, pb, ps
        return quantize(y, self._res), pa, pb, ps

    def measure(self, y: float, pa: float, pb: float,
                ps: float) -> tuple[float, float, float, float]:
        """Return the readings (y, pa, pb, ps) of one sample of the true values."""
        if not self.enabled:
            return y, pa, pb, ps
        i = self._i
        if i + 3 > len(self._noise):
            self._refill()
            i = 0
        noise = self._noise
        alpha = self._alpha
        fa = self._fa + alpha * (pa + noise[i] - self._fa)
        fb = self._fb + alpha * (pb + noise[i + 1] - self._fb)
        fs = self._fs + alpha * (ps + noise[i + 2] - self._fs)
        self._i = i + 3
        self._fa, self._fb, self._fs = fa, fb, fs
        return round(y / self._res) * self._res, fa, fb, fs
