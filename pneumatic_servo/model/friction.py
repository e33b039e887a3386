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
Friction laws as plain functions of (model, v, dP), shared by the plant and model-based control.

Both laws are evaluated in the general HFC form (3.5.3)-(3.5.7) with the erratum-1 signs; the
classical law (3.5.2) is the special case `ClassicalFriction.as_hfc()` (symmetric, no dP terms).
`model` is any object with the `HfcFriction` attributes. Sign convention: M*a = F_p - F_f, so a
positive F_f opposes positive motion.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pneumatic_servo.model.params import HfcFriction


def static_limits(model: HfcFriction, dp: float) -> tuple[float, float]:
    """
    Return (f_neg, f_pos) [N]: at rest the piston sticks while f_neg <= F_p <= f_pos.

    f_pos = F_s,p(dP) = fs0_p + alpha_p*dP (3.5.4), f_neg = F_s,n(dP) = -fs0_n + alpha_n*dP
    (3.5.5). Each is bounded to its own sign (f_neg <= 0 <= f_pos) so that a large opposing dP
    can never turn static friction into a driving force.
    """
    f_pos = model.fs0_p + model.alpha_p * dp
    f_neg = -model.fs0_n + model.alpha_n * dp
    return (f_neg if f_neg < 0.0 else 0.0, f_pos if f_pos > 0.0 else 0.0)


def kinetic(model: HfcFriction, v: float, dp: float) -> float:
    """
    Return the sliding friction F_f [N] at velocity v [m/s] != 0 and dP [Pa] (3.5.3).

    v > 0: F_c,p + (F_s,p - F_c,p)*exp(-(v/v_s,p)^2) + C_v,p*v, bounded below by 0;
    v < 0: F_c,n + (F_s,n - F_c,n)*exp(-(v/v_s,n)^2) + C_v,n*v, bounded above by 0;
    so the friction never pushes along the motion. At v = 0 use `static_limits` instead.
    """
    if v > 0.0:
        fs = model.fs0_p + model.alpha_p * dp
        fc = model.fc0_p + model.beta_p * dp
        r = v / model.vs_p
        force = fc + (fs - fc) * math.exp(-r * r) + model.cv_p * v
        return force if force > 0.0 else 0.0
    if v < 0.0:
        fs = -model.fs0_n + model.alpha_n * dp
        fc = -model.fc0_n + model.beta_n * dp
        r = v / model.vs_n
        force = fc + (fs - fc) * math.exp(-r * r) + model.cv_n * v
        return force if force < 0.0 else 0.0
    raise ValueError('kinetic friction is undefined at v = 0; use static_limits')
