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
Validation of a cylinder file by replay (thesis 3.7): the model driven by recorded commands.

The plant of the cylinder file starts from the bag's first recorded state (position, both
pressures, at rest) and is driven by the recorded valve commands, open loop; its position and
pressures are compared with the recorded ones by the NRMSE fit
100 (1 - ||x - x_sim|| / ||x - mean(x)||) [%] (100 = perfect, 0 = no better than the mean),
and its friction law by R^2 (3.5.6) on the bag's sliding samples. Any bag of the interface
works: an excitation experiment or a closed-loop run.

Positions are read in the file's frame (y_a0 = dead_volume_a / area_a, which identification may
move): a bag that records the frame it was written in (`wire.bag.FRAME_KEY`) is shifted by the
difference; one that does not but presses the piston on an end stop is shifted so that the
stop reads the file's y_a0 (or y_b0); any other is read as recorded. `frame_offset` says which.
"""

from __future__ import annotations

from dataclasses import dataclass, replace as _replace
from pathlib import Path
from typing import Any

import numpy as np

from pneumatic_servo.experiment.identification import (
    BagData,
    friction_r2,
    sliding_data,
    stop_contacts,
)
from pneumatic_servo.model.params import CylinderParams
from pneumatic_servo.model.plant import Plant

#: The low-pass and slowest speed of the friction R^2, as `identify` uses them by default.
CUTOFF_HZ = 50.0
V_MIN = 0.005


@dataclass(frozen=True)
class Replay:
    """A bag and the model's replay of it: simulated y [m], pa, pb [Pa] per recorded sample."""

    bag: BagData
    y: np.ndarray
    pa: np.ndarray
    pb: np.ndarray


def replay(cylinder: CylinderParams, bag: BagData) -> Replay:
    """Drive the cylinder's plant (ideal sensors) with the bag's commands from its first state."""
    geo = cylinder.geometry
    plant = Plant(cylinder, sensors=False)
    y0 = min(max(float(bag.y[0]), geo.y_a0), geo.y_b0)
    p_low, p_high = 0.5 * cylinder.gas.p0, 1.5 * cylinder.ps
    first = plant.reset(y0, min(max(float(bag.pa[0]), p_low), p_high),
                        min(max(float(bag.pb[0]), p_low), p_high))
    ys, pas, pbs = [first.y], [first.pa], [first.pb]
    for u in bag.u[:-1].tolist():
        s = plant.step(tuple(u))
        ys.append(s.y)
        pas.append(s.pa)
        pbs.append(s.pb)
    return Replay(bag, np.array(ys), np.array(pas), np.array(pbs))


def nrmse_fit(measured: np.ndarray, simulated: np.ndarray) -> float:
    """Return the NRMSE fit [%] of a simulated signal to a measured one (-inf if constant)."""
    spread = np.linalg.norm(measured - measured.mean())
    if spread == 0.0:
        return float('-inf')
    return float(100.0 * (1.0 - np.linalg.norm(measured - simulated) / spread))


def frame_offset(cylinder: CylinderParams, bag: BagData) -> tuple[float, str]:
    """Return what to add to the bag's positions [m] to read them in the file's frame, and why."""
    geo = cylinder.geometry
    if bag.frame is not None:
        return geo.y_a0 - bag.frame, f'recorded frame y_a0 {bag.frame * 1e3:.2f} mm'
    at_a, at_b = stop_contacts(bag, cylinder)
    if at_a is not None:
        return geo.y_a0 - at_a, 'no frame recorded: estimated from the A-stop reading'
    if at_b is not None:
        return geo.y_b0 - at_b, 'no frame recorded: estimated from the B-stop reading'
    return 0.0, 'no frame recorded and no end-stop contact: read as recorded'


def validate(cylinder: CylinderParams, bag: BagData) -> tuple[dict[str, Any], Replay]:
    """Return the validation figures of one bag (JSON-ready) and the replay they came from."""
    offset, how = frame_offset(cylinder, bag)
    bag = _replace(bag, y=bag.y + offset)
    rep = replay(cylinder, bag)
    r2 = friction_r2(sliding_data([bag], cylinder, CUTOFF_HZ, V_MIN), cylinder.friction,
                     cylinder.mass)
    report = {
        'bag': bag.name, 'samples': int(bag.y.size), 'controller': bag.controller,
        'fit_y_pct': nrmse_fit(bag.y, rep.y), 'fit_pa_pct': nrmse_fit(bag.pa, rep.pa),
        'fit_pb_pct': nrmse_fit(bag.pb, rep.pb),
        'friction_r2_positive': r2['positive'], 'friction_r2_negative': r2['negative'],
        'frame_offset_mm': offset * 1e3, 'frame': how,
    }
    return report, rep


def plot_replay(rep: Replay, path: Path | str, title: str) -> Path:
    """Write measured against simulated position and pressures as a PNG (thesis Fig. 3.7.x)."""
    from matplotlib.figure import Figure
    bag = rep.bag
    fig = Figure(figsize=(9, 7))
    ax_y, ax_p = fig.subplots(2, 1, sharex=True)
    ax_y.plot(bag.t, bag.y * 1e3, 'b', lw=1.2, label='measured')
    ax_y.plot(bag.t, rep.y * 1e3, 'r--', lw=1, label='simulated')
    ax_y.set_ylabel('position (mm)')
    ax_y.set_title(title)
    ax_y.legend(loc='best')
    pressures = ((bag.pa, rep.pa, 'P_a', 'r'), (bag.pb, rep.pb, 'P_b', 'g'))
    for measured, simulated, name, color in pressures:
        ax_p.plot(bag.t, measured * 1e-3, color, lw=1.2, label=f'${name}$ measured')
        ax_p.plot(bag.t, simulated * 1e-3, 'k--', lw=0.8, label=f'${name}$ simulated')
    ax_p.set_ylabel('pressure (kPa abs)')
    ax_p.set_xlabel('time (s)')
    ax_p.legend(loc='best', fontsize='small')
    for ax in (ax_y, ax_p):
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return Path(path)
