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
The `pneumatic-servo` command: simulate, evaluate and compare controllers without ROS.

Units at this edge are the thesis's: flags in mm, ms and kg, tables in mm and s. Every error on
bad input is one line on stderr naming what is wrong, exit code 2, and nothing is written.
"""

from __future__ import annotations

import argparse
import errno
import json
import os
from pathlib import Path
import shutil
import sqlite3
import sys
import tempfile
from typing import Any, NoReturn, Sequence

import yaml

from pneumatic_servo.control.registry import available_controllers
from pneumatic_servo.errors import ConfigError
from pneumatic_servo.experiment.evaluation import score_arrays, StreamingScorer
from pneumatic_servo.experiment.metrics import RunMetrics
from pneumatic_servo.experiment.runner import (
    CYLINDERS,
    ESTIMATORS,
    NOMINAL_MASS,
    RunConfig,
    simulate,
)
from pneumatic_servo.experiment.table import format_table
from pneumatic_servo.experiment.trajectories import make_trajectory, TRAJECTORIES
from pneumatic_servo.model.params import load_cylinder
from pneumatic_servo.record import RunError
from pneumatic_servo.wire.bag import (
    BagError,
    BagRecorder,
    check_destination,
    DEFAULT_STORAGE,
    read_arrays,
    STORAGES,
    write_run,
)

PROG = 'pneumatic-servo'


class UsageError(Exception):
    """Bad input from the command line: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def _json_line(bag: str, m: RunMetrics) -> str:
    d = m.to_mm_dict()
    return json.dumps({'bag': bag, 'rmse_mm': d['rmse_mm'], 'sps': d['sps'],
                       'sse_mm': d['sse_mm'], 'ts_s': d['ts_s'], 'os_mm': d['os_mm'],
                       'steps': [{k: s[k] for k in ('sse_mm', 'ts_s', 'os_mm', 'incomplete')}
                                 for s in d['steps']]})


def _incomplete_notes(label: str, m: RunMetrics) -> list[str]:
    return [f'{label}: step {i + 1} incomplete, its values N/A: {s.incomplete}'
            for i, s in enumerate(m.steps) if s.incomplete]


