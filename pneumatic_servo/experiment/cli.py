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
The `pneumatic-servo` command: simulate, evaluate, compare, study and tune controllers.

Units at this edge are the thesis's: flags in mm, ms and kg, tables in mm and s. Every error on
bad input is one line on stderr naming what is wrong, exit code 2, and nothing is written.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
from typing import Any, NoReturn, Sequence

from pneumatic_servo.control.registry import available_controllers
from pneumatic_servo.errors import ConfigError
from pneumatic_servo.experiment.evaluation import score_run
from pneumatic_servo.experiment.gains import GainsFile, load_gains_file
from pneumatic_servo.experiment.metrics import RunMetrics
from pneumatic_servo.experiment.runner import (
    CYLINDERS,
    ESTIMATORS,
    NOMINAL_MASS,
    RunConfig,
    simulate,
)
from pneumatic_servo.experiment.trajectories import TRAJECTORIES
from pneumatic_servo.record import RunError
from pneumatic_servo.wire.bag import BagError, read_run, write_run

PROG = 'pneumatic-servo'


class UsageError(Exception):
    """Bad input from the command line: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def _fmt(value: float | None, scale: float = 1.0, digits: int = 2) -> str:
    return 'N/A' if value is None else f'{value * scale:.{digits}f}'


def _cells(m: RunMetrics, n_steps: int, field: str, scale: float) -> str:
    vals = [getattr(s, field) for s in m.steps] + [None] * (n_steps - len(m.steps))
    return ' '.join(f'{_fmt(v, scale):>5}' for v in vals)


def format_table(rows: Sequence[tuple[str, RunMetrics]]) -> str:
    """
    Return a table like the thesis's.

    RMSE, SPS, SSE, ts, OS (averages), then the per-step values.
    """
    n = max((len(m.steps) for _, m in rows), default=0)
    width = max([len('run')] + [len(label) for label, _ in rows])
    group = 6 * n - 1
    head = f'{"run":<{width}}  {"RMSE":>6} {"SPS":>5} {"SSE":>5} {"ts":>5} {"OS":>5}'
    unit = f'{"":<{width}}  {"[mm]":>6} {"[1/s]":>5} {"[mm]":>5} {"[s]":>5} {"[mm]":>5}'
    if n:
        head += (f' | {f"SSE_1..{n} [mm]":<{group}} | {f"ts_1..{n} [s]":<{group}}'
                 f' | OS_1..{n} [mm]')
    lines = [head, unit]
    for label, m in rows:
        line = (f'{label:<{width}}  {_fmt(m.rmse, 1e3):>6} {_fmt(m.sps, 1, 1):>5} '
                f'{_fmt(m.sse, 1e3):>5} {_fmt(m.ts):>5} {_fmt(m.os, 1e3):>5}')
        if n:
            line += (f' | {_cells(m, n, "sse", 1e3)} | {_cells(m, n, "ts", 1.0)}'
                     f' | {_cells(m, n, "os", 1e3)}')
        lines.append(line)
    return '\n'.join(lines)


def _json_line(bag: str, m: RunMetrics) -> str:
    d = m.to_mm_dict()
    return json.dumps({'bag': bag, 'rmse_mm': d['rmse_mm'], 'sps': d['sps'],
                       'sse_mm': d['sse_mm'], 'ts_s': d['ts_s'], 'os_mm': d['os_mm'],
                       'steps': [{k: s[k] for k in ('sse_mm', 'ts_s', 'os_mm')}
                                 for s in d['steps']]})


def _new_path(path: Path, what: str) -> Path:
    if path.exists():
        raise UsageError(f'{what} {path} exists; choose a new path (nothing was written)')
    if not path.parent.is_dir():
        raise UsageError(f'{what} {path}: directory {path.parent} does not exist')
    return path


def _gains_file(args: argparse.Namespace) -> GainsFile | None:
    if getattr(args, 'gains', None) is None:
        return None
    if not isinstance(args.gains, GainsFile):
        args.gains_path, args.gains = args.gains, load_gains_file(args.gains)
    return args.gains


def _config(args: argparse.Namespace, controller: str) -> RunConfig:
    file = _gains_file(args)
    gains = dict(file.gains) if file is not None and file.controller == controller else {}
    cfg = RunConfig(cylinder=args.cylinder, controller=controller, zoh_ms=args.zoh_ms,
                    mass=args.mass_kg, model_mass=args.model_mass_kg,
                    trajectory=getattr(args, 'trajectory', 'multistep'), seed=args.seed,
                    estimator=args.estimator, sensors=not args.no_sensors,
                    gains={**gains, **dict(args.gain)})
    try:
        cfg.validate()
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    return cfg


def cmd_simulate(args: argparse.Namespace) -> int:
    """Run one controller, write its bag, print its metrics."""
    bag = _new_path(Path(args.bag), 'bag')
    file = _gains_file(args)
    if file is not None and file.controller != args.controller:
        raise UsageError(f'--gains {args.gains_path}: the file holds {file.controller} gains, '
                         f'--controller is {args.controller}')
    cfg = _config(args, args.controller)
    result = simulate(cfg)
    write_run(bag, result.run)
    if args.json:
        print(_json_line(str(bag), result.metrics))
    else:
        print(format_table([(cfg.controller, result.metrics)]))
        print(f'bag: {bag}  (simulated {result.trajectory.duration:g} s in '
              f'{result.wall_time:.2f} s)')
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    """Score bags with the thesis metrics; all bags are checked before anything is printed."""
    scored = []
    for name in args.bags:
        try:
            scored.append((name, score_run(read_run(name))))
        except (BagError, RunError) as exc:
            raise UsageError(f'{name}: {exc}' if isinstance(exc, RunError) else str(exc)) from None
    if args.json:
        for name, m in scored:
            print(_json_line(name, m))
    else:
        print(format_table(scored))
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    """Run every available controller on one setting; one table, bags and PNGs under --out."""
    from pneumatic_servo.experiment.plotting import plot_comparison, plot_run
    label = f'{args.cylinder}_zoh{args.zoh_ms}ms_{args.mass_kg:g}kg'
    if args.out is None:
        out = Path(f'compare_{label}')
        k = 1
        while out.exists():
            out, k = Path(f'compare_{label}_{k}'), k + 1
    else:
        out = _new_path(Path(args.out), 'output directory')
    names = args.controllers.split(',') if args.controllers else list(available_controllers())
    configs = [_config(args, name) for name in names]
    results, skipped = [], []
    for cfg in configs:
        try:
            results.append(simulate(cfg))
        except (ValueError, ConfigError) as exc:
            skipped.append(f'{cfg.controller}: skipped ({exc})')
    if not results:
        raise UsageError('no controller could run: ' + '; '.join(skipped))
    out.mkdir()
    for r in results:
        write_run(out / r.config.controller, r.run)
        plot_run(r.run, out / f'{r.config.controller}.png',
                 f'{r.config.controller.upper()} on the {args.cylinder.upper()}, '
                 f'ZOH {args.zoh_ms} ms, payload {args.mass_kg:g} kg')
    plot_comparison([(r.config.controller, r.run) for r in results], out / 'compare.png',
                    f'{args.cylinder.upper()} multistep, ZOH {args.zoh_ms} ms, '
                    f'payload {args.mass_kg:g} kg (model {args.model_mass_kg:g} kg)')
    print(f'{args.cylinder.upper()}, ZOH {args.zoh_ms} ms, payload {args.mass_kg:g} kg, '
          f'controller model {args.model_mass_kg:g} kg, seed {args.seed}, '
          f'estimator {args.estimator}')
    print(format_table([(r.config.controller, r.metrics) for r in results]))
    for line in skipped:
        print(line)
    rtf = ', '.join(f'{r.config.controller} {r.trajectory.duration / r.wall_time:.3g}x'
                    for r in results)
    print(f'real-time factor: {rtf}')
    print(f'bags and figures: {out}/ (compare.png, <controller>.png, <controller>/ bags)')
    return 0


def _studies() -> None:
    """Refuse the study and tune commands, in one line, when the studies extra is missing."""
    from pneumatic_servo.studies.execute import import_distributed, MissingExtra
    from pneumatic_servo.studies.tune import import_optuna, MissingOptuna
    try:
        import_distributed()
        import_optuna()
    except (MissingExtra, MissingOptuna) as exc:
        raise UsageError(str(exc)) from None


def _client(args: argparse.Namespace) -> Any:
    from pneumatic_servo.studies.execute import dask_client
    return dask_client(args.scheduler, args.workers)


def _report(table: Any, out: Path, title: str) -> None:
    from pneumatic_servo.studies.report import write_report
    rows = table.rows()
    if not rows:
        raise UsageError(f'table {table.path} holds no runs; nothing to report')
    write_report(rows, out, title)
    print(f'report: {out} (figures in {out.parent / (out.stem + "_figures")}/)')


def cmd_study(args: argparse.Namespace) -> int:
    """Run every run of a study spec on Dask, appending to one table; then the report."""
    _studies()
    from pneumatic_servo.studies.execute import run_study
    from pneumatic_servo.studies.spec import load_spec
    from pneumatic_servo.studies.table import Table
    spec = load_spec(args.spec, [load_gains_file(g) for g in args.gains])
    table_path = Path(args.table or f'{Path(args.spec).stem}.csv')
    table = Table(table_path)
    bags = None
    if args.bags is not None:
        bags = Path(args.bags)
        if not bags.parent.is_dir():
            raise UsageError(f'--bags {bags}: directory {bags.parent} does not exist')
    try:
        with _client(args) as client:
            outcome = run_study(spec.tasks, table, client,
                                bag_dir=None if bags is None else str(bags.resolve()))
    except KeyboardInterrupt:
        print(f'\ninterrupted: {len(table.done())} of {len(spec.tasks)} runs are in '
              f'{table_path}; the same command resumes', file=sys.stderr)
        return 130
    print(f'study {spec.name}: {outcome.total} runs, {outcome.skipped} already in '
          f'{table_path}, {outcome.ran} run now ({outcome.failed} failed) in '
          f'{outcome.wall_time:.1f} s')
    if not args.no_report:
        _report(table, Path(args.report or table_path.with_suffix('.md')),
                f'Study {spec.name}')
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    """Write the Markdown report (tables and figures) of a study table."""
    from pneumatic_servo.studies.table import Table
    path = Path(args.table)
    if not path.is_file():
        raise UsageError(f'table {path} does not exist')
    _report(Table(path), Path(args.out or path.with_suffix('.md')), f'Study table {path.name}')
    return 0


def _held_out_table(rows: Sequence[tuple[str, list[dict[str, Any]]]], objective: Any) -> str:
    head = '| gains | objective | RMSE [mm] | SPS [1/s] | SSE [mm] | ts N/A steps | failed |'
    lines = [head, '|---|---|---|---|---|---|---|']
    for label, rs in rows:
        good = [r for r in rs if r['status'] == 'ok']

        def mean(key: str) -> str:
            vals = [r[key] for r in good if r[key] is not None]
            return f'{sum(vals) / len(vals):.2f}' if vals else 'N/A'
        na = sum(s['ts_s'] is None for r in good for s in r['steps'])
        lines.append(f'| {label} | {objective.score(rs):.3f} | {mean("rmse_mm")} | '
                     f'{mean("sps")} | {mean("sse_mm")} | {na} | {len(rs) - len(good)} |')
    return '\n'.join(lines)


def cmd_tune(args: argparse.Namespace) -> int:
    """Tune a controller's gains with Optuna on Dask; write the gains file and its report."""
    _studies()
    from optuna.trial import TrialState

    from pneumatic_servo.experiment.gains import write_gains_file, write_params_file
    from pneumatic_servo.studies.execute import run_task
    from pneumatic_servo.studies.tune import (
        load_tuning, make_sampler, open_study, optimize, scenario_tasks, search_space)
    out = _new_path(Path(args.out), 'gains file')
    base = _config(args, args.controller)
    tuning = load_tuning(args.tuning_config)
    space = search_space(tuning, base)
    stem = f'tune_{base.controller}_{base.cylinder}_zoh{base.zoh_ms}'
    storage = args.storage or f'sqlite:///{stem}.db'
    setting = {'controller': base.controller, 'cylinder': base.cylinder, 'zoh_ms': base.zoh_ms,
               'trajectory': base.trajectory, 'estimator': base.estimator,
               'model_mass': base.model_mass, 'sampler': args.sampler,
               'space': repr(space), 'scenarios': repr(tuning.tuning),
               'objective': repr(tuning.objective), 'fixed_gains': repr(base.gains)}
    study = open_study(storage, args.study_name or stem, make_sampler(args.sampler, args.seed),
                       setting)
    objective = tuning.objective

    def tasks(gains: dict[str, float]) -> list[Any]:
        return scenario_tasks(base, tuning.tuning, tuning.perturbations,
                              {**base.gains, **gains}, 'tuning')

    with _client(args) as client:
        parallel = args.parallel or max(1, len(client.scheduler_info()['workers']))
        ran = optimize(study, space, client, args.trials, parallel, tasks, run_task,
                       objective.score)
        best = {**base.gains, **study.best_params}
        held = [(label, client.gather([client.submit(run_task, t, pure=False) for t in
                                       scenario_tasks(base, tuning.held_out,
                                                      tuning.perturbations, g, 'held out')]))
                for label, g in (('default', dict(base.gains)), ('tuned', best))]
    table = _held_out_table(held, objective)
    command = f'{PROG} ' + ' '.join(args.argv)
    gains = GainsFile(base.controller, base.cylinder, base.zoh_ms, best, command)
    n_done = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
    header = (f'{base.controller.upper()} gains tuned for the {base.cylinder.upper()}, ZOH '
              f'{base.zoh_ms} ms ({base.trajectory}), by:\n  {command}\n'
              f'{n_done} trials ({args.sampler}); best tuning objective '
              f'{study.best_value:.3f}. Held-out scenarios ({tuning.held_out.describe()}):\n'
              f'{table}')
    write_gains_file(out, gains, f'tuned: {command}', header)
    params = out.with_name(out.stem + '.params.yaml')
    write_params_file(params, gains)
    print(f'tuned {base.controller} on {base.cylinder} ZOH {base.zoh_ms} ms: {ran} trials run '
          f'now, {n_done} complete in {storage}; best objective {study.best_value:.3f}')
    print('best gains (SI): ' + ', '.join(f'{k}={v:.6g}' for k, v in best.items()))
    print('held-out scenarios:')
    print(table)
    print(f'gains file: {out}  (ROS params file: {params})')
    return 0


