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
The `pneumatic-servo` command: simulate, evaluate and compare controllers, identify, study, tune.

Units at this edge are the thesis's: flags in mm, ms and kg, tables in mm and s. Every error on
bad input is one line on stderr naming what is wrong, exit code 2, and nothing is written.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import errno
import json
import math
import os
from pathlib import Path
import secrets
import shutil
import sqlite3
import sys
from typing import Any, NoReturn, Sequence

import yaml

from pneumatic_servo.control.registry import available_controllers
from pneumatic_servo.errors import ConfigError, InputError, one_line
from pneumatic_servo.experiment.evaluation import score_arrays, StreamingScorer
from pneumatic_servo.experiment.gains import GainsFile, load_gains_file, mismatch
from pneumatic_servo.experiment.metrics import RunMetrics
from pneumatic_servo.experiment.runner import ESTIMATORS, resolved, RunConfig, simulate
from pneumatic_servo.experiment.table import format_table, format_value, metrics_record
from pneumatic_servo.experiment.trajectories import make_trajectory, TRAJECTORIES
from pneumatic_servo.model.params import (
    cylinder_file,
    cylinder_label,
    CYLINDERS,
    load_cylinder,
)
from pneumatic_servo.progress import Progress
from pneumatic_servo.record import RunError
from pneumatic_servo.resources import parse_yaml
from pneumatic_servo.wire.bag import (
    BagError,
    BagRecorder,
    Bounds,
    check_destination,
    check_writable,
    DEFAULT_STORAGE,
    read_arrays,
    STORAGES,
    STROKE_MARGIN,
    write_run,
)

PROG = 'pneumatic-servo'


class UsageError(InputError):
    """Bad input from the command line: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def _json(record: dict[str, Any]) -> str:
    """Return one JSON line; a non-finite number in it is a bug, raised, never printed."""
    return json.dumps(record, allow_nan=False)


def _json_line(bag: str, m: RunMetrics) -> str:
    return _json({'bag': bag, **metrics_record(m)})


def _incomplete_notes(label: str, m: RunMetrics) -> list[str]:
    if not m.steps:
        return [f'{label}: its reference holds no set-point step, so SSE, ts and OS are N/A '
                f'(they need a step trajectory, e.g. multistep or square)']
    return [f'{label}: step {i + 1} incomplete, its values N/A: {s.incomplete}'
            for i, s in enumerate(m.steps) if s.incomplete]


def _gains_file(args: argparse.Namespace) -> GainsFile | None:
    if getattr(args, 'gains', None) is None:
        return None
    if not isinstance(args.gains, GainsFile):
        args.gains_path, args.gains = args.gains, load_gains_file(args.gains)
    return args.gains


#: RunConfig fields whose flag is not their name (an error names both).
_FLAGS = {'mass': '--mass-kg', 'model_mass': '--model-mass-kg', 'zoh_ms': '--zoh-ms'}


def _config(args: argparse.Namespace, controller: str) -> RunConfig:
    file = _gains_file(args)
    gains = dict(file.gains) if file is not None and file.controller == controller else {}
    cfg = RunConfig(cylinder=args.cylinder, controller=controller, zoh_ms=args.zoh_ms,
                    mass=args.mass_kg, model_mass=args.model_mass_kg,
                    trajectory=args.trajectory, trajectory_params=dict(args.trajectory_param),
                    seed=args.seed, estimator=args.estimator, sensors=not args.no_sensors,
                    gains={**gains, **dict(args.gain)})
    try:
        cfg.validate()
        make_trajectory(cfg.trajectory, load_cylinder(cfg.cylinder), **cfg.trajectory_params)
    except (TypeError, ValueError) as exc:
        text = str(exc)
        flag = _FLAGS.get(text.split(' = ', 1)[0])
        raise UsageError(f'{flag}: {text}' if flag else text) from None
    why = mismatch(file, cfg.cylinder, cfg.zoh_ms) if gains else None
    if why:
        print(f'warning: --gains {args.gains_path}: {why}', file=sys.stderr)
    return cfg


#: What a failed write raises: the file system's errors and sqlite's (a full disk, say).
_WRITE_ERRORS = (OSError, sqlite3.Error)
#: Errors of a path's lookup itself (not of its content) that any command may meet first.
_PATH_ERRNOS = (errno.ENAMETOOLONG, errno.EACCES, errno.EPERM)


def _write_error(path: Any, exc: BaseException) -> UsageError:
    text = getattr(exc, 'strerror', None) or ' '.join(str(exc).split())
    return UsageError(f'{path}: writing failed ({text}); nothing was written')


def _compile_dvmpc(names: Sequence[str]) -> None:
    """Before a run with DVMPC: compile its kernels into numba's cache, said when it takes long."""
    if 'dvmpc' not in names:
        return
    from pneumatic_servo.kernels import ensure_compiled, Interrupted
    try:
        ensure_compiled(lambda text: print(f'{PROG}: {text}', file=sys.stderr, flush=True))
    except Interrupted:
        raise KeyboardInterrupt from None