def _config(args: argparse.Namespace, controller: str) -> RunConfig:
    cfg = RunConfig(cylinder=args.cylinder, controller=controller, zoh_ms=args.zoh_ms,
                    mass=args.mass_kg, model_mass=args.model_mass_kg,
                    trajectory=args.trajectory, trajectory_params=dict(args.trajectory_param),
                    seed=args.seed, estimator=args.estimator, sensors=not args.no_sensors,
                    gains=dict(args.gain))
    try:
        cfg.validate()
        make_trajectory(cfg.trajectory, load_cylinder(cfg.cylinder), **cfg.trajectory_params)
    except (TypeError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    return cfg


#: What a failed write raises: the file system's errors and sqlite's (a full disk, say).
_WRITE_ERRORS = (OSError, sqlite3.Error)


def _write_error(path: Any, exc: BaseException) -> UsageError:
    text = getattr(exc, 'strerror', None) or ' '.join(str(exc).split())
    return UsageError(f'{path}: writing failed ({text}); nothing was written')


def cmd_simulate(args: argparse.Namespace) -> int:
    """Run one controller, streaming its bag to disk and its metrics on the way."""
    cfg = _config(args, args.controller)
    scorer = StreamingScorer()  # one scorer for the printed table and the bag's report
    try:
        with BagRecorder(args.bag, controller=cfg.controller, metadata=cfg.describe(),
                         storage=args.storage, scorer=scorer) as bag:
            result = simulate(cfg, recorders=[scorer, bag])
    except BagError as exc:
        raise UsageError(str(exc)) from None
    except RunError as exc:
        raise UsageError(f'{args.bag}: {exc} (the bag is written, without a metrics report)')
    except ValueError as exc:  # a setting only the run's construction could check
        raise UsageError(str(exc)) from None
    except _WRITE_ERRORS as exc:
        raise _write_error(args.bag, exc) from None
    if args.json:
        print(_json_line(str(bag.path), result.metrics))
    else:
        print(format_table([(cfg.controller, result.metrics)]))
        for line in _incomplete_notes(cfg.controller, result.metrics):
            print(line)
        print(f'bag: {bag.path}  (simulated {result.trajectory.duration:g} s in '
              f'{result.wall_time:.2f} s, recording included)')
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    """Score every readable bag; report each bad one with its path; exit 2 if any failed."""
    scored, failed = [], []
    for name in args.bags:
        try:
            scored.append((name, score_arrays(*read_arrays(name))))
        except BagError as exc:
            failed.append(str(exc))
        except RunError as exc:
            failed.append(f'{name}: {exc}')
    if args.json:
        for name, m in scored:
            print(_json_line(name, m))
    elif scored:
        print(format_table(scored))
        for name, m in scored:
            for line in _incomplete_notes(name, m):
                print(line)
    for text in failed:
        print(f'{PROG}: error: {text}', file=sys.stderr)
    return 2 if failed else 0


def _move_into_place(tmp: Path, requested: Path | None, label: str) -> Path:
    """
    Rename the finished directory `tmp` onto its name, atomically; return that name.

    Without a requested name, the first of compare_<label>, compare_<label>_1, ... that is free
    at the moment of the rename: a concurrent compare that took a name first makes the rename
    fail (its directory is not empty), and the next name is tried.
    """
    if requested is not None:
        if os.path.lexists(requested):
            raise UsageError(f'output directory {requested} appeared while running; the '
                             f'results are kept in {tmp}')
        os.rename(tmp, requested)
        return requested
    k = 0
    while True:
        out = Path(f'compare_{label}' + (f'_{k}' if k else ''))
        k += 1
        if os.path.lexists(out):
            continue
        try:
            os.rename(tmp, out)
        except OSError as exc:
            if exc.errno in (errno.EEXIST, errno.ENOTEMPTY, errno.ENOTDIR):
                continue
            raise
        return out


def cmd_compare(args: argparse.Namespace) -> int:
    """Run every available controller on one setting; one table, bags and PNGs under --out."""
    from pneumatic_servo.experiment.plotting import plot_comparison, plot_run
    label = f'{args.cylinder}_zoh{args.zoh_ms}ms_{args.mass_kg:g}kg'
    requested = None
    if args.out is not None:
        try:
            requested = check_destination(args.out)
        except BagError as exc:
            raise UsageError(f'output directory {exc}') from None
    names = args.controllers.split(',') if args.controllers else list(available_controllers())
    configs = [_config(args, name) for name in names]
    parent = Path('.') if requested is None else requested.parent
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f'.compare_{label}.', suffix='.partial', dir=parent))
    except OSError as exc:
        raise UsageError(f'{requested or parent}: cannot write here ({exc.strerror}; nothing '
                         f'was written)') from None
    keep = False
    try:
        results, skipped = [], []
        for cfg in configs:
            try:
                results.append(simulate(cfg))
            except (ValueError, ConfigError) as exc:
                skipped.append(f'{cfg.controller}: skipped ({exc})')
        if not results:
            raise UsageError('no controller could run: ' + '; '.join(skipped))
        setting = (f'{args.cylinder.upper()} {args.trajectory}, ZOH {args.zoh_ms} ms, '
                   f'payload {args.mass_kg:g} kg')
        for r in results:
            write_run(tmp / r.config.controller, r.run, args.storage)
            plot_run(r.run, tmp / f'{r.config.controller}.png',
                     f'{r.config.controller.upper()} on the {setting}')
        plot_comparison([(r.config.controller, r.run) for r in results], tmp / 'compare.png',
                        f'{setting} (model {args.model_mass_kg:g} kg)')
        keep = True  # from here on the results are complete: never remove them
        out = _move_into_place(tmp, requested, label)
    except _WRITE_ERRORS as exc:
        raise _write_error(requested or parent, exc) from None
    finally:
        if not keep:
            shutil.rmtree(tmp, ignore_errors=True)
    print(f'{args.cylinder.upper()}, ZOH {args.zoh_ms} ms, payload {args.mass_kg:g} kg, '
          f'controller model {args.model_mass_kg:g} kg, seed {args.seed}, '
          f'estimator {args.estimator}, trajectory {args.trajectory}')
    print(format_table([(r.config.controller, r.metrics) for r in results]))
    for r in results:
        for line in _incomplete_notes(r.config.controller, r.metrics):
            print(line)
    for line in skipped:
        print(line)
    rtf = ', '.join(f'{r.config.controller} {r.trajectory.duration / r.wall_time:.3g}x'
                    for r in results)
    print(f'real-time factor: {rtf}')
    print(f'bags and figures: {out}/ (compare.png, <controller>.png, <controller>/ bags)')
    return 0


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


