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
The report of a study table: one Markdown file with the thesis's tables and the figures.

Tables (published plant only, averaged over seeds): per cylinder, payload, model mass and
trajectory, one row per controller and one column per hold, each cell RMSE [mm] / SPS [1/s]
/ SSE [mm] / ts [s] / OS [mm] as in the README's results (N/A when a run's value is N/A).
Figures beside the Markdown file: per-setting bars of SSE and SPS, the payload-mismatch
robustness (SSE against the payload), and the Monte Carlo distributions (box plots of SSE
and SPS per controller) with a table of their quantiles.
"""

from __future__ import annotations

from collections import defaultdict
import hashlib
from pathlib import Path
import re
from typing import Any, Iterable, Sequence

from matplotlib.figure import Figure
import numpy as np

from pneumatic_servo.control.registry import CONTROLLERS
from pneumatic_servo.model.params import cylinder_label

_METRICS = ('rmse_mm', 'sps', 'sse_mm', 'ts_s', 'os_mm')
_DIGITS = {'rmse_mm': 2, 'sps': 1, 'sse_mm': 2, 'ts_s': 2, 'os_mm': 2}


def _mean(values: Sequence[float | None]) -> float | None:
    return None if not values or any(v is None for v in values) else float(np.mean(values))


def _fmt(value: float | None, digits: int) -> str:
    return 'N/A' if value is None else f'{value:.{digits}f}'


def _cell(rows: Sequence[dict[str, Any]]) -> str:
    if not rows:
        return ''
    return ' / '.join(_fmt(_mean([r[m] for r in rows]), _DIGITS[m]) for m in _METRICS)


def _order(names: Iterable[str]) -> list[str]:
    names = set(names)
    return [c for c in CONTROLLERS if c in names] + sorted(names - set(CONTROLLERS))


def _slug(*parts: Any) -> str:
    """
    Return a figure's file name stem from a group's key (read from the table, so anything).

    Letters, digits, '-' and '_' only, at most 80 characters: a '/' or a NUL byte in a
    table's cylinder name must not leave the figures' directory or fail the save; a name
    that had to change gets a hash of the original, so that two groups never share a file.
    """
    raw = '_'.join(str(p).replace('.', 'p').replace(' ', '-') for p in parts)
    safe = re.sub(r'[^A-Za-z0-9_-]', '-', raw)[:80]
    if safe != raw:
        safe += '-' + hashlib.sha256(raw.encode('utf-8', 'surrogatepass')).hexdigest()[:8]
    return safe


def _save(fig: Figure, path: Path) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return path.name


def _bars(groups: dict[int, dict[str, list[dict]]], title: str, path: Path) -> str:
    """SSE and SPS per controller, one bar group per hold."""
    fig = Figure(figsize=(9, 3.5))
    holds = sorted(groups)
    names = _order({c for g in groups.values() for c in g})
    width = 0.8 / max(len(names), 1)
    for k, (metric, label) in enumerate((('sse_mm', 'SSE [mm]'), ('sps', 'SPS [1/s]'))):
        ax = fig.add_subplot(1, 2, k + 1)
        for j, name in enumerate(names):
            vals = [_mean([r[metric] for r in groups[h].get(name, [])]) for h in holds]
            x = np.arange(len(holds)) + j * width
            ax.bar(x, [np.nan if v is None else v for v in vals], width, label=name.upper())
        ax.set_xticks(np.arange(len(holds)) + 0.4 - width / 2,
                      [f'ZOH {h} ms' if h else 'no hold' for h in holds])
        ax.set_ylabel(label)
        ax.grid(axis='y', alpha=0.3)
    fig.axes[0].legend(fontsize='small')
    fig.suptitle(title)
    return _save(fig, path)


def _cylinder(cylinder: str) -> str:
    """Return how a table names a cylinder: the preset, or a file's stem, in capitals."""
    return cylinder_label(cylinder).upper()


