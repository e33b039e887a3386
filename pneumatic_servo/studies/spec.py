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
Study specs: a YAML file of grids, each the product of its settings, expanded into runs.

A grid lists cylinders, controllers, holds (`zoh_ms`), payload masses (`mass_kg`), model
masses (`model_mass_kg`), trajectories and seeds (a scalar stands for a one-item list), and
optionally gains files (`gains`, each applying to its own controller) and a Monte Carlo block
(`monte_carlo: {samples, seed, <group>: distribution}`, groups as in `perturb.GROUPS`). Every
run's setting is validated by `RunConfig.validate`, so a spec is refused with the file, the
grid, the field, the value and the range before anything runs. Units as on the CLI: ms, kg.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from functools import lru_cache
import hashlib
import itertools
import json
from pathlib import Path
from typing import Any, Mapping, Sequence

from pneumatic_servo.errors import ConfigError, shown
from pneumatic_servo.experiment.gains import GainsFile, load_gains_file, mismatch
from pneumatic_servo.experiment.runner import resolved, RunConfig
from pneumatic_servo.model.params import cylinder_ref, CYLINDERS, load_cylinder
from pneumatic_servo.model.params import load_yaml
from pneumatic_servo.studies.perturb import (
    Distribution,
    draw_factors,
    GROUPS,
    read_distribution,
)

#: Grid fields -> (RunConfig field, default); each is a list in the spec (or one scalar).
AXES: dict[str, tuple[str, Any]] = {
    'cylinders': ('cylinder', 'hfc'),
    'controllers': ('controller', None),
    'zoh_ms': ('zoh_ms', 0),
    'mass_kg': ('mass', None),         # None: the cylinder file's mass
    'model_mass_kg': ('model_mass', None),
    'trajectories': ('trajectory', 'multistep'),
    'seeds': ('seed', 0),
}
#: The most Monte Carlo samples one grid may draw.
MAX_SAMPLES = 1_000_000
_GRID_KEYS = ('name', *AXES, 'gains', 'monte_carlo')


@dataclass(frozen=True)
class RunTask:
    """One run of a study: its validated setting and its plant's perturbation factors."""

    config: RunConfig
    grid: str
    mc_sample: int = -1                     # -1 = the published plant, no perturbation
    factors: dict[str, float] = field(default_factory=lambda: dict.fromkeys(GROUPS, 1.0))

    @property
    def run_id(self) -> str:
        """
        Return a stable id of the setting and the plant: the key a resumed study skips.

        A cylinder file counts by its content, not its path: a study folder that moved
        resumes, and an edited file runs again.
        """
        config = asdict(self.config)
        if self.config.cylinder not in CYLINDERS:
            file = Path(self.config.cylinder)
            config['cylinder'] = _content_id(file, file.stat().st_mtime_ns)
        key = json.dumps({'config': config, 'mc_sample': self.mc_sample,
                          'factors': self.factors}, sort_keys=True, default=str)
        return hashlib.sha1(key.encode()).hexdigest()[:16]


@lru_cache(maxsize=64)
def _content_id(file: Path, _mtime_ns: int) -> str:
    """Return a digest of a file's bytes (cached per path and modification time)."""
    return 'sha1:' + hashlib.sha1(file.read_bytes()).hexdigest()


@dataclass(frozen=True)
class StudySpec:
    """A validated study: its name and every run, in spec order."""

    name: str
    tasks: tuple[RunTask, ...]
    #: Gains files applied to a setting they were not made for (each said once).
    warnings: tuple[str, ...] = ()


def _as_list(value: Any, where: str) -> list[Any]:
    items = value if isinstance(value, list) else [value]
    if not items:
        raise ConfigError(f'{where} is empty; give at least one value')
    return items


def _gains_files(value: Any, base: Path, where: str,
                 extra: Sequence[GainsFile]) -> dict[str, GainsFile]:
    files = {g.controller: g for g in extra}
    for item in ([] if value is None else _as_list(value, where)):
        if not isinstance(item, str):
            raise ConfigError(f'{where}: {shown(item)} is not a path to a gains file')
        path = Path(item) if Path(item).is_absolute() else base / item
        g = load_gains_file(path)
        if g.controller in files:
            raise ConfigError(f'{where}: two gains files for {g.controller}')
        files[g.controller] = g
    return files


