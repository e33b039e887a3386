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
The simulated rig: two chambers, four on/off valves, friction, end stops and sensors.

Physics (thesis ch. 3 with the notes.md errata), SI units, positions in the thesis frame:
- chambers (3.4.12)-(3.4.13): Va = Aa*y, Vb = Ab*(L - y) including the dead volumes;
- valves (3.6.3)-(3.6.9): `valves.py` (state +dt/tau_open / -dt/tau_close, flow only at state 1);
- friction (3.5.2)-(3.5.7): `friction.py`; Newton M*a = Pa*Aa - Pb*Ab - P0*(Aa - Ab) - F_f;
- hard end stops at y_a0 and y_b0: inelastic, the velocity into the stop is zeroed.

Integration of one (sub)step h, velocity Verlet (3.7.2)-(3.7.3) with operator splitting:
1. y += v*h + a*h^2/2, clamped to the stroke;
2. each chamber: adiabatic compression/expansion for the volume change (exact for no flow,
   P*V^K = const, the closed-valve solution of (3.4.12)), then the valve flows at the new volume
   (`advance_pressure`: exact for one open valve, incl. the choke-boundary crossing);
3. a_new from the new pressures and the friction at the predicted velocity v + a*h;
   v += (a + a_new)*h/2;
4. stick-slip: if the velocity reaches or crosses zero within the step, it is set to 0 and the
   static law decides: stuck (a = 0) while F_s,n(dP) <= F_p <= F_s,p(dP), else breakaway with
   a = (F_p - F_s)/M. At a stop the stop's reaction cancels any force into it.