def _positive_int(text: str) -> int:
    value = _non_negative_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f'{value} must be >= 1')
    return value


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not an integer') from None
    if value < 0:
        raise argparse.ArgumentTypeError(f'{value} is negative; must be >= 0')
    return value


def _gain(text: str) -> tuple[str, float]:
    name, sep, value = text.partition('=')
    try:
        number = float(value)
    except ValueError:
        number = None
    if not sep or not name or number is None:
        raise argparse.ArgumentTypeError(f'{text!r} is not NAME=VALUE with a number in SI units')
    return name, number


def _add_setting(p: argparse.ArgumentParser) -> None:
    p.add_argument('--cylinder', default='hfc', choices=CYLINDERS,
                   help='cylinder preset (default: hfc)')
    p.add_argument('--zoh-ms', type=_non_negative_int, default=0,
                   help='zero-order hold period of the controller in ms; 0 = none (default 0)')
    p.add_argument('--mass-kg', type=float, default=NOMINAL_MASS,
                   help=f'simulated payload mass in kg (default {NOMINAL_MASS})')
    p.add_argument('--model-mass-kg', type=float, default=NOMINAL_MASS,
                   help=f"mass in the model-based controllers' model (default {NOMINAL_MASS})")
    p.add_argument('--seed', type=_non_negative_int, default=0,
                   help='seed of the sensor noise (default 0)')
    p.add_argument('--estimator', default='filtered', choices=ESTIMATORS,
                   help='velocity/acceleration estimator: filtered encoder (default) or ideal '
                        "(the plant's true state, for diagnosis)")
    p.add_argument('--no-sensors', action='store_true',
                   help='ideal sensors: no quantization, noise or filter')
    p.add_argument('--gain', type=_gain, action='append', default=[], metavar='NAME=VALUE',
                   help='override a controller gain in SI units, e.g. eps=0.001 (repeatable)')
    p.add_argument('--gains', default=None, metavar='FILE',
                   help='a gains file (e.g. config/tuned/*.yaml) for its controller; --gain '
                        'overrides it')


