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
The headless runner: plant, trajectory and controller in lockstep at the sample rate.

No ROS: the same core objects the nodes wrap, stepped in one loop, deterministic for a seed.
At each sample k: the plant's sample k and the reference at t_k go to the controller, whose
command u_k the plant applies over [t_k, t_k + dt] to give sample k + 1. The ROS graph in
lockstep mode follows the same protocol, so both give the same run.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
import math
from pathlib import Path
import time
from typing import Any

from pneumatic_servo.control.registry import make_controller, runnable
from pneumatic_servo.experiment.evaluation import score_run
from pneumatic_servo.experiment.metrics import RunMetrics
from pneumatic_servo.experiment.trajectories import make_trajectory, Trajectory
from pneumatic_servo.model.params import CylinderParams, load_cylinder
from pneumatic_servo.model.plant import Plant
from pneumatic_servo.record import Run
from pneumatic_servo.signals import Reference

#: The cylinder presets (config/<name>.yaml); a path to a cylinder file is accepted beside them.
CYLINDERS = ('hfc', 'lfc')
ESTIMATORS = ('filtered', 'ideal')


@dataclass(frozen=True)
class RunConfig:
    """
    Everything that defines a simulated run (SI units; mass in kg, hold in ms).

    `cylinder` is a preset or a cylinder file's path; `mass` (the payload) and `model_mass`
    (the model-based controllers' mass) default, when None, to the cylinder file's mass.
    """

    cylinder: str = 'hfc'
    controller: str = 'smc3'
    zoh_ms: int = 0
    mass: float | None = None
    model_mass: float | None = None
    trajectory: str = 'multistep'
    trajectory_params: dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    estimator: str = 'filtered'
    sensors: bool = True
    #: Controller gain overrides in SI units (e.g. {'eps': 1e-3}), validated by the controller.
    gains: dict[str, float] = field(default_factory=dict)

    def validate(self) -> None:
        """Raise ValueError naming the first bad field, its value and the allowed values."""
        if not isinstance(self.cylinder, str) or not self.cylinder:
            raise ValueError(f'cylinder = {self.cylinder!r} must be one of '
                             f'{", ".join(CYLINDERS)} or the path of a cylinder file')
        if self.cylinder not in CYLINDERS:
            if not Path(self.cylinder).is_file():
                raise ValueError(f'cylinder = {self.cylinder!r} is neither a preset '
                                 f'({", ".join(CYLINDERS)}) nor an existing cylinder file')
            load_cylinder(self.cylinder)  # ConfigError naming the file, field, value and range
        names = runnable()
        if self.controller not in names:
            raise ValueError(f'controller = {self.controller!r} is unknown; choose one of '
                             f'{", ".join(names)}')
        if isinstance(self.zoh_ms, bool) or not isinstance(self.zoh_ms, int) or \
                not 0 <= self.zoh_ms <= 1000:
            raise ValueError(f'zoh_ms = {self.zoh_ms!r} must be an integer in [0, 1000] ms')
        for name in ('mass', 'model_mass'):
            value = getattr(self, name)
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    not math.isfinite(value) or not 0.0 < value <= 100.0:
                raise ValueError(f'{name} = {value!r} kg is out of range (0, 100]')
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f'seed = {self.seed!r} must be an integer >= 0')
        if self.estimator not in ESTIMATORS:
            raise ValueError(f'estimator = {self.estimator!r} is unknown; choose one of '
                             f'{", ".join(ESTIMATORS)}')

    def describe(self) -> dict[str, str]:
        """Return the configuration as strings, stored in the bag's metadata."""
        return {k: str(v) for k, v in asdict(self).items()}


@dataclass
class RunResult:
    """A finished run: the recorded signals, their metrics and the wall time it took (s)."""

    config: RunConfig
    run: Run
    trajectory: Trajectory
    wall_time: float

    @property
    def metrics(self) -> RunMetrics:
        """Return the thesis metrics of the run (section 5.2.3), which holds them."""
        return self.run.metrics


def resolved(config: RunConfig, cylinder: CylinderParams) -> RunConfig:
    """Return the configuration with the masses it leaves to the cylinder file filled in."""
    return replace(config, mass=cylinder.mass if config.mass is None else config.mass,
                   model_mass=cylinder.mass if config.model_mass is None else config.model_mass)


def build(config: RunConfig, cylinder: CylinderParams | None = None,
          ) -> tuple[CylinderParams, Plant, Trajectory, Any]:
    """
    Construct the plant, trajectory and controller of a validated configuration.

    `cylinder` replaces the preset's parameters (a study of an unpublished value, say); the
    plant and a model-based controller's nominal model then both use it.
    """
    config.validate()
    cylinder = load_cylinder(config.cylinder) if cylinder is None else cylinder
    plant = Plant(cylinder, mass=config.mass, seed=config.seed, sensors=config.sensors)
    trajectory = make_trajectory(config.trajectory, cylinder, **config.trajectory_params)
    controller = make_controller(config.controller, cylinder, hold_ms=config.zoh_ms,
                                 model_mass=resolved(config, cylinder).model_mass,
                                 estimator=config.estimator,
                                 overrides=dict(config.gains) or None)
    return cylinder, plant, trajectory, controller


def simulate(config: RunConfig, cylinder: CylinderParams | None = None) -> RunResult:
    """Run one closed-loop simulation over the trajectory's duration (see `build`)."""
    cylinder, plant, trajectory, controller = build(config, cylinder)
    _, y_ref, v_ref, a_ref = trajectory.sample_arrays(cylinder.dt)
    run = Run(controller=controller.name, metadata=resolved(config, cylinder).describe())
    samples, commands, refs = run.samples, run.commands, run.references
    truths, internals = run.truths, run.internals
    wants_truth = controller.needs_truth
    start = time.perf_counter()
    sample = plant.reset(trajectory.initial_position)
    controller.reset()
    for y_k, v_k, a_k in zip(y_ref.tolist(), v_ref.tolist(), a_ref.tolist(), strict=True):
        ref = Reference(sample.t, y_k, v_k, a_k)
        truth = plant.truth
        if wants_truth:
            controller.observe_truth(truth)
        u = controller.step(sample, ref)
        samples.append(sample)
        refs.append(ref)
        commands.append(u)
        truths.append(truth)
        internals.append(controller.internals())
        sample = plant.step(u)
    wall = time.perf_counter() - start
    run.metrics = score_run(run)
    return RunResult(config, run, trajectory, wall)
