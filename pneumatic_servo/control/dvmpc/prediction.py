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
DVMPC's nominal-model predictor (thesis 4.4.2 steps 1-12), vectorised over many nodes.

The controller's model has its own parameters (`NominalModel`, its mass above all), separate
from the simulated plant's. A prediction step lasts a whole number of control periods `h`
(the hold period; 1 = the thesis, steps may differ along the horizon); each step is integrated
in `substeps` equal internal steps of its own length (1 = the thesis: one step per prediction
step). Per internal step of length dt:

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

Two implementations of the same equations: `integrate`, vectorised numpy (the exhaustive
reference and NOMAD's evaluations), and the scalar compiled kernel (`advance`,
`children_step`, numba) of the default solver; a test holds them equal. The kernel splits one
step into what depends on the parent only (position, the friction's Stribeck term, the flow
rates) and what depends on the mode (pressures per chamber option, then the mechanics), so
that `children_step` computes a node's 8 children with one exp and two square roots.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numba
import numpy as np

from pneumatic_servo.control.modes import DVMPC_ALLOWED
from pneumatic_servo.model.params import CylinderParams
from pneumatic_servo.model.valves import valve_state_step

#: Most arguments `ValveTables.state_index` and `ValveTables.schedule` remember.
MEMO_SIZE = 4096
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

#: Layout of `NominalModel.kernel_params()`: geometry, gas, 1/mass, valve pairs A and B
#: (c_fill, c_choked_fill, zeta_choked; c_dis), then the 12 friction coefficients in the order
#: of `NominalModel.friction`.
(K_AA, K_AB, K_LEN, K_YMIN, K_YMAX, K_P0, K_PS, K_KRT, K_KAP, K_INV_M, K_FILL_A, K_FILL_B,
 K_CD_A, K_CD_B, K_FRIC, K_SIZE) = (0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 13, 16, 17, 18, 30)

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

    def kernel_params(self) -> np.ndarray:
        """Return the float64 vector of the compiled kernel (layout: the `K_*` indices)."""
        out = np.empty(K_SIZE)
        out[K_AA], out[K_AB], out[K_LEN] = self.area_a, self.area_b, self.length
        out[K_YMIN], out[K_YMAX], out[K_P0], out[K_PS] = self.y_min, self.y_max, self.p0, self.ps
        out[K_KRT], out[K_KAP], out[K_INV_M] = self.krt, self.kappa, 1.0 / self.mass
        out[K_FILL_A:K_FILL_A + 3] = self.fill_a
        out[K_FILL_B:K_FILL_B + 3] = self.fill_b
        out[K_CD_A], out[K_CD_B] = self.c_dis_a, self.c_dis_b
        out[K_FRIC:K_FRIC + 12] = self.friction
        return out


