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
Valve model (3.6.3)-(3.6.9) as plain functions: switching state, mass flows, pressure update.

Valve A is V1 (fill) + V2 (vent) on chamber A with Table 3.6.1 row A; valve B is V3 + V4 on
chamber B with row B. Flows are in kg/s, positive into the chamber. Published choices kept:
- filling (3.6.8) is choked, `c_choked_fill*Ps`, while P < zeta*Ps and unchoked,
  `c_fill*sqrt(Ps - P)`, otherwise. With Table 3.6.1 the two branches disagree by a factor ~5 at
  the boundary (notes.md erratum 4); the model is implemented as published, and
  `advance_pressure` locates the boundary crossing exactly instead of stepping over it.
- discharge (3.6.9) is the outflow `c_dis*(P - P0)` (erratum 3), an inflow when P < P0.
Choice for a case the thesis does not cover: with the fill valve open and P > Ps (a chamber
compressed by the piston above supply) air flows back to the supply, `-c_fill*sqrt(P - Ps)`, the
mirror image of the unchoked law, so the fill flow is continuous and decreasing through P = Ps.
"""

from __future__ import annotations

import math

#: A valve state within this distance of 1 counts as fully open (guards float round-off of
#: repeated Ts/tau increments, e.g. three increments of 1/3).
OPEN_TOLERANCE = 1e-9


def valve_state_step(state: float, command: bool, inc_open: float, inc_close: float) -> float:
    """
    Return the next switching state in [0, 1] (3.6.7 with erratum 5).

    inc_open = Ts/tau_open, inc_close = Ts/tau_close; the state snaps to exactly 1 when within
    OPEN_TOLERANCE so that `state == 1.0` is the test for "flowing".
    """
    if command:
        state += inc_open
        return 1.0 if state >= 1.0 - OPEN_TOLERANCE else state
    state -= inc_close
    return 0.0 if state <= 0.0 else state


def fill_flow(p: float, ps: float, c_fill: float, c_choked_fill: float,
              zeta_choked: float) -> float:
    """
    Return the mass flow [kg/s] into a chamber at pressure p through an open fill valve (3.6.8).

    Choked `c_choked_fill*ps` for p < zeta*ps, unchoked `c_fill*sqrt(ps - p)` for
    zeta*ps <= p <= ps, backflow `-c_fill*sqrt(p - ps)` for p > ps.
    """
    if p < zeta_choked * ps:
        return c_choked_fill * ps
    if p <= ps:
        return c_fill * math.sqrt(ps - p)
    return -c_fill * math.sqrt(p - ps)


def discharge_flow(p: float, p0: float, c_dis: float) -> float:
    """
    Return the mass outflow [kg/s] of a chamber at p through an open vent valve: c_dis*(p - p0).

    Erratum 3: positive out of the chamber; negative (an inflow) when p < p0.
    """
    return c_dis * (p - p0)


def advance_pressure(p: float, h: float, gain: float, fill: bool, vent: bool, ps: float,
                     p0: float, c_fill: float, c_choked_fill: float, zeta_choked: float,
                     c_dis: float) -> float:
    """
    Return the chamber pressure after h seconds of flow at fixed volume.

    Solves V*dP/dt = K*R*T*m_dot, i.e. dP/dt = gain*m_dot with gain = K*R*T/V [Pa/kg], for the
    open valves `fill`/`vent` of one chamber. Single-valve cases are solved exactly, so filling
    can never overshoot Ps and venting never crosses P0:
    - choked filling is linear in time, dP/dt = gain*c_choked_fill*ps, up to zeta*ps, where the
      exact crossing time is found and the rest of h continues unchoked;
    - unchoked filling (and backflow above ps): w = sqrt(|ps - P|) falls linearly at
      gain*c_fill/2, reaching ps in finite time;
    - venting: P - p0 decays as exp(-gain*c_dis*t).
    Fill and vent open together on one chamber (no controller mode does this) is solved by
    implicit Euler; its right-hand side decreases monotonically in P, so the root is unique,
    found by bisection, and lies between P and the equilibrium (no overshoot either).
    """
    if fill and not vent:
        if p < zeta_choked * ps:
            rate = gain * c_choked_fill * ps
            t_cross = (zeta_choked * ps - p) / rate
            if t_cross >= h:
                return p + rate * h
            p = zeta_choked * ps
            h -= t_cross
        half_rate = 0.5 * gain * c_fill * h
        if p <= ps:
            w = math.sqrt(ps - p) - half_rate
            return ps - w * w if w > 0.0 else ps
        w = math.sqrt(p - ps) - half_rate
        return ps + w * w if w > 0.0 else ps
    if vent and not fill:
        return p0 + (p - p0) * math.exp(-gain * c_dis * h)
    if not vent:
        return p
    k = h * gain

    def residual(x: float) -> float:
        return x - p - k * (fill_flow(x, ps, c_fill, c_choked_fill, zeta_choked)
                            - discharge_flow(x, p0, c_dis))

    step = k * (fill_flow(p, ps, c_fill, c_choked_fill, zeta_choked)
                - discharge_flow(p, p0, c_dis))
    lo, hi = (p, p + step) if step >= 0.0 else (p + step, p)
    for _ in range(200):
        if hi - lo <= 1e-9 * hi:
            break
        mid = 0.5 * (lo + hi)
        if residual(mid) > 0.0:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)