def _trajectory_param(text: str) -> tuple[str, Any]:
    name, sep, value = text.partition('=')
    try:
        parsed = yaml.safe_load(value) if sep else None
    except yaml.YAMLError:
        parsed = None
    if not sep or not name or parsed is None:
        raise argparse.ArgumentTypeError(f'{text!r} is not NAME=VALUE (SI units; a list as '
                                         f'[0.3, 0.4])')
    return name, parsed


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
    p.add_argument('--trajectory', default='multistep', choices=TRAJECTORIES,
                   help="reference trajectory (default: the cylinder's multistep)")
    p.add_argument('--trajectory-param', type=_trajectory_param, action='append', default=[],
                   metavar='NAME=VALUE',
                   help='set a trajectory parameter in SI units, e.g. duration=60 (repeatable)')
    p.add_argument('--storage', default=DEFAULT_STORAGE, choices=tuple(STORAGES),
                   help=f'bag storage (default {DEFAULT_STORAGE}; mcap opens in Foxglove and '
                        'PlotJuggler without ROS)')


def parser() -> argparse.ArgumentParser:
    """Return the argument parser of `pneumatic-servo`."""
    p = _Parser(prog=PROG, description=__doc__.strip().splitlines()[0])
    sub = p.add_subparsers(dest='command', required=True, parser_class=_Parser)
    text = 'run one controller, write a bag, print its metrics'
    s = sub.add_parser('simulate', help=text, description=text)
    _add_setting(s)
    s.add_argument('--controller', required=True, help='smc3, smc7, smci3, smci7 or dvmpc')
    s.add_argument('--bag', required=True, help='output bag directory (must not exist)')
    s.add_argument('--json', action='store_true', help='print the metrics as one JSON line')
    s.set_defaults(func=cmd_simulate)
    text = 'score bags with the thesis metrics'
    e = sub.add_parser('evaluate', help=text, description=text)
    e.add_argument('bags', nargs='+', metavar='BAG', help='bag directories')
    e.add_argument('--json', action='store_true', help='one JSON object per bag, per line')
    e.set_defaults(func=cmd_evaluate)
    text = 'run every controller: table, bags and figures'
    c = sub.add_parser('compare', help=text, description=text)
    _add_setting(c)
    c.add_argument('--controllers', default=None,
                   help='comma-separated subset (default: all available)')
    c.add_argument('--out', default=None,
                   help='output directory (must not exist; default compare_<setting>)')
    c.set_defaults(func=cmd_compare)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `pneumatic-servo` and `python -m pneumatic_servo`."""
    try:
        args = parser().parse_args(argv)
        return args.func(args)
    except UsageError as exc:
        print(f'{PROG}: error: {exc}', file=sys.stderr)
        return 2
    except ConfigError as exc:
        print(f'{PROG}: error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'{PROG}: interrupted; nothing of the unfinished run was kept', file=sys.stderr)
        return 130


def evaluate_main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `ros2 run pneumatic_servo evaluate BAG...`."""
    args = list(sys.argv[1:] if argv is None else argv)
    return main(['evaluate', *args])