def parser() -> argparse.ArgumentParser:
    """Return the argument parser of `pneumatic-servo`."""
    p = _Parser(prog=PROG, description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest='command', required=True, parser_class=_Parser)
    s = sub.add_parser('simulate', help='run one controller, write a bag, print its metrics')
    _add_setting(s)
    s.add_argument('--controller', required=True, help='smc3, smc7, smci3, smci7 or dvmpc')
    s.add_argument('--trajectory', default='multistep', choices=TRAJECTORIES,
                   help="reference trajectory (default: the cylinder's multistep)")
    s.add_argument('--bag', required=True, help='output bag directory (must not exist)')
    s.add_argument('--json', action='store_true', help='print the metrics as one JSON line')
    s.set_defaults(func=cmd_simulate)
    e = sub.add_parser('evaluate', help='score bags with the thesis metrics')
    e.add_argument('bags', nargs='+', metavar='BAG', help='bag directories')
    e.add_argument('--json', action='store_true', help='one JSON object per bag, per line')
    e.set_defaults(func=cmd_evaluate)
    c = sub.add_parser('compare', help='run every controller: table, bags and figures')
    _add_setting(c)
    c.add_argument('--controllers', default=None,
                   help='comma-separated subset (default: all available)')
    c.add_argument('--out', default=None,
                   help='output directory (must not exist; default compare_<setting>)')
    c.set_defaults(func=cmd_compare)
    st = sub.add_parser('study', help='run a study spec on Dask: one table, then the report')
    st.add_argument('spec', metavar='SPEC.yaml', help='study spec (config/studies/*.yaml)')
    st.add_argument('--table', default=None,
                    help='results table (CSV; appended, resumed; default <spec>.csv)')
    st.add_argument('--gains', action='append', default=[], metavar='FILE',
                    help='a gains file applied to its controller in every grid (repeatable)')
    st.add_argument('--bags', default=None, metavar='DIR',
                    help="write every run's bag under DIR/<run_id> (default: no bags)")
    st.add_argument('--report', default=None, help='report path (default <table>.md)')
    st.add_argument('--no-report', action='store_true', help='do not write the report')
    _add_dask(st)
    st.set_defaults(func=cmd_study)
    r = sub.add_parser('report', help="write a study table's Markdown report and figures")
    r.add_argument('table', metavar='TABLE', help='a study table (CSV)')
    r.add_argument('--out', default=None, help='report path (default <table>.md)')
    r.set_defaults(func=cmd_report)
    t = sub.add_parser('tune', help="tune a controller's gains with Optuna on Dask")
    _add_setting(t)
    t.add_argument('--controller', required=True, help='smc3, smc7, smci3, smci7 or dvmpc')
    t.add_argument('--trajectory', default='multistep', choices=TRAJECTORIES,
                   help="reference trajectory (default: the cylinder's multistep)")
    t.add_argument('--out', required=True, help='gains file to write (must not exist)')
    t.add_argument('--trials', type=_positive_int, default=40,
                   help='complete trials the study should hold (default 40)')
    t.add_argument('--sampler', default='tpe', choices=('tpe', 'cmaes'),
                   help='Optuna sampler (default tpe)')
    t.add_argument('--storage', default=None,
                   help='Optuna storage URL (default sqlite:///tune_<setting>.db; any RDB URL)')
    t.add_argument('--study-name', default=None, help='Optuna study name (default the setting)')
    t.add_argument('--parallel', type=_positive_int, default=None,
                   help='trials in flight (default: the number of Dask workers)')
    t.add_argument('--tuning-config', default=None, metavar='FILE',
                   help='objective, scenarios and ranges (default config/tuning.yaml)')
    _add_dask(t)
    t.set_defaults(func=cmd_tune)
    return p


def _add_dask(p: argparse.ArgumentParser) -> None:
    p.add_argument('--scheduler', default=None, metavar='ADDRESS',
                   help='an existing Dask scheduler (default: a local cluster)')
    p.add_argument('--workers', type=_positive_int, default=None,
                   help='local cluster worker processes (default: every core)')


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `pneumatic-servo` and `python -m pneumatic_servo`."""
    try:
        args = parser().parse_args(argv)
        args.argv = list(sys.argv[1:] if argv is None else argv)
        return args.func(args)
    except UsageError as exc:
        print(f'{PROG}: error: {exc}', file=sys.stderr)
        return 2
    except ConfigError as exc:
        print(f'{PROG}: error: {exc}', file=sys.stderr)
        return 2


def evaluate_main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `ros2 run pneumatic_servo evaluate BAG...`."""
    args = list(sys.argv[1:] if argv is None else argv)
    return main(['evaluate', *args])