class ValveTables:
    """
    Per chamber: reachable valve-pair switching states, transitions and flow weights.

    A prediction step lasts `multiples[g]` control periods of `hold_samples` samples each (one
    table group g per step length). `trans_a[g, c, m]` is chamber A's pair state after one such
    step in mode m+1 from pair state c; `fill_wa[g, c, m, j]` / `vent_wa[g, c, m, j]` weight its
    fill / vent flow in internal step j (the share of its samples with the valve at state 1);
    the `*_opt` arrays are the same indexed by the chamber option (closed, fill, vent) instead
    of the mode. The pair states are those reachable in whole control periods, so that a step
    of any length starts and ends on one of them. State 0 is both valves closed. Without delays
    there is one state and the weights are 0 or 1.
    """

    __slots__ = ('delays', 'hold_samples', 'substeps', 'multiples', 'states_a', 'states_b',
                 'trans_a', 'trans_b', 'fill_wa', 'vent_wa', 'fill_wb', 'vent_wb', 'trans_opt',
                 'fill_opt', 'vent_opt', '_indices', '_schedules', '__weakref__')

    def __init__(self, model: NominalModel, hold_samples: int, substeps: int, delays: bool,
                 multiples: tuple[int, ...] = (1,)):
        if hold_samples < 1 or substeps < 1 or hold_samples % substeps:
            raise ValueError(f'substeps = {substeps} must divide the {hold_samples} samples of a '
                             f'prediction step')
        if not multiples or min(multiples) < 1 or len(set(multiples)) != len(multiples):
            raise ValueError(f'multiples = {multiples!r} must be distinct integers >= 1')
        self.delays = bool(delays)
        self.hold_samples = hold_samples
        self.substeps = substeps
        self.multiples = tuple(int(m) for m in multiples)
        a = self._build(model.sample_dt, model.tau_a)
        b = self._build(model.sample_dt, model.tau_b)
        self.states_a, self.states_b = a[0], b[0]
        self.trans_a, self.trans_b = a[1][:, :, OPT_A], b[1][:, :, OPT_B]
        self.fill_wa, self.vent_wa = a[2][:, :, OPT_A], a[3][:, :, OPT_A]
        self.fill_wb, self.vent_wb = b[2][:, :, OPT_B], b[3][:, :, OPT_B]
        #: per chamber (A, B), indexed [g, c, option, substep]; the pair-state sets may differ
        self.trans_opt = (a[1], b[1])
        self.fill_opt = (a[2], b[2])
        self.vent_opt = (a[3], b[3])
        #: what `state_index` and `schedule` computed, by their arguments: every control
        #: instant asks again for the same few, and the Python around a solve ahead shares
        #: the interpreter with the real-time loop (at most MEMO_SIZE entries each)
        self._indices: dict[tuple, int] = {}
        self._schedules: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}

    def group(self, multiple: int) -> int:
        """Return the table group of a prediction step of `multiple` control periods."""
        return self.multiples.index(multiple)

    def _build(self, dt: float, tau: tuple[float, float]):
        n_h, n_s, n_g = self.hold_samples, self.substeps, len(self.multiples)
        if not self.delays:
            fill = np.zeros((n_g, 1, 3, n_s))
            vent = np.zeros((n_g, 1, 3, n_s))
            fill[:, 0, FILL, :] = 1.0
            vent[:, 0, VENT, :] = 1.0
            return [(0.0, 0.0)], np.zeros((n_g, 1, 3), dtype=np.intp), fill, vent
        inc_open, inc_close = dt / tau[0], dt / tau[1]

        def update(s: float, cmd: bool) -> float:
            return round(valve_state_step(s, cmd, inc_open, inc_close), 9)   # a table key

        def run(state: tuple[float, float], opt: int, samples: int):
            """Pair state after `samples` samples of option opt; flow weights per substep."""
            sf, sv = state
            per = samples // n_s
            wf, wv = np.zeros(n_s), np.zeros(n_s)
            for k in range(samples):
                sf, sv = update(sf, opt == FILL), update(sv, opt == VENT)
                wf[k // per] += (sf == 1.0) / per
                wv[k // per] += (sv == 1.0) / per
            return (sf, sv), wf, wv

        states: list[tuple[float, float]] = [(0.0, 0.0)]   # closure under control periods
        index = {states[0]: 0}
        i = 0
        while i < len(states):
            for opt in (CLOSED, FILL, VENT):
                after = run(states[i], opt, n_h)[0]
                if after not in index:
                    index[after] = len(states)
                    states.append(after)
            i += 1
        n_c = len(states)
        trans = np.zeros((n_g, n_c, 3), dtype=np.intp)
        fill, vent = np.zeros((n_g, n_c, 3, n_s)), np.zeros((n_g, n_c, 3, n_s))
        for g, mult in enumerate(self.multiples):
            for c in range(n_c):
                for opt in (CLOSED, FILL, VENT):
                    after, fill[g, c, opt], vent[g, c, opt] = run(states[c], opt, mult * n_h)
                    trans[g, c, opt] = index[after]
        return states, trans, fill, vent

    def kernel_tables(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Return the tables as the compiled kernel reads them: (trans, flow, opt).

        trans[g, s, c, o]: pair state after a step of group g in option o (chamber s: 0 = A,
        1 = B); flow[g, s, 0 | 1, c, o, j]: fill | vent weight in internal step j; opt[s, m]:
        option of mode m+1. The shorter chamber's state axis is padded (never reached).
        """
        n = max(len(self.states_a), len(self.states_b))
        n_g = len(self.multiples)
        trans = np.zeros((n_g, 2, n, 3), dtype=np.int64)
        flow = np.zeros((n_g, 2, 2, n, 3, self.substeps))
        for s in (0, 1):
            k = self.trans_opt[s].shape[1]
            trans[:, s, :k] = self.trans_opt[s]
            flow[:, s, 0, :k] = self.fill_opt[s]
            flow[:, s, 1, :k] = self.vent_opt[s]
        return trans, flow, np.array((OPT_A, OPT_B), dtype=np.int64)

    def state_index(self, side: str, fill_state: float, vent_state: float) -> int:
        """Return the table index of a chamber's (fill, vent) valve switching states."""
        if not self.delays:
            return 0
        key = (side, round(fill_state, 9), round(vent_state, 9))
        best = self._indices.get(key)
        if best is None:
            states = self.states_a if side == 'a' else self.states_b
            best = min(range(len(states)), key=lambda i: abs(states[i][0] - key[1]) +
                       abs(states[i][1] - key[2]))
            if len(self._indices) < MEMO_SIZE:
                self._indices[key] = best
        return best

    def schedule(self, lengths: tuple[int, ...], h: float) -> tuple[np.ndarray, np.ndarray]:
        """
        Return a horizon's per-step (table group, split) rows and ITAE weights l_i * t_i.

        `lengths`: each prediction step's length in control periods h (each one of
        `multiples`); split = 1 where a step is longer than h (`integrate`'s knee). The
        arrays are shared by every problem of that horizon: read them, never write them.
        """
        key = (lengths, h)
        hit = self._schedules.get(key)
        if hit is None:
            group = np.array([(self.group(m), m > 1) for m in lengths], dtype=np.int64)
            ell = np.array(lengths, dtype=float)
            hit = (group, h * np.cumsum(ell) * ell)
            if len(self._schedules) < MEMO_SIZE:
                self._schedules[key] = hit
        return hit


def fill_rate(p, ps: float, coeffs: tuple[float, float, float]):
    """Return the filling mass flow (3.6.8) [kg/s]: c*Ps below zeta*Ps, else c_fill*sqrt(Ps-P)."""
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


def _knee(p, p_new, dt, fw, fill, ps, coeffs, gain_inv_vol):
    """
    Return the Euler step's end pressure with the fill flow's switch (3.6.8) inside the step.

    Where p_new crosses zeta*Ps from below, the choked rate holds until the crossing and the
    unchoked rate at zeta*Ps for the rest of the step (the other terms keep their values).
    """
    c_fill, _, zeta = coeffs
    knee = zeta * ps
    cross = (fw > 0.0) & (p < knee) & (p_new > knee)
    rate = np.where(cross, (p_new - p) / dt, 1.0)
    t_knee = (knee - p) / rate
    slow = rate + gain_inv_vol * fw * (c_fill * math.sqrt(max(ps - knee, 0.0)) - fill)
    return np.where(cross, knee + (dt - t_knee) * slow, p_new)


def integrate(model: NominalModel, dt: float, y, v, a, pa, pb, fwa, vwa, fwb, vwb,
              split: bool = False):
    """
    Advance the nodes by one internal step dt; return (y, v, a, pa, pb) (broadcasting).

    fwa/vwa/fwb/vwb weight the fill and vent flows of chambers A and B in this step; `split`
    places the fill flow's choked/unchoked switch inside the step (`_knee`: steps longer than
    the control period, so that where a long step falls does not change what it predicts).
    """
    ps, p0, krt, kap = model.ps, model.p0, model.krt, model.kappa
    # 2. pressures (4.2.3)/(4.2.4) at the start of the step, explicit Euler
    fill_a, fill_b = fill_rate(pa, ps, model.fill_a), fill_rate(pb, ps, model.fill_b)
    ma = fwa * fill_a - vwa * (model.c_dis_a * (pa - p0))
    mb = fwb * fill_b - vwb * (model.c_dis_b * (pb - p0))
    vol_b = model.length - y
    pa_new = pa + dt * ((krt / model.area_a) * ma - kap * v * pa) / y
    pb_new = pb + dt * ((krt / model.area_b) * mb + kap * v * pb) / vol_b
    if split:
        pa_new = _knee(pa, pa_new, dt, fwa, fill_a, ps, model.fill_a, krt / model.area_a / y)
        pb_new = _knee(pb, pb_new, dt, fwb, fill_b, ps, model.fill_b,
                       krt / model.area_b / vol_b)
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


# --- the compiled scalar kernel (numba): the same equations as `integrate` -------------------

_JIT = {'cache': True, 'error_model': 'numpy', 'nogil': True}


@numba.njit(inline='always', **_JIT)
def k_fill_rate(p: float, ps: float, c_fill: float, c_choked: float, zeta: float) -> float:
    """Return the filling mass flow (3.6.8) [kg/s] of one chamber at pressure p (`fill_rate`)."""
    if p < zeta * ps:
        return c_choked * ps
    return c_fill * math.sqrt(max(ps - p, 0.0))


@numba.njit(inline='always', **_JIT)
def k_chamber(p: float, inv_vol: float, v_in: float, fill: float, dis: float, fw: float,
              vw: float, dt: float, gain: float, kappa: float, ps: float, knee: float,
              fill_knee: float) -> float:
    """
    One Euler step of (4.2.3)/(4.2.4): `inv_vol` = area/V [1/m], `v_in` = dV/dt / area.

    gain = K R T / area; fill/dis the fill and vent flow rates, fw/vw their weights; a filling
    chamber is capped at max(p, Ps). knee > 0: the fill flow's switch at knee = zeta*Ps is
    placed inside the step, fill_knee the unchoked rate there (`_knee`); 0 = plain Euler.
    """
    rate = (gain * (fw * fill - vw * dis) - kappa * v_in * p) * inv_vol
    p_new = p + dt * rate
    if fw > 0.0:
        if p < knee < p_new:
            p_new = knee + (dt - (knee - p) / rate) * (rate + gain * fw * (fill_knee - fill) *
                                                       inv_vol)
        p_new = min(p_new, max(p, ps))
    return p_new


@numba.njit(inline='always', **_JIT)
def k_knees(par: np.ndarray, split: bool):
    """(knee, unchoked fill rate at the knee) of chambers A and B; knees 0 unless split."""
    if not split:
        return 0.0, 0.0, 0.0, 0.0
    ps, fa, fb = par[K_PS], K_FILL_A, K_FILL_B
    ka, kb = par[fa + 2] * ps, par[fb + 2] * ps
    return ka, par[fa] * math.sqrt(max(ps - ka, 0.0)), kb, par[fb] * math.sqrt(max(ps - kb, 0.0))


@numba.njit(inline='always', **_JIT)
def k_position(par: np.ndarray, dt: float, y: float, v: float, a: float):
    """
    Verlet position (clipped), and the parent terms of the mechanics of one step.

    Returns (y', direction, v_pred, stribeck) with direction = v, or a at rest, v_pred = v+a*dt
    and stribeck = exp(-(v_pred/v_s)^2) of the side v_pred is on.
    """
    y_new = min(max(y + v * dt + (0.5 * dt * dt) * a, par[K_YMIN]), par[K_YMAX])
    direction = v if v != 0.0 else a
    vp = v + a * dt
    vs = par[K_FRIC + 10] if vp > 0.0 else par[K_FRIC + 11]
    return y_new, direction, vp, math.exp(-(vp / vs) * (vp / vs))


@numba.njit(inline='always', **_JIT)
def k_static(par: np.ndarray, fp: float, dp: float) -> float:
    """Acceleration from rest: 0 inside the static friction band, else breakaway (see above)."""
    f_pos = max(par[K_FRIC] + par[K_FRIC + 2] * dp, 0.0)
    f_neg = min(-par[K_FRIC + 1] + par[K_FRIC + 3] * dp, 0.0)
    return (fp - min(max(fp, f_neg), f_pos)) * par[K_INV_M]


@numba.njit(inline='always', **_JIT)
def k_mechanics(par: np.ndarray, dt: float, v: float, a: float, direction: float, vp: float,
                stribeck: float, pa: float, pb: float):
    """Velocity and acceleration at the new pressures (Newton, friction, stick-slip)."""
    fp = pa * par[K_AA] - pb * par[K_AB] - par[K_P0] * (par[K_AA] - par[K_AB])
    dp = pa - pb
    if vp * direction > 0.0:
        f = K_FRIC
        if vp > 0.0:
            fs, fc = par[f] + par[f + 2] * dp, par[f + 4] + par[f + 6] * dp
            ff = max(fc + (fs - fc) * stribeck + par[f + 8] * vp, 0.0)
        else:
            fs, fc = -par[f + 1] + par[f + 3] * dp, -par[f + 5] + par[f + 7] * dp
            ff = min(fc + (fs - fc) * stribeck + par[f + 9] * vp, 0.0)
        a_kin = (fp - ff) * par[K_INV_M]
        v_new = v + (0.5 * dt) * (a + a_kin)
        if v_new * direction > 0.0:
            return v_new, a_kin
    return 0.0, k_static(par, fp, dp)


@numba.njit(inline='always', **_JIT)
def advance(par: np.ndarray, dt: float, y: float, v: float, a: float, pa: float, pb: float,
            fwa: float, vwa: float, fwb: float, vwb: float, split: bool):
    """One internal step dt of one node: (y, v, a, pa, pb), as `integrate`."""
    ps, p0, fa, fb = par[K_PS], par[K_P0], K_FILL_A, K_FILL_B
    ka, fka, kb, fkb = k_knees(par, split)
    pa_new = k_chamber(pa, 1.0 / y, v, k_fill_rate(pa, ps, par[fa], par[fa + 1], par[fa + 2]),
                       par[K_CD_A] * (pa - p0), fwa, vwa, dt, par[K_KRT] / par[K_AA],
                       par[K_KAP], ps, ka, fka)
    fill_b = k_fill_rate(pb, ps, par[fb], par[fb + 1], par[fb + 2])
    pb_new = k_chamber(pb, 1.0 / (par[K_LEN] - y), -v, fill_b,
                       par[K_CD_B] * (pb - p0), fwb, vwb, dt, par[K_KRT] / par[K_AB],
                       par[K_KAP], ps, kb, fkb)
    y_new, direction, vp, stribeck = k_position(par, dt, y, v, a)
    v_new, a_new = k_mechanics(par, dt, v, a, direction, vp, stribeck, pa_new, pb_new)
    return y_new, v_new, a_new, pa_new, pb_new


@numba.njit(inline='always', **_JIT)
def _pick(o: int, x0: float, x1: float, x2: float) -> float:
    return x0 if o == 0 else x1 if o == 1 else x2


@numba.njit(inline='always', **_JIT)
def children_step(par: np.ndarray, dt: float, y: float, v: float, a: float, pa: float,
                  pb: float, flow: np.ndarray, g: int, split: bool, ca: int, cb: int, j: int,
                  opt: np.ndarray, out: np.ndarray, ob: int):
    """
    One internal step j of a node in each of the 8 modes into out[ob + m] = (y, v, a, pa, pb).

    flow, opt: `ValveTables.kernel_tables()`; g: the step's table group; split: as `advance`;
    ca, cb: the node's pair states.
    """
    ps, p0, krt, kap, fa, fb = par[K_PS], par[K_P0], par[K_KRT], par[K_KAP], K_FILL_A, K_FILL_B
    ka, fka, kb, fkb = k_knees(par, split)
    fill = k_fill_rate(pa, ps, par[fa], par[fa + 1], par[fa + 2])
    dis = par[K_CD_A] * (pa - p0)
    gain, inv = krt / par[K_AA], 1.0 / y
    pa0 = k_chamber(pa, inv, v, fill, dis, flow[g, 0, 0, ca, 0, j], flow[g, 0, 1, ca, 0, j], dt,
                    gain, kap, ps, ka, fka)
    pa1 = k_chamber(pa, inv, v, fill, dis, flow[g, 0, 0, ca, 1, j], flow[g, 0, 1, ca, 1, j], dt,
                    gain, kap, ps, ka, fka)
    pa2 = k_chamber(pa, inv, v, fill, dis, flow[g, 0, 0, ca, 2, j], flow[g, 0, 1, ca, 2, j], dt,
                    gain, kap, ps, ka, fka)
    fill = k_fill_rate(pb, ps, par[fb], par[fb + 1], par[fb + 2])
    dis = par[K_CD_B] * (pb - p0)
    gain, inv = krt / par[K_AB], 1.0 / (par[K_LEN] - y)
    pb0 = k_chamber(pb, inv, -v, fill, dis, flow[g, 1, 0, cb, 0, j], flow[g, 1, 1, cb, 0, j], dt,
                    gain, kap, ps, kb, fkb)
    pb1 = k_chamber(pb, inv, -v, fill, dis, flow[g, 1, 0, cb, 1, j], flow[g, 1, 1, cb, 1, j], dt,
                    gain, kap, ps, kb, fkb)
    pb2 = k_chamber(pb, inv, -v, fill, dis, flow[g, 1, 0, cb, 2, j], flow[g, 1, 1, cb, 2, j], dt,
                    gain, kap, ps, kb, fkb)
    y_new, direction, vp, stribeck = k_position(par, dt, y, v, a)
    for m in range(N_MODES):
        pa_m, pb_m = _pick(opt[0, m], pa0, pa1, pa2), _pick(opt[1, m], pb0, pb1, pb2)
        v_m, a_m = k_mechanics(par, dt, v, a, direction, vp, stribeck, pa_m, pb_m)
        r = ob + m
        out[r, 0], out[r, 1], out[r, 2], out[r, 3], out[r, 4] = y_new, v_m, a_m, pa_m, pb_m