def cmd_simulate(args: argparse.Namespace) -> int:
    """Run one controller, streaming its bag to disk and its metrics on the way."""
    file = _gains_file(args)
    if file is not None and file.controller != args.controller:
        raise UsageError(f'--gains {args.gains_path}: the file holds {file.controller} gains, '
                         f'--controller is {args.controller}')
    cfg = _config(args, args.controller)
    _compile_dvmpc([cfg.controller])
    scorer = StreamingScorer()  # one scorer for the printed table and the bag's report
    try:
        with BagRecorder(args.bag, controller=cfg.controller, metadata=cfg.describe(),
                         storage=args.storage, scorer=scorer) as bag:
            result = simulate(cfg, recorders=[scorer, bag], progress=cfg.controller)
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
        except InputError as exc:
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
    for text in failed:   # a line each (a newline in a bag's name too)
        print(f'{PROG}: error: {one_line(text)}', file=sys.stderr)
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
    names = args.controllers.split(',') if args.controllers else list(available_controllers())
    configs = [_config(args, name) for name in names]
    setting = resolved(configs[0], load_cylinder(configs[0].cylinder))
    cyl_label = cylinder_label(setting.cylinder)
    label = f'{cyl_label}_zoh{args.zoh_ms}ms_{setting.mass:g}kg'
    requested = None
    if args.out is not None:
        try:
            requested = check_destination(args.out)
        except BagError as exc:
            raise UsageError(f'output directory {exc}') from None
    parent = Path('.') if requested is None else requested.parent
    try:
        tmp = _partial(parent, f'compare_{label}')
        tmp.mkdir()
    except OSError as exc:
        raise UsageError(f'{requested or parent}: cannot write here ({exc.strerror}; nothing '
                         f'was written)') from None
    keep = False
    try:
        _compile_dvmpc(names)
        results, skipped = [], []
        for cfg in configs:
            try:
                results.append(simulate(cfg, progress=cfg.controller))
            except (ValueError, ConfigError) as exc:
                skipped.append(f'{cfg.controller}: skipped ({exc})')
        if not results:
            raise UsageError('no controller could run: ' + '; '.join(skipped))
        title = (f'{cyl_label.upper()} {args.trajectory}, ZOH {args.zoh_ms} ms, '
                 f'payload {setting.mass:g} kg')
        for r in results:
            write_run(tmp / r.config.controller, r.run, args.storage)
            plot_run(r.run, tmp / f'{r.config.controller}.png',
                     f'{r.config.controller.upper()} on the {title}')
        plot_comparison([(r.config.controller, r.run) for r in results], tmp / 'compare.png',
                        f'{title} (model {setting.model_mass:g} kg)')
        keep = True  # from here on the results are complete: never remove them
        out = _move_into_place(tmp, requested, label)
    except _WRITE_ERRORS as exc:
        raise _write_error(requested or parent, exc) from None
    finally:
        if not keep:
            shutil.rmtree(tmp, ignore_errors=True)
    print(f'{cyl_label.upper()}, ZOH {args.zoh_ms} ms, payload {setting.mass:g} kg, '
          f'controller model {setting.model_mass:g} kg, seed {args.seed}, '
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


def _new_path(path: Path, what: str) -> Path:
    """Return a path where a new `what` can go, or raise UsageError saying why not."""
    try:
        return check_destination(path)
    except BagError as exc:
        raise UsageError(f'{what} {exc}') from None


def _output_file(path: Path, flag: str) -> Path:
    """
    Return `path` if a file there can be written (created or replaced): checked before work.

    Its directory must exist and take a new file; the path itself may be absent or a regular
    file (a table resumed, a report regenerated), nothing else.
    """
    if os.path.lexists(path) and not path.is_file():
        raise UsageError(f'{flag} {path}: exists and is not a regular file (nothing was '
                         f'written)')
    if not path.parent.is_dir():
        raise UsageError(f'{flag} {path}: directory {path.parent} does not exist (nothing was '
                         f'written)')
    try:
        check_writable(path.parent, path)
    except BagError as exc:
        raise UsageError(f'{flag} {exc}') from None
    return path


def cmd_excite(args: argparse.Namespace) -> int:
    """Run one open-loop excitation experiment on the simulated plant and write its bag."""
    from pneumatic_servo.control.excitation import make_excitation, run_trajectory
    bag = _new_path(Path(args.bag), 'bag')
    kind = f'excite_{args.kind}'
    settings = dict(args.set)
    if kind == 'excite_random':
        settings.setdefault('seed', float(args.seed))
    base = RunConfig(cylinder=args.cylinder, mass=args.mass_kg, seed=args.seed,
                     sensors=not args.no_sensors)
    try:
        base.validate()
        cylinder = load_cylinder(base.cylinder)
        experiment = make_excitation(kind, cylinder, settings)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    geo = cylinder.geometry
    if kind == 'excite_endstop' and args.duration_s is not None:
        raise UsageError('--duration-s does not apply to endstop: its settings fix its '
                         f'length ({experiment.duration:g} s)')
    params, duration = run_trajectory(experiment, cylinder, args.duration_s)
    shortest = 2.0 * cylinder.dt   # a run of one sample has no time base to score
    if kind != 'excite_endstop' and not shortest <= duration <= 600.0:
        raise UsageError(f'--duration-s = {duration:g} is out of range [{shortest:g}, 600] s '
                         '(at least two sample periods)')
    cfg = replace(base, controller=kind, gains=settings, trajectory='multistep',
                  trajectory_params=params)
    result = simulate(cfg, progress=kind)
    try:
        write_run(bag, result.run, frame=geo.y_a0)
    except BagError as exc:
        raise UsageError(str(exc)) from None
    except _WRITE_ERRORS as exc:
        raise _write_error(bag, exc) from None
    ys = [s.y for s in result.run.samples]
    print(f'{kind} on {cylinder.name}: {duration:g} s, piston {min(ys) * 1e3:.1f} to '
          f'{max(ys) * 1e3:.1f} mm (stroke {geo.y_a0 * 1e3:.1f} to {geo.y_b0 * 1e3:.1f} mm)')
    print(f'bag: {bag}')
    return 0


def _read_bags(names: Sequence[str], base: Any = None,
               added_masses: Sequence[float] | None = None) -> list:
    """
    Read every bag before anything is computed; a bad one is a UsageError naming it.

    A sample beyond the end stops of the cylinder its bag names (see `wire.bag.read_run`), or
    with a `base` file beyond the base's stops by 10 mm and a tenth of its stroke (the dead
    volumes that place them are what identify estimates), or a pressure outside [0, 2 Ps], is
    refused. `added_masses` [kg]: one per bag.
    """
    from pneumatic_servo.experiment.identification import IdentificationError, read_bags
    bounds = None if base is None else \
        Bounds.of(base, STROKE_MARGIN + 0.1 * base.geometry.stroke)
    try:
        return read_bags(names, added_masses, bounds)
    except (BagError, IdentificationError) as exc:
        raise UsageError(str(exc)) from None


#: The range of `identify --added-mass-kg` [kg].
ADDED_MASS_KG_RANGE = (0.0, 1000.0)


class _AddedMass(argparse.Action):
    """`--added-mass-kg M BAG [BAG ...]`: the bags that follow carry M kg more (repeatable)."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        text, *bags = values
        low, high = ADDED_MASS_KG_RANGE
        try:
            mass = float(text)
        except ValueError:
            mass = math.nan
        if not low <= mass <= high:
            raise UsageError(f'--added-mass-kg = {text!r} is out of range [{low:g}, {high:g}] '
                             f'kg (a number, then the bags recorded with that mass added)')
        if not bags:
            raise UsageError(f'--added-mass-kg {text}: name the bags recorded with {text} kg '
                             f'added after it')
        named = list(getattr(namespace, self.dest) or [])   # never the shared default
        setattr(namespace, self.dest, named + [(bag, mass) for bag in bags])


def _partial(parent: Path, name: str, suffix: str = '') -> Path:
    """
    Return a new hidden path beside `parent / name` to write into before renaming it there.

    Created by the caller (mkdir, open 'x'), so it takes the umask's modes, which stay on the
    renamed result: mkdtemp's 0700 and mkstemp's 0600 would.
    """
    return parent / f'.{name}.{os.getpid()}.{secrets.token_hex(4)}.partial{suffix}'


def cmd_identify(args: argparse.Namespace) -> int:
    """Identify a cylinder from bags and write the complete cylinder file."""
    from pneumatic_servo.experiment import identification as idf
    out = _new_path(Path(args.out), 'cylinder file')
    if out.suffix not in ('.yaml', '.yml'):
        raise UsageError(f'--out {out}: a cylinder file must end in .yaml or .yml')
    base_file = cylinder_file(args.base)
    base = load_cylinder(base_file)
    nyquist = 0.5 / base.dt
    if not 0.0 < args.cutoff_hz < nyquist:
        raise UsageError(f'--cutoff-hz = {args.cutoff_hz:g} is out of range (0, {nyquist:g}) Hz '
                         f"(below the Nyquist frequency of the base file's dt)")
    named = [(bag, 0.0) for bag in args.bags] + list(args.added_mass)
    if not named:
        raise UsageError('identify: name at least one bag')
    groups = ['friction', 'valves'] if args.only is None else [args.only]
    if args.mass:
        if args.only == 'valves':
            raise UsageError('--mass comes from the friction fit: it cannot go with '
                             '--only valves')
        groups.append('mass')
    bags = _read_bags([b for b, _ in named], base, [m for _, m in named])
    try:
        result = idf.identify(bags, base, groups=groups, friction_model=args.friction,
                              cutoff_hz=args.cutoff_hz, strict=args.strict,
                              progress='identify')
        doc, result = idf.checked_document(base_file, base, result, args.name or out.stem)
        if args.strict and result.missing:
            m = result.missing[-1]
            raise idf.IdentificationError(f'{m.field} is not identified ({m.reason}); '
                                          f'nothing was written (--strict)')
    except idf.IdentificationError as exc:
        raise UsageError(str(exc)) from None
    frame = idf.frame_note(result, base)
    tmp = _partial(out.parent, out.stem, '.yaml')
    try:
        with open(tmp, 'x', encoding='utf-8') as f:
            f.write(f'# Cylinder identified by `{PROG} identify` from '
                    f'{", ".join(Path(b).name for b in result.bags)}; base {base_file}.\n')
            if frame:
                f.write(f'# {frame}.\n')
            yaml.safe_dump(doc, f, sort_keys=False, width=10_000, default_flow_style=None)
        os.replace(tmp, out)
    except _WRITE_ERRORS as exc:
        raise _write_error(out, exc) from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    for line in result.notes:
        print(line)
    print(f'{"parameter":<28} {"base":>12} {"identified":>12} {"std error":>10}  unit')
    for e in result.estimates:
        was = idf.field_value(base, e.field)
        was_text = '-' if was is None else f'{was:.5g}'
        print(f'{e.field:<28} {was_text:>12} {e.value:>12.5g} {e.std_error:>10.3g}  {e.unit}')
    r2 = ', '.join(f'{k} {v:.3f}' for k, v in result.r2.items())
    if r2:
        print(f'friction fit R^2: {r2}')
    if frame:
        print(frame)
    if result.missing:
        print(f'warning: {len(result.missing)} parameters not identified, the base '
              f"file's value kept:")
        print(f'  {"parameter":<26} {"kept":>12}  why not; what to record')
        for m in result.missing:
            was = idf.field_value(base, m.field)
            was_text = '-' if was is None else f'{was:.5g}'
            print(f'  {m.field:<26} {was_text:>12}  {m.reason}; record {m.record}')
    print(f'cylinder file: {out}')
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    """Replay bags with a cylinder file; print the fits and write the comparison figures."""
    from pneumatic_servo.experiment.validation import plot_replay, validate
    figures = _new_path(Path(args.figures), 'figure directory') if args.figures else None
    cylinder = load_cylinder(cylinder_file(args.cylinder))
    # each bag is checked against the cylinder that recorded it: it may be in another frame
    bags = _read_bags(args.bags)
    # A fit against a measurement that never moves is undefined (0/0): N/A, never inf or nan.
    results = []
    bar = Progress(len(bags), 'validate', unit=' bags')
    try:
        for bag in bags:
            report, rep = validate(cylinder, bag)
            results.append(({k: None if isinstance(v, float) and not math.isfinite(v) else v
                             for k, v in report.items()}, rep))
            bar.update()
    finally:
        bar.close()
    if figures is not None:
        try:
            figures.mkdir()
        except OSError as exc:
            raise _write_error(figures, exc) from None
        try:
            for k, (report, rep) in enumerate(results):
                plot_replay(rep, figures / f'{k:02d}_{Path(report["bag"]).name}.png',
                            f'{Path(report["bag"]).name}: measured and {cylinder.name} replay')
        except _WRITE_ERRORS as exc:
            raise _write_error(figures, exc) from None
    if args.json:
        for report, _ in results:
            print(_json(report))
        return 0
    print(f'{"bag":<30} {"fit y":>7} {"fit Pa":>7} {"fit Pb":>7} {"R2 +":>6} {"R2 -":>6}')
    print(f'{"":<30} {"[%]":>7} {"[%]":>7} {"[%]":>7} {"":>6} {"":>6}')
    for report, _ in results:
        fits = [format_value(report[k], 1.0, 1) for k in ('fit_y_pct', 'fit_pa_pct', 'fit_pb_pct')]
        r2 = [format_value(report[k], 1.0, 3)
              for k in ('friction_r2_positive', 'friction_r2_negative')]
        print(f'{Path(report["bag"]).name:<30} {fits[0]:>7} {fits[1]:>7} {fits[2]:>7} '
              f'{r2[0]:>6} {r2[1]:>6}')
    for report, _ in results:
        if report['frame_offset_mm'] or not report['frame'].startswith('recorded'):
            print(f'{Path(report["bag"]).name}: positions read {report["frame_offset_mm"]:+.2f} '
                  f'mm in the frame of {cylinder.name} ({report["frame"]})')
    if figures is not None:
        print(f'figures: {figures}/')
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
    for warning in spec.warnings:
        print(f'warning: {warning}', file=sys.stderr)
    table_path = _output_file(Path(args.table or f'{Path(args.spec).stem}.csv'), '--table')
    report = None if args.no_report else _output_file(
        Path(args.report or table_path.with_suffix('.md')), '--report')
    table = Table(table_path)
    bags = None
    if args.bags is not None:
        bags = Path(args.bags)
        if not bags.parent.is_dir():
            raise UsageError(f'--bags {bags}: directory {bags.parent} does not exist')
        if os.path.lexists(bags) and not bags.is_dir():
            raise UsageError(f'--bags {bags}: exists and is not a directory')
        try:
            check_writable(bags if bags.is_dir() else bags.parent)
        except BagError as exc:
            raise UsageError(f'--bags {exc}') from None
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
    if report is not None:
        _report(table, report, f'Study {spec.name}')
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    """Write the Markdown report (tables and figures) of a study table."""
    from pneumatic_servo.studies.table import Table
    path = Path(args.table)
    if path.is_dir():
        raise UsageError(f'table {path} is a directory, not a study table (a CSV file)')
    if not path.is_file():
        raise UsageError(f'table {path} does not exist' if not os.path.lexists(path) else
                         f'table {path} is not a regular file')
    out = _output_file(Path(args.out or path.with_suffix('.md')), '--out')
    _report(Table(path), out, f'Study {path.stem}')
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
    _new_path(out.with_name(out.stem + '.params.yaml'), 'ROS params file')
    base = _config(args, args.controller)
    tuning = load_tuning(args.tuning_config)
    space = search_space(tuning, base)
    label = cylinder_label(base.cylinder)
    if base.cylinder not in CYLINDERS:   # a file by its absolute path: resumes from anywhere
        base = replace(base, cylinder=str(Path(base.cylinder).resolve()))
    stem = f'tune_{base.controller}_{label}_zoh{base.zoh_ms}'
    storage = args.optuna_storage or f'sqlite:///{stem}.db'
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
        held = [(which, client.gather([client.submit(run_task, t, pure=False) for t in
                                       scenario_tasks(base, tuning.held_out,
                                                      tuning.perturbations, g, 'held out')]))
                for which, g in (('default + fixed' if base.gains else 'default',
                                  dict(base.gains)), ('tuned', best))]
    table = _held_out_table(held, objective)
    command = f'{PROG} ' + ' '.join(args.argv)
    gains = GainsFile(base.controller, base.cylinder, base.zoh_ms, best, command)
    n_done = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
    header = (f'{base.controller.upper()} gains tuned for the {label.upper()}, ZOH '
              f'{base.zoh_ms} ms ({base.trajectory}), by:\n  {command}\n'
              f'{n_done} trials ({args.sampler}); best tuning objective '
              f'{study.best_value:.3f}. Held-out scenarios ({tuning.held_out.describe()}):\n'
              f'{table}')
    write_gains_file(out, gains, f'tuned: {command}', header,
                     {g: f'fixed (--gain or --gains, not tuned): {command}' for g in base.gains
                      if g not in study.best_params})
    params = out.with_name(out.stem + '.params.yaml')
    write_params_file(params, gains)
    print(f'tuned {base.controller} on {label} ZOH {base.zoh_ms} ms: {ran} trials run '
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


def _finite(text: str) -> float:
    """Parse a finite float (an argparse type): nan and inf are not settings."""
    try:
        number = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text[:40]!r} is not a number') from None
    if not math.isfinite(number):
        raise argparse.ArgumentTypeError(f'{text[:40]!r} is not a finite number')
    return number


def _gain(text: str) -> tuple[str, float]:
    name, sep, value = text.partition('=')
    try:
        number = _finite(value)
    except argparse.ArgumentTypeError:
        number = None
    if not sep or not name or number is None:
        raise argparse.ArgumentTypeError(f'{text[:60]!r} is not NAME=VALUE with a finite number '
                                         f'in SI units')
    return name, number


def _trajectory_param(text: str) -> tuple[str, Any]:
    name, sep, value = text.partition('=')
    try:
        parsed = parse_yaml(value.encode('utf-8', 'surrogateescape'), '--trajectory-param') \
            if sep else None
    except ConfigError:
        parsed = None
    if not sep or not name or parsed is None:
        raise argparse.ArgumentTypeError(f'{text[:60]!r} is not NAME=VALUE (SI units; a list as '
                                         f'[0.3, 0.4])')
    return name, parsed


def _add_setting(p: argparse.ArgumentParser) -> None:
    p.add_argument('--cylinder', default='hfc',
                   help=f'cylinder preset ({", ".join(CYLINDERS)}) or the path of a cylinder '
                        f'file (default: hfc)')
    p.add_argument('--zoh-ms', type=_non_negative_int, default=0,
                   help='zero-order hold period of the controller in ms; 0 = none (default 0)')
    p.add_argument('--mass-kg', type=_finite, default=None,
                   help="simulated payload mass in kg (default: the cylinder file's mass)")
    p.add_argument('--model-mass-kg', type=_finite, default=None,
                   help="mass in the model-based controllers' model (default: the cylinder "
                        "file's mass, whatever --mass-kg says)")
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
    p.add_argument('--gains', default=None, metavar='FILE',
                   help='a gains file (e.g. config/tuned/*.yaml) for its controller; --gain '
                        'overrides it')


def _add_storage(p: argparse.ArgumentParser) -> None:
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
    _add_storage(s)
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
    _add_storage(c)
    c.add_argument('--controllers', default=None,
                   help='comma-separated subset (default: all available)')
    c.add_argument('--out', default=None,
                   help='output directory (must not exist; default compare_<setting>)')
    c.set_defaults(func=cmd_compare)
    x = sub.add_parser('excite', help='run an open-loop identification experiment, write a bag')
    x.add_argument('kind', choices=('random', 'push', 'endstop'),
                   help='random modes (3.5), slow pushes (static friction), or filling and '
                        'venting at the end stops (3.6)')
    x.add_argument('--cylinder', default='hfc',
                   help=f'cylinder preset ({", ".join(CYLINDERS)}) or a cylinder file path')
    x.add_argument('--mass-kg', type=_finite, default=None,
                   help="simulated payload mass in kg (default: the cylinder file's mass)")
    x.add_argument('--duration-s', type=_finite, default=None,
                   help='length of a random or push experiment in s (default 4 and 10)')
    x.add_argument('--seed', type=_non_negative_int, default=0,
                   help='seed of the sensor noise and of the random draws (default 0)')
    x.add_argument('--no-sensors', action='store_true',
                   help='ideal sensors: no quantization, noise or filter')
    x.add_argument('--set', type=_gain, action='append', default=[], metavar='NAME=VALUE',
                   help='override a setting of config/excitation.yaml in SI units, e.g. '
                        'hold=0.05 (repeatable)')
    x.add_argument('--bag', required=True, help='output bag directory (must not exist)')
    x.set_defaults(func=cmd_excite)
    i = sub.add_parser('identify', help='estimate a cylinder file from excitation bags')
    i.add_argument('bags', nargs='*', metavar='BAG',
                   help='bag directories of any origin (excite, a rig, another recorder)')
    i.add_argument('--added-mass-kg', nargs='+', action=_AddedMass, default=[],
                   dest='added_mass', metavar=('M', 'BAG'),
                   help='the bags after it were recorded with M kg added to the moving mass '
                        '(repeatable): two or more masses separate the mass from the '
                        'dP-dependent friction on equal areas')
    i.add_argument('--strict', action='store_true',
                   help='refuse (exit 2, nothing written) unless every parameter asked for '
                        "is identified; default: keep the base file's value and warn")
    i.add_argument('--base', required=True,
                   help='cylinder preset or file giving every value not identified')
    i.add_argument('--out', required=True, help='cylinder file to write (must not exist)')
    i.add_argument('--friction', default='hfc', choices=('hfc', 'classical'),
                   help='friction model: dP-dependent (3.5.3, default) or classical (3.5.2)')
    i.add_argument('--only', default=None, choices=('friction', 'valves'),
                   help='identify only the friction or only the valves and dead volumes')
    i.add_argument('--mass', action='store_true', help='identify the moving mass as well')
    i.add_argument('--cutoff-hz', type=_finite, default=50.0,
                   help='zero-phase low-pass of position and pressures for the friction fit '
                        '(default 50 Hz)')
    i.add_argument('--name', default=None, help="the file's cylinder name (default: its stem)")
    i.set_defaults(func=cmd_identify)
    v = sub.add_parser('validate', help='replay bags with a cylinder file: fits and figures')
    v.add_argument('cylinder', help='cylinder preset or file')
    v.add_argument('bags', nargs='+', metavar='BAG', help='bag directories')
    v.add_argument('--json', action='store_true', help='one JSON object per bag, per line')
    v.add_argument('--figures', default=None,
                   help='directory (must not exist) for one measured-vs-simulated PNG per bag')
    v.set_defaults(func=cmd_validate)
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
    t.add_argument('--out', required=True, help='gains file to write (must not exist)')
    t.add_argument('--trials', type=_positive_int, default=40,
                   help='complete trials the study should hold (default 40)')
    t.add_argument('--sampler', default='tpe', choices=('tpe', 'cmaes'),
                   help='Optuna sampler (default tpe)')
    t.add_argument('--optuna-storage', default=None,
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
    except InputError as exc:  # UsageError, ConfigError, BagError: the package's own refusals
        print(f'{PROG}: error: {one_line(exc)}', file=sys.stderr)
        return 2
    except OSError as exc:
        # a path the user named that the system cannot even look up (pathlib's checks raise
        # these where os.path's return False): an input's failure, from wherever it is met
        if exc.errno not in _PATH_ERRNOS or exc.filename is None:
            raise
        name = os.fsdecode(exc.filename)
        shown = name if len(name) <= 100 else f'{name[:60]}...{name[-20:]} ({len(name)} chars)'
        print(f'{PROG}: error: {shown}: {exc.strerror} (nothing was written)', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'{PROG}: interrupted; nothing of the unfinished run was kept', file=sys.stderr)
        return 130


def evaluate_main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `ros2 run pneumatic_servo evaluate BAG...`."""
    args = list(sys.argv[1:] if argv is None else argv)
    return main(['evaluate', *args])
