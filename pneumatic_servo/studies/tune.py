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
Automatic tuning of a controller's gains with Optuna, trials evaluated on Dask.

`config/tuning.yaml` holds the objective (a weighted sum of the thesis metrics, a penalty for
a failed or unstable run), the tuning and held-out scenario sets (payloads x seeds x
published and perturbed plants) and each gain's search range. `optimize` keeps `parallel`
trials in flight: each trial's scenarios are separate Dask tasks, and a trial is told to
Optuna when its last scenario ends. Optuna's storage (SQLite by default) makes a tuning
resumable: a study of the same name continues, and trials left running by an interrupted
session are marked failed.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence, TextIO

from pneumatic_servo.errors import ConfigError
from pneumatic_servo.experiment.gains import check_gains
from pneumatic_servo.experiment.runner import RunConfig
from pneumatic_servo.model.params import check_keys, load_yaml, read_quantity
from pneumatic_servo.progress import Progress
from pneumatic_servo.resources import config_path
from pneumatic_servo.studies.perturb import draw_factors, GROUPS, read_distribution
from pneumatic_servo.studies.spec import RunTask

SAMPLERS = ('tpe', 'cmaes')
SCALES = ('log', 'linear')
_OBJECTIVE = {'rmse': '1/mm', 'sse': '1/mm', 'sps': 's', 'ts_na': '1', 'penalty': '1'}
_SCENARIO_KEYS = ('mass_kg', 'seeds', 'mc_samples', 'mc_seed')


class MissingOptuna(RuntimeError):
    """Optuna is not installed: the `studies` extra is needed."""


def import_optuna() -> Any:
    """Import optuna, or raise MissingOptuna with the install command."""
    try:
        import optuna
    except ImportError:
        raise MissingOptuna("tuning needs Optuna: pip install 'pneumatic_servo[studies]'") \
            from None
    return optuna


@dataclass(frozen=True)
class Range:
    """The search range of one gain (SI), sampled on a log or a linear scale."""

    gain: str
    low: float
    high: float
    log: bool


@dataclass(frozen=True)
class Objective:
    """The weights of the per-run cost (see config/tuning.yaml)."""

    rmse: float
    sse: float
    sps: float
    ts_na: float
    penalty: float

    def cost(self, row: Mapping[str, Any]) -> float:
        """Return the cost of one run's table row; `penalty` if it failed or is unstable."""
        values = [row.get(k) for k in ('rmse_mm', 'sse_mm', 'sps')]
        if row.get('status') != 'ok' or any(v is None or not math.isfinite(v) for v in values):
            return self.penalty
        rmse, sse, sps = values
        na = sum(s.get('ts_s') is None for s in row.get('steps', []))
        return self.rmse * rmse + self.sse * sse + self.sps * sps + self.ts_na * na

    def score(self, rows: Sequence[Mapping[str, Any]]) -> float:
        """Return the mean cost over a scenario set."""
        return sum(self.cost(r) for r in rows) / len(rows)


@dataclass(frozen=True)
class Scenarios:
    """A scenario set: payload masses x seeds x plants (published + perturbed)."""

    mass_kg: tuple[float, ...]
    seeds: tuple[int, ...]
    mc_samples: int
    mc_seed: int

    def describe(self) -> str:
        """Return the set in words, for reports."""
        return (f'payloads {", ".join(f"{m:g}" for m in self.mass_kg)} kg x seeds '
                f'{", ".join(map(str, self.seeds))} x the published plant and '
                f'{self.mc_samples} perturbed (Monte Carlo seed {self.mc_seed})')


@dataclass(frozen=True)
class TuningConfig:
    """The validated config/tuning.yaml."""

    objective: Objective
    tuning: Scenarios
    held_out: Scenarios
    perturbations: dict[str, Any]
    space: dict[str, tuple[Range, ...]]