Performance: pure-Python floats in the per-step path; sensor noise comes in seeded numpy blocks.
"""

from __future__ import annotations

import math

from pneumatic_servo.model.friction import kinetic, static_limits
from pneumatic_servo.model.params import CylinderParams
from pneumatic_servo.model.sensors import Sensors
from pneumatic_servo.model.valves import advance_pressure, valve_state_step
from pneumatic_servo.signals import Sample, Truth, ValveCommand

#: reset() accepts chamber pressures in [RESET_P_LOW*P0, RESET_P_HIGH*Ps]: wide enough for any
#: state the model reaches (a closed chamber expanded below P0 or compressed above Ps by the
#: piston), narrow enough to catch unit mistakes (kPa, MPa or gauge values for absolute Pa).
RESET_P_LOW = 0.5
RESET_P_HIGH = 1.5
#: reset() accepts |v| up to this [m/s]; the rigs reach about 1 m/s.
RESET_V_MAX = 10.0


class Plant:
    """
    Simulated cylinder; `step(u)` integrates one sampling period and returns the next Sample.

    `mass`, `sensors` (True/False) and `substeps` override the CylinderParams values; `seed`
    seeds the sensor noise. The plant starts at rest mid-stroke with both chambers at P0.
    """

    __slots__ = ('params', 'mass', 'substeps', 'dt', '_law', '_sensors', '_k', '_y', '_v',
                 '_a', '_pa', '_pb', '_s', '_sample', '_ya0', '_yb0', '_len', '_aa', '_ab',
                 '_p0', '_ps', '_krt', '_kappa', '_inc', '_va', '_vb', '_fp0')

    def __init__(self, params: CylinderParams, *, mass: float | None = None, seed: int = 0,
                 sensors: bool | None = None, substeps: int | None = None) -> None:
        mass = params.mass if mass is None else mass
        if isinstance(mass, bool) or not isinstance(mass, (int, float)) or \
                not math.isfinite(mass) or mass <= 0.0:
            raise ValueError(f'mass = {mass!r} kg is out of range (0, inf)')
        substeps = params.substeps if substeps is None else substeps
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise ValueError(f'substeps = {substeps!r} must be an integer >= 1')
        if sensors is not None and not isinstance(sensors, bool):
            raise ValueError(f'sensors = {sensors!r} must be True, False or None')
        self.params = params
        self.mass = float(mass)
        self.substeps = substeps
        self.dt = params.dt
        geo, gas = params.geometry, params.gas
        self._law = params.friction.as_hfc()
        self._sensors = Sensors(params.sensors, params.dt, seed, sensors)
        self._ya0, self._yb0, self._len = geo.y_a0, geo.y_b0, geo.length
        self._aa, self._ab = geo.area_a, geo.area_b
        self._p0, self._ps = gas.p0, params.ps
        self._krt = gas.K * gas.R * gas.T
        self._kappa = gas.K
        self._fp0 = gas.p0 * (geo.area_a - geo.area_b)
        va, vb = params.valves.a, params.valves.b
        dt = params.dt
        self._inc = (dt / va.tau_open, dt / va.tau_close, dt / vb.tau_open, dt / vb.tau_close)
        self._va = (va.c_fill, va.c_choked_fill, va.zeta_choked, va.c_dis)
        self._vb = (vb.c_fill, vb.c_choked_fill, vb.zeta_choked, vb.c_dis)
        self.reset(0.5 * (geo.y_a0 + geo.y_b0))

    # -- public API ---------------------------------------------------------------------------

    @property
    def t(self) -> float:
        """Time [s] of the current sample."""
        return self._k * self.dt

    @property
    def sample(self) -> Sample:
        """Return the current measured sample."""
        return self._sample

    @property
    def truth(self) -> Truth:
        """Return the true state at the current sample (logging, diagnosis; never control)."""
        return Truth(self._k * self.dt, self._y, self._v, self._a, self._pa, self._pb,
                     tuple(self._s))

    def reset(self, y: float, pa: float | None = None, pb: float | None = None,
              v: float = 0.0) -> Sample:
        """
        Put the plant at t = 0 in the given state, valves closed; return the first sample.

        pa, pb default to P0. Out-of-range values raise ValueError and leave the state as it was.
        """
        p0, ps = self._p0, self._ps
        pa = p0 if pa is None else pa
        pb = p0 if pb is None else pb
        p_lo, p_hi = RESET_P_LOW * p0, RESET_P_HIGH * ps
        checks = (('y', y, self._ya0, self._yb0, 'm'), ('pa', pa, p_lo, p_hi, 'Pa'),
                  ('pb', pb, p_lo, p_hi, 'Pa'), ('v', v, -RESET_V_MAX, RESET_V_MAX, 'm/s'))
        for name, value, low, high, unit in checks:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    not math.isfinite(value) or not low <= value <= high:
                raise ValueError(f'reset: {name} = {value!r} {unit} is out of range '
                                 f'[{low:g}, {high:g}]')
        self._k = 0
        self._y, self._v = float(y), float(v)
        self._pa, self._pb = float(pa), float(pb)
        self._s = [0.0, 0.0, 0.0, 0.0]
        self._a = self._accel(self._y, self._v, self._pa, self._pb)
        ym, pam, pbm, psm = self._sensors.reset(self._y, self._pa, self._pb, ps)
        self._sample = Sample(0.0, ym, pam, pbm, psm)
        return self._sample

    def step(self, u: ValveCommand) -> Sample:
        """Apply the valve command u = (V1, V2, V3, V4) over one period; return the next sample."""
        s = self._s
        inc = self._inc
        s1 = valve_state_step(s[0], u[0], inc[0], inc[1])
        s2 = valve_state_step(s[1], u[1], inc[0], inc[1])
        s3 = valve_state_step(s[2], u[2], inc[2], inc[3])
        s4 = valve_state_step(s[3], u[3], inc[2], inc[3])
        self._s = [s1, s2, s3, s4]
        f1, f2, f3, f4 = s1 == 1.0, s2 == 1.0, s3 == 1.0, s4 == 1.0
        n = self.substeps
        h = self.dt / n
        y, v, a, pa, pb = self._y, self._v, self._a, self._pa, self._pb
        ya0, yb0, length, aa, ab = self._ya0, self._yb0, self._len, self._aa, self._ab
        p0, ps, krt, kappa, fp0 = self._p0, self._ps, self._krt, self._kappa, self._fp0
        law, inv_m = self._law, 1.0 / self.mass
        ca_fill, ca_ch, za, ca_dis = self._va
        cb_fill, cb_ch, zb, cb_dis = self._vb
        for _ in range(n):
            # 1. position
            y_new = y + v * h + 0.5 * a * h * h
            if y_new < ya0:
                y_new = ya0
            elif y_new > yb0:
                y_new = yb0
            # 2. pressures: adiabatic volume change, then the valve flows at the new volume
            vol_a = aa * y_new
            vol_b = ab * (length - y_new)
            if y_new != y:
                pa *= (aa * y / vol_a) ** kappa
                pb *= (ab * (length - y) / vol_b) ** kappa
            if f1 or f2:
                pa = advance_pressure(pa, h, krt / vol_a, f1, f2, ps, p0, ca_fill, ca_ch, za,
                                      ca_dis)
            if f3 or f4:
                pb = advance_pressure(pb, h, krt / vol_b, f3, f4, ps, p0, cb_fill, cb_ch, zb,
                                      cb_dis)
            # 3. forces and velocity (Verlet with a predicted velocity for the friction)
            fp = pa * aa - pb * ab - fp0
            dp = pa - pb
            direction = v if v != 0.0 else a
            v_pred = v + a * h
            if v_pred != 0.0 and v_pred * direction > 0.0:
                a_new = (fp - kinetic(law, v_pred, dp)) * inv_m
                v_new = v + 0.5 * (a + a_new) * h
            else:
                v_new = 0.0
            # 4. stick-slip at zero crossings and inelastic end stops: the static law decides
            if v_new * direction <= 0.0 or (y_new == ya0 and v_new <= 0.0) or \
                    (y_new == yb0 and v_new >= 0.0):
                v_new = 0.0
                f_neg, f_pos = static_limits(law, dp)
                if fp > f_pos:
                    a_new = 0.0 if y_new == yb0 else (fp - f_pos) * inv_m
                elif fp < f_neg:
                    a_new = 0.0 if y_new == ya0 else (fp - f_neg) * inv_m
                else:
                    a_new = 0.0
            y, v, a = y_new, v_new, a_new
        self._y, self._v, self._a, self._pa, self._pb = y, v, a, pa, pb
        self._k += 1
        ym, pam, pbm, psm = self._sensors.measure(y, pa, pb, ps)
        self._sample = Sample(self._k * self.dt, ym, pam, pbm, psm)
        return self._sample

    # -- internals ----------------------------------------------------------------------------

    def _accel(self, y: float, v: float, pa: float, pb: float) -> float:
        """Return the acceleration [m/s^2] of the state (y, v, pa, pb), stops included."""
        fp = pa * self._aa - pb * self._ab - self._fp0
        dp = pa - pb
        if v != 0.0:
            a = (fp - kinetic(self._law, v, dp)) / self.mass
        else:
            f_neg, f_pos = static_limits(self._law, dp)
            a = 0.0 if f_neg <= fp <= f_pos else (fp - (f_pos if fp > f_pos else f_neg)) \
                / self.mass
        if (y <= self._ya0 and v <= 0.0 and a < 0.0) or (y >= self._yb0 and v >= 0.0 and a > 0.0):
            return 0.0
        return a
