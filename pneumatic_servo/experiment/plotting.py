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
Figures in the style of the thesis: position and reference, valve commands, pressures.

Matplotlib's object API, so no GUI backend is needed. This is an edge of the package, so
the units are the thesis's: mm, kPa absolute, s.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from matplotlib.figure import Figure
import numpy as np

from pneumatic_servo.record import Run


def _arrays(run: Run) -> dict[str, np.ndarray]:
    return {
        't': np.array([s.t for s in run.samples]),
        'y': np.array([s.y for s in run.samples]) * 1e3,
        'y_ref': np.array([r.y for r in run.references]) * 1e3,
        'pa': np.array([s.pa for s in run.samples]) * 1e-3,
        'pb': np.array([s.pb for s in run.samples]) * 1e-3,
        'u': np.array(run.commands, dtype=float).reshape(-1, 4),
    }


def plot_run(run: Run, path: Path | str, title: str) -> Path:
    """Write one run's figure (position, valve commands, chamber pressures) as a PNG."""
    d = _arrays(run)
    fig = Figure(figsize=(9, 8))
    ax_y, ax_u, ax_p = fig.subplots(3, 1, sharex=True, gridspec_kw={'height_ratios': [3, 2, 2]})
    ax_y.plot(d['t'], d['y_ref'], 'k--', lw=1, label='desired')
    ax_y.plot(d['t'], d['y'], 'b', lw=1.2, label='measured')
    ax_y.set_ylabel('position (mm)')
    ax_y.legend(loc='best')
    ax_y.set_title(title)
    for i in range(4):
        ax_u.step(d['t'], d['u'][:, i] * 0.8 + 1.2 * (3 - i), where='post', lw=0.8)
    ax_u.set_yticks([1.2 * (3 - i) + 0.4 for i in range(4)], ['V1', 'V2', 'V3', 'V4'])
    ax_u.set_ylabel('valve command')
    ax_p.plot(d['t'], d['pa'], 'r', lw=1, label='$P_a$')
    ax_p.plot(d['t'], d['pb'], 'g', lw=1, label='$P_b$')
    ax_p.set_ylabel('pressure (kPa abs)')
    ax_p.set_xlabel('time (s)')
    ax_p.legend(loc='best')
    for ax in (ax_y, ax_u, ax_p):
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return Path(path)


def plot_comparison(runs: Sequence[tuple[str, Run]], path: Path | str, title: str) -> Path:
    """Write the position responses of several runs over their common reference as a PNG."""
    fig = Figure(figsize=(9, 7))
    ax_y, ax_e = fig.subplots(2, 1, sharex=True, gridspec_kw={'height_ratios': [3, 2]})
    for k, (label, run) in enumerate(runs):
        d = _arrays(run)
        if k == 0:
            ax_y.plot(d['t'], d['y_ref'], 'k--', lw=1, label='desired')
        ax_y.plot(d['t'], d['y'], lw=1.1, label=label)
        ax_e.plot(d['t'], d['y'] - d['y_ref'], lw=0.9, label=label)
    ax_y.set_ylabel('position (mm)')
    ax_y.set_title(title)
    ax_y.legend(loc='best')
    ax_e.set_ylabel('error (mm)')
    ax_e.set_ylim(-5, 5)
    ax_e.set_xlabel('time (s)')
    for ax in (ax_y, ax_e):
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return Path(path)