def _monte_carlo(doc: Any, where: str) -> tuple[int, int, dict[str, Distribution]]:
    if doc is None:
        return 0, 0, {}
    if not isinstance(doc, Mapping):
        raise ConfigError(f'{where} = {shown(doc)} must be a mapping {{samples, seed, <group>: '
                          f'distribution}}')
    unknown = sorted(str(k) for k in doc if k not in ('samples', 'seed', *GROUPS))
    if unknown:
        raise ConfigError(f'{where}: unknown key(s) {", ".join(unknown)}; allowed: samples, '
                          f'seed, {", ".join(GROUPS)}')
    for key, low, high in (('samples', 1, MAX_SAMPLES), ('seed', 0, 2**63 - 1)):
        if key not in doc:
            raise ConfigError(f'{where}: missing field {key} (an integer in [{low}, {high}]; '
                              f'the seed makes the perturbed plants repeatable)')
        value = doc.get(key)
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise ConfigError(f'{where}.{key} = {shown(value)} must be an integer in '
                              f'[{low}, {high}]')
    dists = {g: read_distribution(doc[g], f'{where}.{g}') for g in GROUPS if g in doc}
    if not dists:
        raise ConfigError(f'{where}: no perturbation; give at least one of {", ".join(GROUPS)}')
    return doc['samples'], doc['seed'], dists


def _grid_tasks(doc: Any, index: int, file: Path, extra_gains: Sequence[GainsFile],
                warnings: dict[str, None]) -> list[RunTask]:
    where = f'{file}: grids[{index}]'
    if not isinstance(doc, Mapping):
        raise ConfigError(f'{where} = {shown(doc)} must be a mapping')
    unknown = sorted(str(k) for k in doc if k not in _GRID_KEYS)
    if unknown:
        raise ConfigError(f'{where}: unknown key(s) {", ".join(unknown)}; allowed: '
                          f'{", ".join(_GRID_KEYS)}')
    if 'controllers' not in doc:
        raise ConfigError(f'{where}: missing field controllers')
    name = doc.get('name', f'grid{index}')
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(f'{where}.name = {shown(name)} must be a non-empty string')
    axes = {key: _as_list(doc.get(key, default), f'{where}.{key}')
            for key, (_, default) in AXES.items()}
    # a cylinder file's path, like a gains file's, is relative to the spec's folder
    axes['cylinders'] = [cylinder_ref(c, file.parent) if isinstance(c, str) and c else c
                         for c in axes['cylinders']]   # RunConfig.validate names a bad value
    gains = _gains_files(doc.get('gains'), file.parent, f'{where}.gains', extra_gains)
    samples, seed, dists = _monte_carlo(doc.get('monte_carlo'), f'{where}.monte_carlo')
    configs = []
    for values in itertools.product(*axes.values()):
        fields = {AXES[key][0]: v for key, v in zip(axes, values)}
        cfg = RunConfig(**fields)
        try:
            cfg.validate()
            cfg = resolved(cfg, load_cylinder(cfg.cylinder))   # the file's masses, explicit
        except ValueError as exc:
            raise ConfigError(f'{where}: {exc}') from None
        if cfg.controller in gains:
            g = gains[cfg.controller]
            cfg = replace(cfg, gains=dict(g.gains))
            why = mismatch(g, cfg.cylinder, cfg.zoh_ms)
            if why:
                warnings[f'{where}: {why}'] = None
        configs.append(cfg)
    if not dists:
        return [RunTask(cfg, name) for cfg in configs]
    plants = [(m, draw_factors(dists, seed, m)) for m in range(samples)]
    return [RunTask(cfg, name, m, f) for cfg in configs for m, f in plants]


def load_spec(path: str | Path, extra_gains: Sequence[GainsFile] = ()) -> StudySpec:
    """
    Read and validate a study spec; ConfigError naming the file, the field and the range.

    `extra_gains` (the CLI's `--gains`) apply to every grid, as if listed in each.
    """
    file = Path(path)
    doc = load_yaml(file)
    unknown = sorted(str(k) for k in doc if k not in ('name', 'grids'))
    if unknown:
        raise ConfigError(f'{file}: unknown key(s) {", ".join(unknown)} in top level; '
                          f'allowed: name, grids')
    name = doc.get('name', file.stem)
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(f'{file}: name = {shown(name)} must be a non-empty string')
    grids = doc.get('grids')
    if not isinstance(grids, list) or not grids:
        raise ConfigError(f'{file}: grids = {shown(grids)} must be a non-empty list of grids')
    warnings: dict[str, None] = {}   # ordered, each once
    tasks = [t for i, g in enumerate(grids)
             for t in _grid_tasks(g, i, file, extra_gains, warnings)]
    seen: dict[str, int] = {}
    for i, task in enumerate(tasks):
        if task.run_id in seen:
            raise ConfigError(f'{file}: run {i} ({task.grid}: {task.config.controller}, '
                              f'{task.config.cylinder}, ZOH {task.config.zoh_ms} ms) repeats '
                              f'run {seen[task.run_id]}; each setting may appear once')
        seen[task.run_id] = i
    return StudySpec(name, tuple(tasks), tuple(warnings))
