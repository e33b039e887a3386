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
DVMPC solver benchmark: every solver on the same states from closed-loop runs.

States come from closed-loop multistep runs of DVMPC (default solver) on the simulated plant: HFC
hold 5 ms N_p 15, LFC hold 5 ms N_p 20, the 1 ms DVMPC of both cylinders with its schedule of
prediction steps (4 x 1 ms + 16 x 6 ms on the HFC, 16 x 8 ms on the LFC, in 18 blocks), and two cut
to 4-5 blocks so that exhaustive enumeration is feasible (HFC hold 5 ms N_p 5; HFC 1 ms, 2 x 1 ms +
4 x 5 ms in 4 blocks). On each state it runs the default compiled search (config/dvmpc.yaml), the
same with a 1024 beam, 4 per first mode and budgets that never bind (the best-known reference where
exhaustive is out of reach), the numpy exhaustive reference where 8^B <= 8^6, and NOMAD if
PyNomadBBO is installed, twice: `nomad` set up as one would for a 15-variable integer problem on a
1 ms budget (the poll with orthogonal 2N directions, no quadratic-model, SGTELIB or Nelder-Mead
search; NOMAD_SETUPS 'lean') and `nomad-default` with NOMAD 4's default searches, both with the
same evaluation budget (--nomad-evals; NOMAD's times are measured inside its forked child, the fork
left out, and NOMAD's own share, without our numpy cost evaluations, is printed too). It prints per
solver: mean / p99 / max solve time, nodes (prediction steps; NOMAD: sequences evaluated), the
share of states it proved optimal, the cost relative to the best found, the share of states where
it is at or below the lean NOMAD, and its speed-up over it in this run (mean time ratio); the
thesis's published NOMAD figure where it has one (its PC, an i5-2400) as the anchor; the
distribution of the default search's gap to the proven optimum (exhaustive, else the 1024-wide
search where its branch and bound finished); then the default solver's solve times in the closed
loop itself and the share of its solves a budget cut; and for HFC hold 5 ms and both 1 ms cases the
model's position error against the plant over the horizon (random mode sequences from the
benchmark's states, one mode per prediction step), in the case's steps and in steps of one period.
Each solver runs over all the states before the next, so its times are of back-to-back solves; the
closed-loop line has the solves between plant steps. States on which NOMAD crashes (NomadCrashed)
leave the comparison and are counted. The load average is printed with every table (timings are
wall time). Comparison order: a sequence satisfying (4.4.7) beats one that does not; among
satisfying ones the lower J wins, among the others the lower V_N (the solvers' own fallback rule).

Usage: python benchmarks/dvmpc.py [--states 60] [--nomad-evals 200] [--seed 0] [--case N ...]
                                  [--no-nomad-default] [--sequences 10] [--gains FILE ...]
`--gains FILE` adds the setting of a DVMPC gains file (config/tuned/) as a case of its own.
"""

from __future__ import annotations

import argparse
import copy
import importlib.util
import os
import time

import numpy as np

from pneumatic_servo.control.dvmpc.controller import load_settings, make_solver
from pneumatic_servo.control.dvmpc.prediction import NominalModel, ValveTables
from pneumatic_servo.control.dvmpc.solvers import (
    _step_block,
    ExhaustiveSolver,
    NomadCrashed,
    NomadSolver,
    Problem,
    SearchSolver,
    Solution,
    warm_up,
)
from pneumatic_servo.control.modes import DVMPC_ALLOWED
from pneumatic_servo.experiment.gains import load_gains_file
from pneumatic_servo.experiment.runner import build, RunConfig
from pneumatic_servo.model.params import cylinder_label, load_cylinder
from pneumatic_servo.signals import Reference

#: The thesis's NOMAD solve times on the rig's PC (notes.md): case label -> (mean, max) in ms.
THESIS_NOMAD = {'HFC hold 5 ms N_p 15': (2.75, 8.0)}

CASES = (
    ('HFC hold 5 ms N_p 15', RunConfig(cylinder='hfc', controller='dvmpc', zoh_ms=5)),
    ('LFC hold 5 ms N_p 20', RunConfig(cylinder='lfc', controller='dvmpc', zoh_ms=5)),
    ('HFC 1 ms, 4 x 1 ms + 16 x 6 ms (18 blocks)',
     RunConfig(cylinder='hfc', controller='dvmpc', zoh_ms=0)),
    ('LFC 1 ms, 4 x 1 ms + 16 x 8 ms (18 blocks)',
     RunConfig(cylinder='lfc', controller='dvmpc', zoh_ms=0)),
    ('HFC hold 5 ms N_p 5', RunConfig(cylinder='hfc', controller='dvmpc', zoh_ms=5,
                                      gains={'n_p': 5})),
    ('HFC 1 ms, 2 x 1 ms + 4 x 5 ms (4 blocks)',
     RunConfig(cylinder='hfc', controller='dvmpc', zoh_ms=0,
               gains={'n_p': 6, 'fine_steps': 2, 'blocks': (1, 1, 2, 2)})),
)

#: Cases whose model the prediction-error table replays against the plant.
PREDICTION_CASES = (0, 2, 3)


class _Recorder:
    """Wraps a solver; keeps every problem, the closed loop's solve times and budget cuts."""

    def __init__(self, inner):
        self.inner = inner
        self.name = inner.name
        self.problems: list[Problem] = []
        self.times: list[float] = []
        self.hits = 0

    def solve(self, problem: Problem) -> Solution:
        self.problems.append(problem)
        t0 = time.perf_counter()
        sol = self.inner.solve(problem)
        self.times.append(time.perf_counter() - t0)
        self.hits += sol.budget_hit
        return sol


def collect(config: RunConfig, n_states: int, seed: int, plants: bool = False):
    """
    Run the closed loop; return n_states of its problems, solve times, budget cuts, plants.

    Returned: the problems, every solve time [s], the share of solves a budget cut, and
    (plants=True) a copy of the plant at each drawn problem.

    The closed loop's solve times include what back-to-back solves on stored states do not:
    the plant simulation between solves leaves the caches cold.
    """
    cylinder, plant, trajectory, controller = build(config)
    inner = controller.inner
    inner.solver = _Recorder(inner.solver)
    _, y_ref, v_ref, a_ref = trajectory.sample_arrays(cylinder.dt)
    n_solves = -(-len(y_ref) // inner.hold_steps)
    rng = np.random.default_rng(seed)
    pick = set(rng.choice(n_solves, size=min(n_states, n_solves), replace=False).tolist())
    copies = {}
    sample = plant.reset(trajectory.initial_position)
    controller.reset()
    for k, (y_k, v_k, a_k) in enumerate(zip(y_ref.tolist(), v_ref.tolist(), a_ref.tolist(),
                                            strict=True)):
        if plants and k % inner.hold_steps == 0 and k // inner.hold_steps in pick:
            copies[k // inner.hold_steps] = copy.deepcopy(plant)
        sample = plant.step(controller.step(sample, Reference(sample.t, y_k, v_k, a_k)))
    rec = inner.solver
    order = sorted(i for i in pick if i < len(rec.problems))
    return ([rec.problems[i] for i in order], np.array(rec.times), rec.hits / len(rec.times),
            [copies[i] for i in order] if plants else None)


def prediction_error(label: str, problems: list[Problem], plants: list, hold: int,
                     seed: int, n_seq: int = 10) -> None:
    """
    Print the model's position error against the plant over the horizon, per problem state.

    From each state (the plant copied at that solve) `n_seq` random mode sequences, one mode
    per prediction step held over its length, run on the plant and on the controller's model
    (equal masses); the same sequences predicted in steps of one control period over the same
    horizon show what the long steps cost (the model's other errors: the velocity estimate,
    the Euler pressures, are in both).
    """
    rng = np.random.default_rng(seed)
    errs: dict[str, list[np.ndarray]] = {'schedule': [], 'one period': []}
    for p, plant0 in zip(problems, plants, strict=True):
        fine = Problem(p.model, ValveTables(p.model, hold, p.tables.substeps, p.tables.delays),
                       p.h, y=p.y, v=p.v, pa=p.pa, pb=p.pb, yd=[p.yd[-1]] * sum(p.lengths),
                       vd=[p.vd[-1]] * sum(p.lengths), y_ref=p.yd[-1], v_ref=p.vd[-1],
                       w_v=0.0, w_du=0.0, w_p=0.0, d=p.d, v_threshold=p.v_threshold, ca=p.ca,
                       cb=p.cb)
        ends = np.cumsum(p.lengths) - 1                 # fine steps at the schedule's ends
        for _ in range(n_seq):
            modes = rng.integers(0, len(DVMPC_ALLOWED), size=p.n_steps)
            plant = copy.deepcopy(plant0)
            y_plant = []
            for m, ell in zip(modes, p.lengths, strict=True):
                for _ in range(ell * hold):
                    plant.step(DVMPC_ALLOWED[m])
                y_plant.append(plant.truth.y)
            for name, q, seq in (('schedule', p, modes),
                                 ('one period', fine, np.repeat(modes, p.lengths))):
                state = tuple(np.array([x]) for x in (q.y, q.v, q.a, q.pa, q.pb, q.ca, q.cb))
                y_model = []
                for i, m in enumerate(seq):
                    state, _ = _step_block(q, state, np.array([m]), i, 1)
                    y_model.append(state[0][0])
                y_model = np.array(y_model)
                if name == 'one period':
                    y_model = y_model[ends]
                errs[name].append(np.abs(y_model - np.array(y_plant)) * 1e3)
    horizon = sum(problems[0].lengths) * problems[0].h * 1e3
    print(f'\n{label}: model position error against the plant over the {horizon:.0f} ms horizon '
          f'({len(problems)} states x {n_seq} random mode sequences, equal masses; mm)')
    for name, e in errs.items():
        e = np.array(e)
        print(f'  steps {name:10s}: all steps mean {e.mean():.3f}, p95 '
              f'{np.percentile(e, 95):.3f}, max {e.max():.3f}; at the horizon end mean '
              f'{e[:, -1].mean():.3f}, max {e[:, -1].max():.3f}')


def _key(s: Solution) -> tuple[int, float]:
    return (0, s.cost) if s.constraint_ok else (1, s.v_end)


def _better_or_equal(a: Solution, b: Solution) -> bool:
    ka, kb = _key(a), _key(b)
    return ka[0] < kb[0] or (ka[0] == kb[0] and ka[1] <= kb[1] * (1 + 1e-9))


def _load() -> str:
    return 'load average {:.2f} {:.2f} {:.2f}'.format(*os.getloadavg())


def run_case(label: str, problems: list[Problem], solvers: dict) -> None:
    """Solve every problem with every solver; print the table of the module docstring."""
    times = {n: [] for n in solvers}
    own = {n: [] for n in solvers}  # NOMAD: its time without our (numpy) cost evaluations
    sols = {n: [] for n in solvers}
    crashed: set[int] = set()
    for name, solver in solvers.items():                # one solver at a time: warm caches
        for i, p in enumerate(problems):
            if name == 'exhaustive' and 8 ** len(p.blocks) > 8 ** 6:
                break
            t0 = time.perf_counter()
            try:
                sols[name].append(solver.solve(p))
            except NomadCrashed:
                crashed.add(i)                          # the state leaves the comparison
                sols[name].append(None)
            elapsed = time.perf_counter() - t0
            # NOMAD: its own time in the forked child, not the fork's
            times[name].append(getattr(solver, 'last_time', elapsed))
            own[name].append(times[name][-1] - getattr(solver, 'last_blackbox_time', 0.0))
    for name in solvers:
        if sols[name]:
            sols[name] = [s for i, s in enumerate(sols[name]) if i not in crashed]
            times[name] = [t for i, t in enumerate(times[name]) if i not in crashed]
            own[name] = [t for i, t in enumerate(own[name]) if i not in crashed]
    names = [n for n in solvers if sols[n]]
    n_kept = len(sols['search'])
    best = [min((sols[n][i] for n in names), key=_key) for i in range(n_kept)]
    has_nomad = 'nomad' in names
    dropped = f'; {len(crashed)} more left out: NOMAD crashed on them' if crashed else ''
    print(f'\n{label}: {n_kept} states{dropped} ({_load()})')
    if label in THESIS_NOMAD:
        mean, peak = THESIS_NOMAD[label]
        print(f'  thesis NOMAD on its PC (i5-2400): mean {mean:.2f} ms, max {peak:.0f} ms '
              f'(the anchor for the nomad rows)')
    print(f'  {"solver":12s} {"mean ms":>8s} {"p99 ms":>8s} {"max ms":>8s} {"nodes":>7s} '
          f'{"exact":>6s} {"ok 4.4.7":>8s} {"=best":>6s} {"gap mean":>9s} {"gap max":>9s} '
          f'{"<=NOMAD":>8s} {"xNOMAD":>7s}')
    for n in names:
        t = np.array(times[n]) * 1e3
        ok = np.mean([s.constraint_ok for s in sols[n]])
        exact = np.mean([s.exact for s in sols[n]])
        same, gaps = 0, []
        for s, b in zip(sols[n], best, strict=True):
            if _key(s)[0] == _key(b)[0]:
                gaps.append(_key(s)[1] / _key(b)[1] - 1.0 if _key(b)[1] > 0 else 0.0)
                same += gaps[-1] <= 1e-9
            else:
                gaps.append(np.inf)
        g = np.array(gaps)
        versus = speed = ''
        if has_nomad and n != 'nomad':
            share = np.mean([_better_or_equal(a, b)
                             for a, b in zip(sols[n], sols['nomad'], strict=True)])
            versus = f'{share:.1%}'
            ratio = np.mean(times['nomad']) * 1e3 / t.mean()
            speed = f'{ratio:.0f}' if ratio >= 10 else f'{ratio:.2f}'
        nodes = np.mean([s.nodes for s in sols[n]])
        print(f'  {n:12s} {t.mean():8.3f} {np.percentile(t, 99):8.3f} {t.max():8.3f} {nodes:7.0f} '
              f'{exact:6.1%} {ok:8.1%} {same / len(g):6.1%} {np.mean(g[np.isfinite(g)]):9.2e} '
              f'{g.max():9.2e} {versus:>8s} {speed:>7s}')
    for n in names:
        if n.startswith('nomad'):
            t = np.array(own[n]) * 1e3
            print(f'  {n}: NOMAD itself (our numpy cost evaluations left out) mean '
                  f'{t.mean():.1f} ms, max {t.max():.1f} ms')
    if 'exhaustive' in names:
        within = np.mean([_key(a)[0] == _key(b)[0] and _key(a)[1] <= _key(b)[1] * 1.01
                          for a, b in zip(sols['search'], sols['exhaustive'], strict=True)])
        print(f'  default (search) within 1 % of exhaustive in {within:.1%} of states')
    optimality_gap(sols)


def optimality_gap(sols: dict) -> None:
    """
    Print the default search's gap to the exact optimum where one is known, as a distribution.

    The optimum: exhaustive enumeration where it ran, else the 1024-wide search on the states
    where its branch and bound finished (`exact`). A plan on the wrong side of (4.4.7) (the
    optimum satisfies it, the plan does not) is counted apart.
    """
    ref = 'exhaustive' if sols.get('exhaustive') else 'search-1024'
    pairs = [(a, b) for a, b in zip(sols['search'], sols[ref], strict=True) if b.exact]
    if not pairs:
        print(f'  optimality gap: no state with a proven optimum ({ref} never finished)')
        return
    gaps = np.array([_key(a)[1] / _key(b)[1] - 1.0 if _key(b)[1] > 0 else 0.0
                     for a, b in pairs if _key(a)[0] == _key(b)[0]])
    wrong = sum(_key(a)[0] != _key(b)[0] for a, b in pairs)
    q = np.percentile(gaps, [50, 90, 99]) if len(gaps) else [np.nan] * 3
    print(f'  optimality gap of search to the proven optimum ({ref}, {len(pairs)} states): '
          f'p50 {q[0]:.2e}, p90 {q[1]:.2e}, p99 {q[2]:.2e}, max '
          f'{gaps.max() if len(gaps) else np.nan:.2e}; optimal in '
          f'{np.mean(gaps <= 1e-9) if len(gaps) else 0:.1%}; wrong side of (4.4.7) in {wrong}')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--states', type=int, default=60)
    parser.add_argument('--nomad-evals', type=int, default=200)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--sequences', type=int, default=10,
                        help='random mode sequences per state for the prediction error')
    parser.add_argument('--no-nomad-default', action='store_true',
                        help="leave out NOMAD's default searches (10-30 s per solve)")
    parser.add_argument('--case', type=int, action='append', choices=range(1, len(CASES) + 1),
                        help='run only case N (1-based, repeatable): ' +
                        '; '.join(f'{i} {c[0]}' for i, c in enumerate(CASES, 1)))
    parser.add_argument('--gains', action='append', default=[], metavar='FILE',
                        help='a DVMPC gains file (e.g. config/tuned/dvmpc_hfc_zoh0_tuned.yaml): '
                             'one more case, its setting with its gains and solver settings '
                             '(repeatable; with it, only the --case cases named run besides)')
    args = parser.parse_args()
    cases = [(label, config, i - 1 in PREDICTION_CASES) for i, (label, config)
             in enumerate(CASES, 1) if i in (args.case or ([] if args.gains else [i]))]
    for path in args.gains:
        g = load_gains_file(path)
        if g.controller != 'dvmpc':
            parser.error(f'--gains {path}: gains of {g.controller}, not of dvmpc')
        hold = f'hold {g.zoh_ms} ms' if g.zoh_ms else '1 ms'
        cases.append((f'{cylinder_label(g.cylinder).upper()} {hold}, {os.path.basename(path)}',
                      RunConfig(cylinder=g.cylinder, controller='dvmpc', zoh_ms=g.zoh_ms,
                                gains=g.gains), False))
    cylinder = load_cylinder('hfc')
    model = NominalModel.from_cylinder(cylinder, 2.14)
    seconds = warm_up(model, ValveTables(model, 5, 1, True), 0.005)
    print(f'warm-up (numba compile or cache load) {seconds:.2f} s ({_load()})')
    for label, config, replay in cases:
        problems, loop_times, cut, plants = collect(config, args.states, args.seed,
                                                    plants=replay)
        settings = load_settings(config.cylinder, config.zoh_ms, overrides=config.gains)
        default = make_solver(settings)
        solvers = {'search': default,
                   'search-1024': SearchSolver(1024, 1_000_000, per_first_mode=4,
                                               refine_budget=40_000),
                   'exhaustive': ExhaustiveSolver()}
        if importlib.util.find_spec('PyNomad') is not None:
            solvers['nomad'] = NomadSolver(args.nomad_evals, args.seed, setup='lean')
            if not args.no_nomad_default:
                solvers['nomad-default'] = NomadSolver(args.nomad_evals, args.seed,
                                                       setup='default')
        run_case(label, problems, solvers)
        t = loop_times * 1e3
        print(f'  default solver in the closed loop that gave the states ({len(t)} solves): '
              f'mean {t.mean():.3f} ms, p99 {np.percentile(t, 99):.3f} ms, max {t.max():.3f} ms, '
              f'budget cut {cut:.2%} of solves')
        if plants is not None:
            prediction_error(label, problems, plants, problems[0].tables.hold_samples,
                             args.seed, args.sequences)


if __name__ == '__main__':
    main()