def _scenarios(doc: Mapping[str, Any], where: str, file: Path) -> Scenarios:
    node = check_keys(doc, where, _SCENARIO_KEYS, file)
    for key in _SCENARIO_KEYS:
        if key not in node:
            raise ConfigError(f'{file}: missing field {where}.{key}')
    masses, seeds = node['mass_kg'], node['seeds']
    if not isinstance(masses, list) or not masses or not all(
            isinstance(m, (int, float)) and not isinstance(m, bool) and 0 < m <= 100
            for m in masses):
        raise ConfigError(f'{file}: {where}.mass_kg = {masses!r} must be a non-empty list of '
                          f'masses in (0, 100] kg')
    if not isinstance(seeds, list) or not seeds or not all(
            isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds):
        raise ConfigError(f'{file}: {where}.seeds = {seeds!r} must be a non-empty list of '
                          f'integers >= 0')
    for key, high in (('mc_samples', 1000), ('mc_seed', 2**63 - 1)):
        v = node[key]
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= high:
            raise ConfigError(f'{file}: {where}.{key} = {v!r} must be an integer in '
                              f'[0, {high}]')
    return Scenarios(tuple(float(m) for m in masses), tuple(seeds), node['mc_samples'],
                     node['mc_seed'])


def _range(node: Any, where: str, file: Path) -> Range:
    keys = ('low', 'high', 'unit', 'scale', 'source')
    if not isinstance(node, Mapping) or sorted(node) != sorted(keys):
        raise ConfigError(f'{file}: {where} = {node!r} must be a mapping with exactly '
                          f'{", ".join(keys)}')
    if node['scale'] not in SCALES:
        raise ConfigError(f'{file}: {where}.scale = {node["scale"]!r} is unknown; choose one '
                          f'of {", ".join(SCALES)}')
    low, high = node['low'], node['high']
    ok = all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
             for v in (low, high)) and low < high and (node['scale'] == 'linear' or low > 0)
    if not ok:
        raise ConfigError(f'{file}: {where}: low = {low!r}, high = {high!r} must be finite '
                          f'numbers with low < high (and low > 0 on a log scale)')
    return Range(where.rsplit('.', 1)[1], float(low), float(high), node['scale'] == 'log')


def load_tuning(path: str | Path | None = None) -> TuningConfig:
    """Read and validate config/tuning.yaml (or `path`); ConfigError naming the field."""
    file = Path(path) if path is not None else config_path('tuning')
    doc = load_yaml(file)
    check_keys(doc, '', ('objective', 'scenarios', 'perturbations', 'space'), file)
    check_keys(doc, 'objective', tuple(_OBJECTIVE), file)
    weights = {k: read_quantity(doc, f'objective.{k}', unit, 0.0, 1e6, file)
               for k, unit in _OBJECTIVE.items()}
    check_keys(doc, 'scenarios', ('tuning', 'held_out'), file)
    perturbations = check_keys(doc, 'perturbations', GROUPS, file)
    dists = {g: read_distribution(v, f'{file}: perturbations.{g}')
             for g, v in perturbations.items()}
    space_doc = check_keys(doc, 'space', tuple(doc.get('space') or ()), file)
    space = {name: tuple(_range(v, f'space.{name}.{g}', file) for g, v in gains.items())
             for name, gains in space_doc.items()}
    return TuningConfig(Objective(**weights), _scenarios(doc, 'scenarios.tuning', file),
                        _scenarios(doc, 'scenarios.held_out', file), dists, space)


def search_space(tuning: TuningConfig, base: RunConfig) -> tuple[Range, ...]:
    """Return the controller's ranges after checking both bounds with its own loader."""
    space = tuning.space.get(base.controller)
    if not space:
        raise ConfigError(f'config/tuning.yaml: space has no ranges for {base.controller}; '
                          f'it has {", ".join(tuning.space)}')
    for r in space:
        for bound in (r.low, r.high):
            check_gains(base.controller, base.cylinder, base.zoh_ms, {r.gain: bound},
                        f'space.{base.controller}.{r.gain}')
    return space


def scenario_tasks(base: RunConfig, scenarios: Scenarios, perturbations: Mapping[str, Any],
                   gains: Mapping[str, float], label: str) -> list[RunTask]:
    """Return the runs of a scenario set for `gains` (the base setting's other fields kept)."""
    plants = [(-1, dict.fromkeys(GROUPS, 1.0))] + [
        (m, draw_factors(perturbations, scenarios.mc_seed, m))
        for m in range(scenarios.mc_samples)]
    return [RunTask(replace(base, mass=mass, seed=seed, gains=dict(gains)), label, m, f)
            for mass in scenarios.mass_kg for seed in scenarios.seeds for m, f in plants]


