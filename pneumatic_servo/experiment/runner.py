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
import os
import time
from typing import Any, Sequence

from pneumatic_servo.control.registry import make_controller, runnable
from pneumatic_servo.experiment.evaluation import score_run, StreamingScorer
from pneumatic_servo.experiment.metrics import RunMetrics
from pneumatic_servo.experiment.trajectories import make_trajectory, Trajectory
from pneumatic_servo.hardware.mock import PlantHardware
from pneumatic_servo.loop.control_loop import ArrayReference, ControlLoop
from pneumatic_servo.loop.switching import ControllerCore
from pneumatic_servo.model.params import CylinderParams, CYLINDERS, load_cylinder
from pneumatic_servo.model.plant import Plant
from pneumatic_servo.progress import RunProgress
from pneumatic_servo.record import Recorder, Run

#: The zero-order hold's range [ms] (0 = none): the one home of it (CLI, nodes, runner).
ZOH_MS_RANGE = (0, 1000)
#: The masses' range [kg], open at 0: the payload and the controllers' model mass.
MASS_KG_RANGE = (1e-3, 100.0)  # kg; below a gram the plant's step (F/m) cannot run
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
            if not os.path.isfile(self.cylinder):   # False for a name the system refuses
                raise ValueError(f'cylinder = {self.cylinder!r} is neither a preset '
                                 f'({", ".join(CYLINDERS)}) nor an existing cylinder file')
            load_cylinder(self.cylinder)  # ConfigError naming the file, field, value and range
        names = runnable()
        if self.controller not in names:
            raise ValueError(f'controller = {self.controller!r} is unknown; choose one of '
                             f'{", ".join(names)}')
        low, high = ZOH_MS_RANGE
        if isinstance(self.zoh_ms, bool) or not isinstance(self.zoh_ms, int) or \
                not low <= self.zoh_ms <= high:
            raise ValueError(f'zoh_ms = {self.zoh_ms!r} must be an integer in [{low}, {high}] ms')
        for name in ('mass', 'model_mass'):
            value = getattr(self, name)
            if value is None:
                continue
            low, high = MASS_KG_RANGE
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    not math.isfinite(value) or not low < value <= high:
                raise ValueError(f'{name} = {value!r} kg is out of range ({low:g}, {high:g}]')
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
    """
    A finished run: its signals (None if recorders took them), metrics, wall time (s).

    The metrics are the thesis's (section 5.2.3); the wall time includes the recorders.
    """

    config: RunConfig
    run: Run | None
    trajectory: Trajectory
    wall_time: float
    metrics: RunMetrics


def build_plant(config: RunConfig, cylinder: CylinderParams | None = None,
                ) -> tuple[CylinderParams, Plant, Trajectory]:
    """Construct the cylinder, plant and trajectory of a validated configuration."""
    config.validate()
    cylinder = load_cylinder(config.cylinder) if cylinder is None else cylinder
    plant = Plant(cylinder, mass=config.mass, seed=config.seed, sensors=config.sensors)
    trajectory = make_trajectory(config.trajectory, cylinder, **config.trajectory_params)
    return cylinder, plant, trajectory


def resolved(config: RunConfig, cylinder: CylinderParams) -> RunConfig:
    """Return the configuration with the masses it leaves to the cylinder file filled in."""
    return replace(config, mass=cylinder.mass if config.mass is None else config.mass,
                   model_mass=cylinder.mass if config.model_mass is None else config.model_mass)


def build(config: RunConfig, cylinder: CylinderParams | None = None,
          plant_cylinder: CylinderParams | None = None,
          ) -> tuple[CylinderParams, Plant, Trajectory, Any]:
    """
    Construct the plant, trajectory and controller of a validated configuration.

    `cylinder` replaces the preset's parameters (a study of an unpublished value, say); the
    plant and a model-based controller's nominal model then both use it. `plant_cylinder`
    replaces the plant's alone (a Monte Carlo plant the controller's model does not know).
    """
    cylinder, plant, trajectory = build_plant(config, cylinder)
    if plant_cylinder is not None:
        _, plant, _ = build_plant(config, plant_cylinder)
    controller = make_controller(config.controller, cylinder, hold_ms=config.zoh_ms,
                                 model_mass=resolved(config, cylinder).model_mass,
                                 estimator=config.estimator,
                                 overrides=dict(config.gains) or None)
    return cylinder, plant, trajectory, controller


def simulate(config: RunConfig, cylinder: CylinderParams | None = None,
             recorders: Sequence[Recorder] | None = None,
             plant_cylinder: CylinderParams | None = None, progress: str = ''
             ) -> RunResult:
    """
    Run one closed-loop simulation over the trajectory's duration (see `build`).

    A `progress` label draws a bar of the simulated seconds on a terminal (`RunProgress`).

    Every sample goes to each of `recorders` (a bag written as it comes, say) and is scored on
    the way; without recorders the run is kept in memory as `RunResult.run` and scored at the
    end. Raises RunError (after closing the recorders) when the run cannot be scored.
    """
    cylinder, plant, trajectory, controller = build(config, cylinder, plant_cylinder)
    reference = ArrayReference(trajectory.sample_arrays(cylinder.dt))
    if recorders is None:  # in memory: scored at the end, vectorised, outside the wall time
        run: Run | None = Run(controller=controller.name,
                              metadata=resolved(config, cylinder).describe())
        scorer = None
        sinks: list[Recorder] = [run]
    else:  # scored on the way, by a StreamingScorer among the recorders if there is one
        run = None
        scorer = next((r for r in recorders if isinstance(r, StreamingScorer)), None)
        if scorer is None:
            scorer = StreamingScorer()
            recorders = [scorer, *recorders]
        sinks = list(recorders)
    if progress:
        sinks.append(RunProgress(len(reference) * cylinder.dt, round(1 / cylinder.dt),
                                 progress))
    controller.reset()
    loop = ControlLoop(PlantHardware(plant, trajectory.initial_position), reference,
                       ControllerCore(config, lambda _: controller, lambda _: 0, history=1),
                       sinks, dt=cylinder.dt, wants_truth=True)
    start = time.perf_counter()
    loop.run(len(reference))
    for sink in sinks:
        sink.close()
    wall = time.perf_counter() - start
    if run is not None:
        metrics = run.metrics = score_run(run)
    else:
        metrics = scorer.metrics
    return RunResult(config, run, trajectory, wall, metrics)
