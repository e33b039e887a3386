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

"""DVMPC's nominal-model predictor (thesis 4.4.2 steps 1-12), vectorised over many nodes.

The controller's model has its own parameters (`NominalModel`, its mass above all), separate
from the simulated plant's. One prediction step is one control period `h` (the hold period);
it is integrated in `substeps` equal internal steps (1 = the thesis: one step per period).
Per internal step of length dt:

1. y' = y + v*dt + a*dt^2/2 (Verlet (3.7.2), erratum 7), clipped to the stroke;
2. pressures by explicit Euler of (4.2.3)/(4.2.4) with the dead volumes (Va = Aa*y,
   Vb = Ab*(L - y)) at the state of the step's start (thesis steps 4-7, erratum 7); a filling
   chamber is capped at max(P, Ps) so that a long Euler step cannot overshoot the supply;
3. a' from Newton (3.4.16) with erratum 2 and the friction law of the cylinder (3.5.2)-(3.5.7)
   at the predicted velocity v + a*dt, v' = v + (a + a')*dt/2 (3.7.3);
4. stick-slip as in the plant: a velocity that reaches or crosses zero is set to 0 and the
   static law decides between sticking (a' = 0) and breakaway.

Valve delay states (3.6.7) are optional (`ValveTables(delays=True)`): each chamber's valve pair
state is a node index into a small table of reachable (fill, vent) switching states, and the
flow of a valve in each internal step is weighted by the share of its 1 ms samples at state 1.
Without delays (the thesis's prediction) a commanded valve flows for the whole period.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from pneumatic_servo.control.modes import DVMPC_ALLOWED
from pneumatic_servo.model.params import CylinderParams

#: Chamber options of a valve pair: 0 closed, 1 fills from the supply, 2 vents.
CLOSED, FILL, VENT = 0, 1, 2


def _chamber_option(fill: bool, vent: bool) -> int:
    if fill and vent:
        raise ValueError('a chamber cannot fill and vent at once')
    return FILL if fill else VENT if vent else CLOSED


#: Chamber A / chamber B option of DVMPC modes M1-M8 (index = mode - 1).
OPT_A = np.array([_chamber_option(c[0], c[1]) for c in DVMPC_ALLOWED], dtype=np.intp)
OPT_B = np.array([_chamber_option(c[2], c[3]) for c in DVMPC_ALLOWED], dtype=np.intp)
N_MODES = len(DVMPC_ALLOWED)

#: SWITCHES[i, j]: valves that change from mode i+1 to mode j+1, the sum of (4.4.2).
SWITCHES = np.array([[sum(a != b for a, b in zip(ci, cj, strict=True)) for cj in DVMPC_ALLOWED]
                     for ci in DVMPC_ALLOWED], dtype=float)


@dataclass(frozen=True, slots=True)
class NominalModel:
    """The controller's model of the cylinder: SI constants of chapter 3, its own mass."""

    area_a: float
    area_b: float
    length: float
    y_min: float
    y_max: float
    p0: float
    ps: float
    krt: float
    kappa: float
    mass: float
    fill_a: tuple[float, float, float]    # c_fill, c_choked_fill, zeta_choked
    fill_b: tuple[float, float, float]
    c_dis_a: float
    c_dis_b: float
    friction: tuple[float, ...]           # HFC form, see `from_cylinder`
    sample_dt: float                      # the rig's sampling period (valve state updates)
    tau_a: tuple[float, float]            # (tau_open, tau_close) of valve pair A
    tau_b: tuple[float, float]

    @classmethod
    def from_cylinder(cls, cyl: CylinderParams, mass: float) -> NominalModel:
        """Build the nominal model of cylinder `cyl` with moving mass `mass` [kg]."""
        if not (math.isfinite(mass) and mass > 0.0):
            raise ValueError(f'model mass = {mass!r} kg must be finite and > 0')
        g, gas, va, vb = cyl.geometry, cyl.gas, cyl.valves.a, cyl.valves.b
        f = cyl.friction.as_hfc()
        return cls(
            area_a=g.area_a, area_b=g.area_b, length=g.length, y_min=g.y_a0, y_max=g.y_b0,
            p0=gas.p0, ps=cyl.ps, krt=gas.K * gas.R * gas.T, kappa=gas.K, mass=float(mass),
            fill_a=(va.c_fill, va.c_choked_fill, va.zeta_choked),
            fill_b=(vb.c_fill, vb.c_choked_fill, vb.zeta_choked),
            c_dis_a=va.c_dis, c_dis_b=vb.c_dis,
            friction=(f.fs0_p, f.fs0_n, f.alpha_p, f.alpha_n, f.fc0_p, f.fc0_n, f.beta_p,
                      f.beta_n, f.cv_p, f.cv_n, f.vs_p, f.vs_n),
            sample_dt=cyl.dt, tau_a=(va.tau_open, va.tau_close), tau_b=(vb.tau_open, vb.tau_close))