def make_sampler(name: str, seed: int) -> Any:
    """Return Optuna's TPE (constant liar, for parallel trials) or CMA-ES sampler, seeded."""
    optuna = import_optuna()
    if name == 'tpe':
        return optuna.samplers.TPESampler(seed=seed, constant_liar=True)
    if name == 'cmaes':
        return optuna.samplers.CmaEsSampler(seed=seed)
    raise ConfigError(f'sampler = {name!r} is unknown; choose one of {", ".join(SAMPLERS)}')


def open_study(storage: str | None, name: str, sampler: Any,
               setting: Mapping[str, Any]) -> Any:
    """
    Create or resume the Optuna study `name` in `storage` (an RDB URL, e.g. sqlite:///x.db).

    None keeps the study in memory (not resumable), for tests and one-off tunings.
    A resumed study must have been made for the same `setting` (controller, scenarios, ...);
    its trials left running by an interrupted session are marked failed. Hence one session
    per study at a time: a second session on a shared RDB would fail the first one's running
    trials; to spread one tuning over machines, give one session a cluster (`--scheduler`).
    """
    optuna = import_optuna()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(storage=storage, study_name=name, sampler=sampler,
                                direction='minimize', load_if_exists=True)
    stored = study.user_attrs.get('setting')
    if stored is None:
        study.set_user_attr('setting', dict(setting))
    elif stored != dict(setting):
        changed = sorted(k for k in set(stored) | set(setting)
                         if stored.get(k) != setting.get(k))
        raise ConfigError(f'storage {storage}: study {name!r} was made for another setting '
                          f'({", ".join(changed)} differ); give another --study-name')
    for trial in study.get_trials(deepcopy=False,
                                  states=(optuna.trial.TrialState.RUNNING,)):
        study.tell(trial.number, state=optuna.trial.TrialState.FAIL)
    return study


def optimize(study: Any, space: Sequence[Range], client: Any, n_trials: int, parallel: int,
             tasks: Callable[[dict[str, float]], list[Any]], evaluate: Callable[[Any], Any],
             score: Callable[[list[Any]], float], stream: TextIO | None = None) -> int:
    """
    Run trials until the study holds `n_trials` complete ones; return how many ran now.

    `tasks(gains)` gives a trial's scenario tasks, `evaluate(task)` runs one on a worker,
    `score(results)` gives the trial's objective. Up to `parallel` trials are in flight.
    """
    optuna = import_optuna()
    from pneumatic_servo.studies.execute import import_distributed
    distributed = import_distributed()
    complete = (optuna.trial.TrialState.COMPLETE,)
    todo = max(0, n_trials - len(study.get_trials(deepcopy=False, states=complete)))
    bar = Progress(todo, 'trials', stream)
    pending = distributed.as_completed()
    trials: dict[int, tuple[Any, list[Any]]] = {}
    owner: dict[str, int] = {}
    left: dict[int, int] = {}
    asked = 0

    def ask() -> None:
        nonlocal asked
        trial = study.ask()
        gains = {r.gain: trial.suggest_float(r.gain, r.low, r.high, log=r.log) for r in space}
        futures = [client.submit(evaluate, t, pure=False) for t in tasks(gains)]
        trials[trial.number] = (trial, futures)
        left[trial.number] = len(futures)
        for f in futures:
            owner[f.key] = trial.number
            pending.add(f)
        asked += 1

    for _ in range(min(parallel, todo)):
        ask()
    try:
        for future in pending:
            number = owner.pop(future.key)
            left[number] -= 1
            if left[number]:
                continue
            trial, futures = trials.pop(number)
            study.tell(trial, score([f.result() for f in futures]))
            bar.update()
            if asked < todo:
                ask()
    finally:
        bar.close()
        for trial, futures in trials.values():
            client.cancel(futures)
            study.tell(trial, state=optuna.trial.TrialState.FAIL)
    return todo