def _mismatch(series: dict[str, dict[float, list[dict]]], title: str, path: Path) -> str:
    """SSE against the payload mass, one line per controller."""
    fig = Figure(figsize=(6, 3.5))
    ax = fig.add_subplot(1, 1, 1)
    for name in _order(series):
        masses = sorted(series[name])
        sse = [_mean([r['sse_mm'] for r in series[name][m]]) for m in masses]
        ax.plot(masses, [np.nan if v is None else v for v in sse], 'o-', label=name.upper())
    ax.set_xlabel('payload [kg]')
    ax.set_ylabel('SSE [mm]')
    ax.grid(alpha=0.3)
    ax.legend(fontsize='small')
    ax.set_title(title, fontsize='medium')
    return _save(fig, path)


def _boxes(by_controller: dict[str, list[dict]], title: str, path: Path) -> str:
    """Box plots of SSE and SPS per controller over the perturbed plants."""
    fig = Figure(figsize=(9, 3.5))
    names = _order(by_controller)
    for k, (metric, label) in enumerate((('sse_mm', 'SSE [mm]'), ('sps', 'SPS [1/s]'))):
        ax = fig.add_subplot(1, 2, k + 1)
        data = [[r[metric] for r in by_controller[n] if r[metric] is not None] for n in names]
        ax.boxplot([d if d else [np.nan] for d in data])
        ax.set_xticks(range(1, len(names) + 1), [n.upper() for n in names])
        ax.set_ylabel(label)
        ax.grid(axis='y', alpha=0.3)
    fig.suptitle(title)
    return _save(fig, path)


def _quantiles(values: list[float]) -> str:
    if not values:
        return 'N/A | N/A | N/A'
    q = np.quantile(values, [0.1, 0.5, 0.9])
    return ' | '.join(f'{v:.2f}' for v in q)


def write_report(rows: Sequence[dict[str, Any]], path: str | Path, title: str) -> Path:
    """Write the Markdown report of `rows` (a table's parsed rows) and its PNGs; return path."""
    out = Path(path)
    fig_dir = out.parent / (out.stem + '_figures')
    fig_dir.mkdir(exist_ok=True)
    ok = [r for r in rows if r['status'] == 'ok']
    failed = [r for r in rows if r['status'] != 'ok']
    lines = [f'# {title}', '',
             f'{len(rows)} runs ({len(failed)} failed), package versions '
             f'{", ".join(sorted({r["version"] for r in rows}))}. Cells: RMSE [mm] / SPS [1/s] '
             f'/ SSE [mm] / ts [s] / OS [mm], averages over the steps (and the seeds); N/A: '
             f'some step never settles within 1 mm, or a value is N/A in some run.', '']
    nominal = [r for r in ok if r['mc_sample'] < 0]
    tables: dict[tuple, dict[int, dict[str, list[dict]]]] = defaultdict(
        lambda: defaultdict(lambda: defaultdict(list)))
    for r in nominal:
        key = (r['cylinder'], r['mass_kg'], r['model_mass_kg'], r['trajectory'],
               gains_text(r))
        tables[key][r['zoh_ms']][r['controller']].append(r)
    for key in sorted(tables, key=str):
        cylinder, mass, model, trajectory, gains = key
        groups = tables[key]
        holds = sorted(groups)
        head = (f'## {_cylinder(cylinder)}, {trajectory}, payload {mass:g} kg, model '
                f'{model:g} kg' + (f', gains {gains}' if gains else ''))
        lines += [head, '',
                  '| controller | ' + ' | '.join(f'ZOH {h} ms' if h else 'no hold'
                                                 for h in holds) + ' |',
                  '|---|' + '---|' * len(holds)]
        for name in _order({c for g in groups.values() for c in g}):
            lines.append(f'| {name.upper()} | ' + ' | '.join(
                _cell(groups[h].get(name, [])) for h in holds) + ' |')
        fig = _bars(groups, head[3:], fig_dir / (_slug('bars', *key[:4]) + '.png'))
        lines += ['', f'![SSE and SPS]({fig_dir.name}/{fig})', '']
    lines += _mismatch_section(nominal, fig_dir)
    lines += _monte_carlo_section([r for r in ok if r['mc_sample'] >= 0], fig_dir)
    if failed:
        lines += ['## Failed runs', '']
        lines += [f'- {r["grid"]}: {r["controller"]} on the {_cylinder(r["cylinder"])}, ZOH '
                  f'{r["zoh_ms"]} ms, {r["mass_kg"]:g} kg: {r["error"]}' for r in failed]
        lines.append('')
    out.write_text('\n'.join(lines))
    return out


