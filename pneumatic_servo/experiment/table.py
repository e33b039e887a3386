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

"""The thesis's results table (5.2.3) as text, for the CLI and the metrics node."""

from __future__ import annotations

from typing import Any, Sequence

from pneumatic_servo.experiment.metrics import RunMetrics


def format_value(value: float | None, scale: float = 1.0, digits: int = 2) -> str:
    """Return a value scaled to its display unit with `digits` decimals, or 'N/A' for None."""
    return 'N/A' if value is None else f'{value * scale:.{digits}f}'


def _cells(m: RunMetrics, n_steps: int, field: str, scale: float) -> str:
    vals = [getattr(s, field) for s in m.steps] + [None] * (n_steps - len(m.steps))
    return ' '.join(f'{format_value(v, scale):>5}' for v in vals)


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
        v = format_value
        line = (f'{label:<{width}}  {v(m.rmse, 1e3):>6} {v(m.sps, 1, 1):>5} '
                f'{v(m.sse, 1e3):>5} {v(m.ts):>5} {v(m.os, 1e3):>5}')
        if n:
            line += (f' | {_cells(m, n, "sse", 1e3)} | {_cells(m, n, "ts", 1.0)}'
                     f' | {_cells(m, n, "os", 1e3)}')
        lines.append(line)
    return '\n'.join(lines)


def metrics_record(m: RunMetrics) -> dict[str, Any]:
    """Return a run's metrics as the CLI's --json and a study's table hold them (mm, s, 1/s)."""
    d = m.to_mm_dict()
    return {'rmse_mm': d['rmse_mm'], 'sps': d['sps'], 'sse_mm': d['sse_mm'], 'ts_s': d['ts_s'],
            'os_mm': d['os_mm'],
            'steps': [{k: s[k] for k in ('sse_mm', 'ts_s', 'os_mm', 'incomplete')}
                      for s in d['steps']]}
