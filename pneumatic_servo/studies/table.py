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
A study's results table: one CSV row per finished run, appended and synced as each run ends.

CSV rather than Parquet: a row is appended (and fsynced) the moment its run ends, so an
interrupted study loses no finished run and resumes by skipping the run ids already in the
table; Parquet files cannot be appended to row by row. Units are the CLI's edge units (mm, s,
1/s); an empty cell is N/A. `steps` holds the per-step values as the CLI's `--json` prints
them. A torn last line (the process killed mid-write) is ignored on reading and rewritten.
"""

from __future__ import annotations

import csv
from importlib import metadata
import io
import json
import math
import os
from pathlib import Path
from typing import Any, Iterable, Mapping

from pneumatic_servo.errors import ConfigError, one_line
from pneumatic_servo.experiment.metrics import RunMetrics
from pneumatic_servo.experiment.table import metrics_record
from pneumatic_servo.studies.perturb import GROUPS

SETTING = ('run_id', 'grid', 'cylinder', 'controller', 'zoh_ms', 'mass_kg', 'model_mass_kg',
           'trajectory', 'seed', 'mc_sample', *(f'f_{g}' for g in GROUPS), 'gains')
METRICS = ('rmse_mm', 'sps', 'sse_mm', 'ts_s', 'os_mm', 'steps')
COLUMNS = (*SETTING, 'status', 'error', *METRICS, 'wall_time_s', 'version')
#: Columns read back as numbers: a setting's always has one, a result's may be empty (N/A,
#: or a run that failed); and as integers.
_SETTING_FLOATS = ('mass_kg', 'model_mass_kg', *(f'f_{g}' for g in GROUPS))
_FLOATS = ('rmse_mm', 'sps', 'sse_mm', 'ts_s', 'os_mm', 'wall_time_s')
_INTS = ('zoh_ms', 'seed', 'mc_sample')
#: The largest magnitude a number in a table may have: 1e9 mm is 1000 km, 1e9 s 30 years, so
#: no run gives one; a larger one (an edited table) would overflow the report's figure axes.
LIMIT = 1e9


def package_version() -> str:
    """Return the installed pneumatic_servo version (recorded in every row)."""
    try:
        return metadata.version('pneumatic_servo')
    except metadata.PackageNotFoundError:
        return 'unknown (not installed)'


def metric_cells(m: RunMetrics) -> dict[str, Any]:
    """Return the metric columns of a run, as the CLI's `--json` line gives them."""
    return metrics_record(m)


def _cell(value: Any) -> str:
    if value is None:
        return ''
    if isinstance(value, (list, dict)):
        return json.dumps(value, sort_keys=True)
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ''
    return str(value)


def _number(row: Mapping[str, str], key: str, required: bool = False) -> float | None:
    if row[key] == '':
        if required:
            raise ValueError(f'{key} is empty (every run has one)')
        return None
    value = float(row[key])
    if not math.isfinite(value):
        raise ValueError(f'{key} = {row[key][:40]!r} is not a finite number')
    if abs(value) > LIMIT:
        raise ValueError(f'{key} = {row[key][:40]} is outside [-{LIMIT:g}, {LIMIT:g}]')
    return value


def _parse(row: Mapping[str, Any]) -> dict[str, Any]:
    """Return a row with its numbers parsed; ValueError/KeyError/TypeError if it is not one."""
    if None in row or any(v is None for v in row.values()):   # csv's extra or missing cells
        cells = len(row) - 1 + len(row[None]) if None in row else \
            sum(v is not None for v in row.values())
        raise ValueError(f'{cells} cells where the header has {len(COLUMNS)}')
    for key, value in row.items():   # names become figure titles and file names
        if any(ord(c) < 32 or ord(c) == 127 for c in value):
            raise ValueError(f'{key} holds a control character')
    out: dict[str, Any] = dict(row)
    for key in _SETTING_FLOATS:
        out[key] = _number(row, key, required=True)
    for key in _FLOATS:
        out[key] = _number(row, key)
    for key in _INTS:
        out[key] = int(row[key])
    out['gains'] = json.loads(row['gains']) if row['gains'] else {}
    out['steps'] = json.loads(row['steps']) if row['steps'] else []
    if not isinstance(out['gains'], dict) or not isinstance(out['steps'], list):
        raise ValueError('gains must be a JSON object and steps a JSON list')
    return out


class Table:
    """The CSV file of a study: `done()` ids, `append(row)` synced at once, `rows()` parsed."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.parent.is_dir():
            raise ConfigError(f'table {self.path}: directory {self.path.parent} does not exist')
        if os.path.lexists(self.path) and not self.path.is_file():
            raise ConfigError(f'table {self.path}: not a regular file')
        self._repair()

    def _repair(self) -> None:
        """Check the header of an existing table and drop a torn last line."""
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        if not data:
            return
        header = data.split(b'\n', 1)[0].decode('utf-8', 'replace').rstrip('\r')
        if header != ','.join(COLUMNS):
            raise ConfigError(f'table {self.path}: its columns ({header[:80]}...) are not a '
                              f'study table of this version')
        if not data.endswith(b'\n'):
            with open(self.path, 'r+b') as f:
                f.truncate(data.rfind(b'\n') + 1)

    def rows(self) -> list[dict[str, Any]]:
        """Return every row, parsed (numbers as floats, N/A as None)."""
        if not self.path.exists() or not self.path.stat().st_size:
            return []
        line = 1
        try:
            with open(self.path, newline='', encoding='utf-8') as f:
                reader = csv.DictReader(f)
                rows = []
                for r in reader:
                    line = reader.line_num
                    rows.append(_parse(r))
                return rows
        except UnicodeDecodeError:
            raise ConfigError(f'table {self.path}: not UTF-8 text') from None
        except (csv.Error, ValueError, KeyError, TypeError) as exc:
            raise ConfigError(f'table {self.path}: line {line} is not a row of a study table '
                              f'({one_line(exc)[:120]})') from None

    def done(self) -> set[str]:
        """Return the run ids already recorded."""
        return {r['run_id'] for r in self.rows()}

    def append(self, rows: Iterable[Mapping[str, Any]]) -> None:
        """Append rows and fsync, writing the header first if the table is new."""
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator='\n')
        if not self.path.exists() or not self.path.stat().st_size:
            writer.writerow(COLUMNS)
        for row in rows:
            writer.writerow([_cell(row.get(c)) for c in COLUMNS])
        with open(self.path, 'a', encoding='utf-8', newline='') as f:
            f.write(buf.getvalue())
            f.flush()
            os.fsync(f.fileno())