def gains_text(row: dict[str, Any]) -> str:
    """Return a row's gain overrides as short text ('' for the published gains)."""
    return ', '.join(f'{k}={v:.4g}' for k, v in sorted(row['gains'].items()))


def _mismatch_section(nominal: Sequence[dict], fig_dir: Path) -> list[str]:
    series: dict[tuple, dict[str, dict[float, list[dict]]]] = defaultdict(
        lambda: defaultdict(lambda: defaultdict(list)))
    for r in nominal:
        key = (r['cylinder'], r['zoh_ms'], r['model_mass_kg'], r['trajectory'])
        series[key][r['controller']][r['mass_kg']].append(r)
    lines: list[str] = []
    for key in sorted(series, key=str):
        masses = sorted({m for c in series[key].values() for m in c})
        if len(masses) < 2:
            continue
        cylinder, hold, model, trajectory = key
        title = (f'Payload mismatch: {_cylinder(cylinder)}, ZOH {hold} ms, model {model:g} kg, '
                 f'{trajectory}')
        lines += [f'## {title}', '', '| controller | ' + ' | '.join(
            f'{m:g} kg' for m in masses) + ' |', '|---|' + '---|' * len(masses)]
        for name in _order(series[key]):
            lines.append(f'| {name.upper()} | ' + ' | '.join(
                _cell(series[key][name].get(m, [])) for m in masses) + ' |')
        fig = _mismatch(series[key], title, fig_dir / (_slug('mismatch', *key) + '.png'))
        lines += ['', f'![SSE against the payload]({fig_dir.name}/{fig})', '']
    return lines


def _monte_carlo_section(perturbed: Sequence[dict], fig_dir: Path) -> list[str]:
    groups: dict[tuple, dict[str, list[dict]]] = defaultdict(lambda: defaultdict(list))
    for r in perturbed:
        key = (r['grid'], r['cylinder'], r['zoh_ms'], r['mass_kg'], r['trajectory'])
        groups[key][r['controller']].append(r)
    lines: list[str] = []
    for key in sorted(groups, key=str):
        grid, cylinder, hold, mass, trajectory = key
        title = (f'Monte Carlo ({grid}): {_cylinder(cylinder)}, ZOH {hold} ms, payload '
                 f'{mass:g} kg, {trajectory}')
        lines += [f'## {title}', '',
                  '| controller | plants | SSE p10 | p50 | p90 [mm] | SPS p10 | p50 | '
                  'p90 [1/s] | ts N/A |', '|---|---|---|---|---|---|---|---|---|']
        for name in _order(groups[key]):
            rs = groups[key][name]
            sse = [r['sse_mm'] for r in rs if r['sse_mm'] is not None]
            sps = [r['sps'] for r in rs if r['sps'] is not None]
            na = sum(r['ts_s'] is None for r in rs)
            lines.append(f'| {name.upper()} | {len(rs)} | {_quantiles(sse)} | '
                         f'{_quantiles(sps)} | {na}/{len(rs)} |')
        fig = _boxes(groups[key], title, fig_dir / (_slug('mc', *key) + '.png'))
        lines += ['', f'![SSE and SPS over the perturbed plants]({fig_dir.name}/{fig})', '']
    return lines