class ValveTables:
    """Per chamber: reachable valve-pair switching states, transitions and flow weights.

    `trans_a[c, m]` is chamber A's pair state after one prediction period in mode m+1 from
    pair state c; `fill_wa[c, m, j]` / `vent_wa[c, m, j]` weight its fill / vent flow in
    internal step j (the share of its samples with the valve at state 1); the `*_opt` arrays
    are the same indexed by the chamber option (closed, fill, vent) instead of the mode. State
    0 is both valves closed. Without delays there is one state and the weights are 0 or 1.
    """

    __slots__ = ('delays', 'hold_samples', 'substeps', 'states_a', 'states_b', 'trans_a',
                 'trans_b', 'fill_wa', 'vent_wa', 'fill_wb', 'vent_wb', 'trans_opt',
                 'fill_opt', 'vent_opt')

    def __init__(self, model: NominalModel, hold_samples: int, substeps: int, delays: bool):
        if hold_samples < 1 or substeps < 1 or hold_samples % substeps:
            raise ValueError(f'substeps = {substeps} must divide the {hold_samples} samples of a '
                             f'prediction step')
        self.delays = bool(delays)
        self.hold_samples = hold_samples
        self.substeps = substeps
        a = self._build(model.sample_dt, model.tau_a)
        b = self._build(model.sample_dt, model.tau_b)
        self.states_a, self.states_b = a[0], b[0]
        self.trans_a, self.trans_b = a[1][:, OPT_A], b[1][:, OPT_B]
        self.fill_wa, self.vent_wa = a[2][:, OPT_A], a[3][:, OPT_A]
        self.fill_wb, self.vent_wb = b[2][:, OPT_B], b[3][:, OPT_B]
        #: per chamber (A, B), indexed [c, option, substep]; the pair-state sets may differ
        self.trans_opt = (a[1], b[1])
        self.fill_opt = (a[2], b[2])
        self.vent_opt = (a[3], b[3])

    def _build(self, dt: float, tau: tuple[float, float]):
        n_h, n_s = self.hold_samples, self.substeps
        per = n_h // n_s
        if not self.delays:
            fill = np.zeros((1, 3, n_s))
            vent = np.zeros((1, 3, n_s))
            fill[0, FILL, :] = 1.0
            vent[0, VENT, :] = 1.0
            return [(0.0, 0.0)], np.zeros((1, 3), dtype=np.intp), fill, vent
        inc_open, inc_close = dt / tau[0], dt / tau[1]

        def update(s: float, cmd: bool) -> float:
            s = s + inc_open if cmd else s - inc_close
            s = 1.0 if s >= 1.0 - 1e-9 else max(0.0, s)
            return round(s, 9)

        states: list[tuple[float, float]] = [(0.0, 0.0)]
        index = {states[0]: 0}
        rows_t, rows_f, rows_v = [], [], []
        i = 0
        while i < len(states):
            row_t, row_f, row_v = [], [], []
            for opt in (CLOSED, FILL, VENT):
                sf, sv = states[i]
                wf, wv = np.zeros(n_s), np.zeros(n_s)
                for k in range(n_h):
                    sf, sv = update(sf, opt == FILL), update(sv, opt == VENT)
                    wf[k // per] += (sf == 1.0) / per
                    wv[k // per] += (sv == 1.0) / per
                if (sf, sv) not in index:
                    index[(sf, sv)] = len(states)
                    states.append((sf, sv))
                row_t.append(index[(sf, sv)])
                row_f.append(wf)
                row_v.append(wv)
            rows_t.append(row_t)
            rows_f.append(row_f)
            rows_v.append(row_v)
            i += 1
        return states, np.array(rows_t, dtype=np.intp), np.array(rows_f), np.array(rows_v)

    def state_index(self, side: str, fill_state: float, vent_state: float) -> int:
        """Return the table index of a chamber's (fill, vent) valve switching states."""
        if not self.delays:
            return 0
        states = self.states_a if side == 'a' else self.states_b
        key = (round(fill_state, 9), round(vent_state, 9))
        best = min(range(len(states)), key=lambda i: abs(states[i][0] - key[0]) +
                   abs(states[i][1] - key[1]))
        return best


def fill_rate(p, ps: float, coeffs: tuple[float, float, float]):
    """Filling mass flow (3.6.8) [kg/s]: choked c*Ps while P < zeta*Ps, else c_fill*sqrt(Ps-P)."""
    c_fill, c_choked, zeta = coeffs
    return np.where(p < zeta * ps, c_choked * ps,
                    c_fill * np.sqrt(np.maximum(ps - p, 0.0)))


def friction_force(model: NominalModel, v, dp):
    """Sliding friction F_f [N] at velocity v != 0 (erratum 1), bounded not to push along v."""
    fs0p, fs0n, alp, aln, fc0p, fc0n, bp, bn, cvp, cvn, vsp, vsn = model.friction
    pos = v > 0.0
    ep = np.exp(-np.square(v / vsp))
    en = np.exp(-np.square(v / vsn))
    fsp, fcp = fs0p + alp * dp, fc0p + bp * dp
    fsn, fcn = -fs0n + aln * dp, -fc0n + bn * dp
    f_pos = np.maximum(fcp + (fsp - fcp) * ep + cvp * v, 0.0)
    f_neg = np.minimum(fcn + (fsn - fcn) * en + cvn * v, 0.0)
    return np.where(pos, f_pos, f_neg)


def static_accel(model: NominalModel, fp, dp):
    """Acceleration [m/s^2] from rest: 0 while F_s,n(dP) <= F_p <= F_s,p(dP), else breakaway."""
    fs0p, fs0n, alp, aln = model.friction[:4]
    f_pos = np.maximum(fs0p + alp * dp, 0.0)
    f_neg = np.minimum(-fs0n + aln * dp, 0.0)
    return (fp - np.clip(fp, f_neg, f_pos)) / model.mass


def pneumatic_force(model: NominalModel, pa, pb):
    """Pneumatic force F_p [N] = Pa*Aa - Pb*Ab - P0*(Aa - Ab) (erratum 2)."""
    return pa * model.area_a - pb * model.area_b - model.p0 * (model.area_a - model.area_b)


def initial_accel(model: NominalModel, v: float, pa: float, pb: float) -> float:
    """Model acceleration [m/s^2] at the measured pressures and estimated velocity."""
    fp = float(pneumatic_force(model, pa, pb))
    dp = pa - pb
    if v != 0.0:
        return (fp - float(friction_force(model, np.float64(v), dp))) / model.mass
    return float(static_accel(model, fp, dp))


def integrate(model: NominalModel, dt: float, y, v, a, pa, pb, fwa, vwa, fwb, vwb):
    """Advance the nodes by one internal step dt; return (y, v, a, pa, pb) (broadcasting).

    fwa/vwa/fwb/vwb weight the fill and vent flows of chambers A and B in this step.
    """
    ps, p0, krt, kap = model.ps, model.p0, model.krt, model.kappa
    # 2. pressures (4.2.3)/(4.2.4) at the start of the step, explicit Euler
    ma = fwa * fill_rate(pa, ps, model.fill_a) - vwa * (model.c_dis_a * (pa - p0))
    mb = fwb * fill_rate(pb, ps, model.fill_b) - vwb * (model.c_dis_b * (pb - p0))
    vol_b = model.length - y
    pa_new = pa + dt * ((krt / model.area_a) * ma - kap * v * pa) / y
    pb_new = pb + dt * ((krt / model.area_b) * mb + kap * v * pb) / vol_b
    pa_new = np.where(fwa > 0.0, np.minimum(pa_new, np.maximum(pa, ps)), pa_new)
    pb_new = np.where(fwb > 0.0, np.minimum(pb_new, np.maximum(pb, ps)), pb_new)
    # 1. position (Verlet)
    y_new = np.clip(y + v * dt + (0.5 * dt * dt) * a, model.y_min, model.y_max)
    # 3.-4. acceleration, velocity, stick-slip
    fp = pneumatic_force(model, pa_new, pb_new)
    dp = pa_new - pb_new
    direction = np.where(v != 0.0, v, a)
    v_pred = v + a * dt
    moving = v_pred * direction > 0.0
    a_kin = (fp - friction_force(model, v_pred, dp)) / model.mass
    v_new = np.where(moving, v + (0.5 * dt) * (a + a_kin), 0.0)
    stuck = v_new * direction <= 0.0
    a_new = np.where(stuck, static_accel(model, fp, dp), a_kin)
    v_new = np.where(stuck, 0.0, v_new)
    return y_new, v_new, a_new, pa_new, pb_new


class ChildKernel:
    """One prediction step of every node into its 8 children, for one internal step per period.

    The same physics as `integrate` (a test holds them equal), arranged for few numpy calls:
    positions and friction coefficients depend only on the parent (Verlet), the pressures of
    each chamber only on its own valve pair (3 options each), so both are computed per parent
    or per option and only the mechanics runs on the (nodes, 8) children.
    """

    __slots__ = ('model', 'h', 'hh', 'h2', 'length', 'zps', 'fch', 'cf', 'ps', 'cd', 'p0',
                 'gain', 'hk', 'fric', 'sgn', 'fs_pos', 'fs_neg', 'fp0', 'inv_m')

    def __init__(self, model: NominalModel, h: float):
        self.model, self.h = model, float(h)
        self.hh, self.h2 = 0.5 * h * h, 0.5 * h
        m = model
        self.length = m.length
        col = np.array
        self.zps = col([[m.fill_a[2] * m.ps], [m.fill_b[2] * m.ps]])
        self.fch = col([[m.fill_a[1] * m.ps], [m.fill_b[1] * m.ps]])
        self.cf = col([[m.fill_a[0]], [m.fill_b[0]]])
        self.cd = col([[m.c_dis_a], [m.c_dis_b]])
        self.ps, self.p0 = m.ps, m.p0
        self.gain = col([[h * m.krt / m.area_a], [h * m.krt / m.area_b]])
        self.hk = col([[h * m.kappa], [-h * m.kappa]])
        fs0p, fs0n, alp, aln, fc0p, fc0n, bp, bn, cvp, cvn, vsp, vsn = m.friction
        # rows: direction negative (0), positive (1); columns fc0, fs0 - fc0, cv, beta,
        # alpha - beta, 1/vs^2 (signed forms of erratum 1)
        self.fric = col([[-fc0n, -fs0n + fc0n, cvn, bn, aln - bn, 1.0 / vsn ** 2],
                         [fc0p, fs0p - fc0p, cvp, bp, alp - bp, 1.0 / vsp ** 2]])
        self.sgn = col([-1.0, 1.0])
        self.fs_pos = (fs0p, alp)
        self.fs_neg = (-fs0n, aln)
        self.fp0 = m.p0 * (m.area_a - m.area_b)
        self.inv_m = 1.0 / m.mass

    def children(self, state: np.ndarray, fw=None, vw=None):
        """Return the children (5, nodes, 8) of nodes `state` (5, nodes: y, v, a, pa, pb).

        Also returns the chamber pressures per option, (2, nodes, 3). fw/vw: (2, nodes, 3)
        flow weights of chambers A and B per option (None = no delays: 0 or 1).
        """
        m = self.model
        y, v, a = state[0], state[1], state[2]
        p = state[3:5]
        vol = np.array((y, self.length - y))
        fill = np.where(p < self.zps, self.fch, self.cf * np.sqrt(np.maximum(self.ps - p, 0.0)))
        g = self.gain / vol
        base = p - (self.hk * v) * p / vol
        out = np.empty((2, len(y), 3))
        if fw is None:
            out[..., 0] = base
            out[..., 1] = np.minimum(base + g * fill, np.maximum(p, self.ps))
            out[..., 2] = base - g * (self.cd * (p - self.p0))
        else:
            df, dv = g * fill, g * (self.cd * (p - self.p0))
            out[...] = base[..., None] + df[..., None] * fw - dv[..., None] * vw
            cap = np.where(fw > 0.0, np.maximum(p, self.ps)[..., None], np.inf)
            np.minimum(out, cap, out=out)
        ch = np.empty((5, len(y), N_MODES))
        pa8 = out[0].take(OPT_A, axis=1)
        pb8 = out[1].take(OPT_B, axis=1)
        ch[3] = pa8
        ch[4] = pb8
        h = self.h
        ch[0] = np.minimum(np.maximum(y + h * v + self.hh * a, m.y_min), m.y_max)[:, None]
        vp = v + h * a
        direction = np.where(v != 0.0, v, a)
        pos = (vp > 0.0).view(np.int8)
        fr = self.fric.take(pos, axis=0)
        e = np.exp(-(vp * vp) * fr[:, 5])
        c0 = fr[:, 0] + fr[:, 1] * e + fr[:, 2] * vp
        c1 = fr[:, 3] + fr[:, 4] * e
        dp8 = pa8 - pb8
        sg = self.sgn.take(pos)[:, None]
        ff8 = sg * np.maximum(sg * (c0[:, None] + c1[:, None] * dp8), 0.0)
        fp8 = m.area_a * pa8 - m.area_b * pb8 - self.fp0
        a8 = (fp8 - ff8) * self.inv_m
        v8 = (v + self.h2 * a)[:, None] + self.h2 * a8
        moving = vp * direction > 0.0
        if np.count_nonzero(moving) < len(moving):
            v8 *= moving[:, None]
        stuck = v8 * direction[:, None] <= 0.0
        if np.count_nonzero(stuck):
            f_pos = np.maximum(self.fs_pos[0] + self.fs_pos[1] * dp8, 0.0)
            f_neg = np.minimum(self.fs_neg[0] + self.fs_neg[1] * dp8, 0.0)
            a_st = (fp8 - np.minimum(np.maximum(fp8, f_neg), f_pos)) * self.inv_m
            a8 = np.where(stuck, a_st, a8)
            v8[stuck] = 0.0
        ch[1] = v8
        ch[2] = a8
        return ch, out
