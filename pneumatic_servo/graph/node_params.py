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
Each node's parameters (specs) and the configuration they build, validated as a whole.

One source: the defaults are those of the headless runner's `RunConfig` (which the CLI uses
too) and of the gain files `config/controllers.yaml` / `config/dvmpc.yaml`; the validators are
the core's own (`RunConfig.validate`, `make_controller`, `make_trajectory`), so a value the CLI
refuses is refused by a node with the same words.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Callable, Mapping, Sequence

import yaml

from pneumatic_servo.control.registry import gain_table, make_controller, runnable
from pneumatic_servo.experiment.runner import (
    ESTIMATORS,
    MASS_KG_RANGE,
    resolved,
    RunConfig,
    ZOH_MS_RANGE,
)
from pneumatic_servo.experiment.trajectories import make_trajectory, TRAJECTORIES, Trajectory
from pneumatic_servo.graph.params import _one_line, ParamError, ParamSpec
from pneumatic_servo.hardware.config import SAFE_STATES
from pneumatic_servo.model.params import CYLINDERS, load_cylinder

# --------------------------------------------------------------------------------------------
# Defaults shared with the runner and CLI
# --------------------------------------------------------------------------------------------

DEFAULTS = RunConfig()

#: ROS parameter name -> RunConfig field, for the parameters that define a simulated run.
RUN_FIELDS = {
    'cylinder': 'cylinder',
    'controller': 'controller',
    'zoh_ms': 'zoh_ms',
    'mass_kg': 'mass',
    'model_mass_kg': 'model_mass',
    'trajectory': 'trajectory',
    'trajectory_params': 'trajectory_params',
    'seed': 'seed',
    'estimator': 'estimator',
    'sensors': 'sensors',
}

SAFE_STATE_NAMES = tuple(SAFE_STATES)


def _cylinder_spec() -> ParamSpec:
    return ParamSpec('cylinder', DEFAULTS.cylinder,
                     'Cylinder: a preset (config/<name>.yaml) or the path of a cylinder file',
                     read_only=True,
                     range_note=f'one of {", ".join(CYLINDERS)} or a cylinder file path')


#: What a mass parameter of 0 means; any other value in MASS_KG_RANGE is used as given.
_FILE_MASS_NOTE = (f"0 = the cylinder file's cylinder.mass, else ({MASS_KG_RANGE[0]:g}, "
                   f'{MASS_KG_RANGE[1]:g}] kg')


def mass_or_file(value: Any) -> float | None:
    """Return a mass parameter [kg] as the RunConfig field: None (the file's mass) for 0."""
    return None if float(value) == 0.0 else float(value)


def _safe_state_spec(default: str = 'hold') -> ParamSpec:
    return ParamSpec('safe_state', default,
                     'Valve state on shutdown, Ctrl-C or error: hold = all de-energised '
                     '(both chambers sealed), vent = V2 and V4 open (both chambers exhausted)',
                     choices=SAFE_STATE_NAMES)


def _loop_specs() -> list[ParamSpec]:
    """Return the parameters of a hardware node's control loop (plant and daq)."""
    return [
        ParamSpec('max_command_age_ms', 2,
                  'Distributed form: a command answering a sample older than this is stale '
                  '(dropped, counted) and the last command is held', unit='ms', low=0,
                  high=1000),
        ParamSpec('loop_priority', 50,
                  'SCHED_FIFO priority of the control loop thread (1-99; 50 as the '
                  'thread_priority of ros2_control); 0 = normal scheduling. Needs root or '
                  'CAP_SYS_NICE; if refused the loop runs at normal priority and the status '
                  'says why',
                  read_only=True, low=0, high=99),
        ParamSpec('loop_cpu', -1,
                  'CPU the control loop is pinned to (its process, in the rig and real-time '
                  'simulation); -1 = not pinned. If refused the status says why',
                  read_only=True, low=-1, high=1023),
        ParamSpec('autostart', True,
                  'Managed (lifecycle) node: configure and activate at start (the loop then '
                  'starts once the graph is connected); false = stay unconfigured until `ros2 '
                  'lifecycle set` (the outputs stay in the safe state)', read_only=True),
    ]


def format_trajectory_params(params: Mapping[str, Any]) -> str:
    """Write trajectory parameters as the one-line YAML mapping the parameter holds."""
    if not params:
        return ''
    return yaml.safe_dump(dict(params), default_flow_style=True, width=10_000).strip()


def parse_trajectory_params(text: str) -> dict[str, Any]:
    """Read the `trajectory_params` string: '' or a YAML mapping such as '{amplitude: 0.05}'."""
    if not text.strip():
        return {}
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ParamError(f'trajectory_params = {text!r} is not YAML ({_one_line(exc)})') from None
    if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
        raise ParamError(f'trajectory_params = {text!r} must be a YAML mapping of parameter '
                         f"names to values, e.g. '{{amplitude: 0.05, frequency_hz: 1.0}}'")
    return {k: tuple(v) if isinstance(v, list) else v for k, v in value.items()}


def _trajectory_specs(read_only: bool) -> list[ParamSpec]:
    return [
        ParamSpec('trajectory', DEFAULTS.trajectory, 'Reference trajectory kind',
                  read_only=read_only, choices=TRAJECTORIES),
        ParamSpec('trajectory_params', format_trajectory_params(DEFAULTS.trajectory_params),
                  "The trajectory's parameters as a YAML mapping in SI units (m, s, Hz), "
                  "e.g. '{amplitude: 0.05, frequency_hz: 1.0}'; empty = the cylinder's "
                  'defaults', read_only=read_only),
    ]


# --------------------------------------------------------------------------------------------
# controller node
# --------------------------------------------------------------------------------------------

def gain_specs(cylinder: str = DEFAULTS.cylinder,
               hold_ms: int = DEFAULTS.zoh_ms) -> list[ParamSpec]:
    """
    Return a `<controller>.<gain>` parameter for every setting of every runnable controller.

    Each derives from the controller's own table (`control.registry.gain_table`): default (the
    gain file's; DVMPC: the published table of this cylinder and hold), unit and range. The
    controller's loader checks the exact (open) bounds and cross-gain rules when a change is
    proposed. A gain left at its default follows the gain file.
    """
    cyl = load_cylinder(cylinder)
    specs = []
    for name in runnable():
        for g in gain_table(name, cyl, hold_ms):
            value = g.default
            if isinstance(value, float) or (isinstance(value, int)
                                            and not isinstance(value, bool)):
                value = value if isinstance(value, int) else float(value)
            specs.append(ParamSpec(
                f'{name}.{g.name}', value, f'{name.upper()} gain {g.name}',
                unit=g.unit if g.unit != '1' else '', choices=g.choices,
                low=g.low, high=g.high, low_open=g.low_open, high_open=g.high_open))
    return specs


@dataclass(frozen=True)
class ControllerConfig:
    """What the controller node runs: controller, hold, model mass, estimator and all gains."""

    cylinder: str
    controller: str
    zoh_ms: int
    model_mass: float
    estimator: str
    warmup_ms: int
    safe_state: str
    gains: dict[str, dict[str, Any]] = field(default_factory=dict)
    explicit: frozenset[str] = frozenset()

    def overrides(self) -> dict[str, Any]:
        """
        Return the selected controller's gains that differ from the gain file, as overrides.

        A gain left at its default follows the gain file, so that DVMPC takes the published
        weights of the current zoh_ms (its table depends on the hold) unless one is set.
        """
        return {g: v for g, v in self.gains.get(self.controller, {}).items()
                if f'{self.controller}.{g}' in self.explicit}


def controller_specs(cylinder: str = DEFAULTS.cylinder,
                     zoh_ms: int = DEFAULTS.zoh_ms) -> list[ParamSpec]:
    """Parameters of the `controller` node; gain defaults may depend on cylinder and hold."""
    return [
        _cylinder_spec(),
        ParamSpec('controller', DEFAULTS.controller,
                  'Control law, or an open-loop identification experiment (excite_*); a change '
                  'takes effect at the next sample, bumplessly', choices=runnable()),
        ParamSpec('zoh_ms', DEFAULTS.zoh_ms,
                  'Zero-order hold of the command, 0 = recompute every sample', unit='ms',
                  low=ZOH_MS_RANGE[0], high=ZOH_MS_RANGE[1]),
        ParamSpec('model_mass_kg', 0.0,
                  "Moving mass in the model-based controllers' model", unit='kg',
                  low=0.0, high=MASS_KG_RANGE[1], range_note=_FILE_MASS_NOTE),
        ParamSpec('estimator', DEFAULTS.estimator,
                  "Velocity/acceleration estimator: filtered encoder, or ideal (the plant's "
                  'truth topic, simulation diagnosis only)', read_only=True, choices=ESTIMATORS),
        ParamSpec('warmup_ms', 100,
                  'History a newly selected controller observes before it takes over (its '
                  'estimator settles; see switching.py)', unit='ms', low=0, high=10_000),
        _safe_state_spec(),
    ] + gain_specs(cylinder, zoh_ms)


Builder = Callable[[Mapping[str, Any]], ControllerConfig]


def controller_builder(specs: Sequence[ParamSpec]) -> Builder:
    """Return the `ParamSet` builder of the controller node, against the declared gain defaults."""
    defaults = {s.name: s.default for s in specs if '.' in s.name}
    return lambda values: build_controller_config(values, defaults)


def build_controller_config(values: Mapping[str, Any],
                            defaults: Mapping[str, Any]) -> ControllerConfig:
    """
    Validate the controller node's values as a whole.

    `defaults` are the declared gain defaults (fixed at start); gains that differ from them
    are the explicit overrides. The selected
    controller is built with them (the exact check); the other sliding-mode controllers'
    gains are checked by their loader; DVMPC's, whose table depends on the hold, are checked
    when it is selected.
    """
    gains: dict[str, dict[str, Any]] = {}
    for key, value in values.items():
        if '.' in key:
            name, gain = key.split('.', 1)
            gains.setdefault(name, {})[gain] = value
    explicit = frozenset(k for k in values if '.' in k and values[k] != defaults.get(k))
    cylinder = load_cylinder(values['cylinder'])
    model_mass = mass_or_file(values['model_mass_kg'])
    config = ControllerConfig(
        cylinder=values['cylinder'], controller=values['controller'],
        zoh_ms=int(values['zoh_ms']),
        model_mass=cylinder.mass if model_mass is None else model_mass,
        estimator=values['estimator'], warmup_ms=int(values['warmup_ms']),
        safe_state=values['safe_state'], gains=gains, explicit=explicit)
    make_controller(config.controller, cylinder, hold_ms=config.zoh_ms,
                    model_mass=config.model_mass, estimator=config.estimator,
                    overrides=config.overrides())
    from pneumatic_servo.control import smc
    for name in gains:
        if name != config.controller and name in smc.SMC_NAMES:
            smc.load_gains(name, overrides=replace(config, controller=name).overrides())
    return config


def build_controller(config: ControllerConfig) -> Any:
    """Return a fresh controller of the configuration (the controller core's `build`)."""
    return make_controller(config.controller, load_cylinder(config.cylinder),
                           hold_ms=config.zoh_ms, model_mass=config.model_mass,
                           estimator=config.estimator, overrides=config.overrides())


def warmup_samples(config: ControllerConfig, dt: float) -> int:
    """Return the samples a newly selected controller observes before it takes over."""
    return int(round(config.warmup_ms * 1e-3 / dt))


def warm_up(config: ControllerConfig, samples: int = 20) -> None:
    """
    Run a fresh controller of the configuration through a few samples at mid-stroke, at rest.

    Its first steps compile or load code (DVMPC: numba specialises and loads its search on the
    first solve, tens of ms): done here, before a loop starts, not in its first period. A
    controller that needs the simulation's truth is only built.
    """
    from pneumatic_servo.signals import Reference, Sample
    cylinder = load_cylinder(config.cylinder)
    controller = build_controller(config)
    if controller.needs_truth:
        return
    controller.reset()
    y, p = 0.5 * cylinder.geometry.stroke, 0.5 * (cylinder.ps + cylinder.gas.p0)
    for k in range(samples):
        t = k * cylinder.dt
        controller.step(Sample(t, y, p, p, cylinder.ps), Reference(t, y + 0.01))


def prebuild_others(config: ControllerConfig) -> dict[str, str]:
    """
    Build and warm up each other runnable controller, so that a switch does not stall.

    DVMPC compiles (or loads from numba's cache) its search on its first build, about a
    second, and specialises it on its first solve: during a swap that would hold up the
    samples. Returns the controllers that cannot be built with the current settings (no DVMPC
    table for this hold) with the reason; selecting one later is refused with it.
    """
    skipped = {}
    for name in runnable():
        if name != config.controller:
            try:
                warm_up(replace(config, controller=name))
            except ValueError as exc:
                skipped[name] = str(exc)
    return skipped


# --------------------------------------------------------------------------------------------
# plant node
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class PlantConfig:
    """What the plant node simulates and how it keeps time with the graph."""

    run: RunConfig
    lockstep: bool
    command_timeout_ms: int
    max_command_age_ms: int
    loop_priority: int
    loop_cpu: int
    expected_subscribers: int
    start_delay_ms: int
    safe_state: str
    autostart: bool = True


def plant_specs() -> list[ParamSpec]:
    """Parameters of the `plant` node (the simulated rig)."""
    return [
        _cylinder_spec(),
        ParamSpec('mass_kg', 0.0, 'Simulated moving mass (payload)', unit='kg',
                  read_only=True, low=0.0, high=MASS_KG_RANGE[1], range_note=_FILE_MASS_NOTE),
        ParamSpec('seed', DEFAULTS.seed, 'Seed of the simulated sensor noise', read_only=True,
                  low=0, high=2 ** 31 - 1),
        ParamSpec('sensors', DEFAULTS.sensors,
                  'Realistic sensors (encoder quantisation, pressure noise and filter); false = '
                  'ideal', read_only=True),
        *[replace(s, description=s.description + ' (the plant starts at its initial position)')
          for s in _trajectory_specs(read_only=True)],
        ParamSpec('lockstep', True,
                  'Lockstep: the plant owns /clock and waits for each command; false = real '
                  'time on a 1 kHz wall-clock timer', read_only=True),
        ParamSpec('command_timeout_ms', 1000,
                  'Lockstep: longest wait for the command answering a sample, then it counts as '
                  'missed and the last command is held', unit='ms', low=1, high=60_000),
        ParamSpec('expected_subscribers', 1,
                  'Subscribers of the sample topic (and a command publisher) to wait for '
                  'before the first sample', read_only=True, low=0, high=100),
        ParamSpec('start_delay_ms', 500,
                  'Settling time after the graph is connected before the first sample',
                  unit='ms', read_only=True, low=0, high=60_000),
        _safe_state_spec(),
        *_loop_specs(),
    ]


def build_plant_config(values: Mapping[str, Any]) -> PlantConfig:
    """Validate the plant node's values; the run part exactly as the runner validates it."""
    run = replace(DEFAULTS, cylinder=values['cylinder'], mass=mass_or_file(values['mass_kg']),
                  seed=int(values['seed']), sensors=bool(values['sensors']),
                  trajectory=values['trajectory'],
                  trajectory_params=parse_trajectory_params(values['trajectory_params']))
    run.validate()
    run = resolved(run, load_cylinder(run.cylinder))
    build_trajectory(run)
    return PlantConfig(run=run, lockstep=bool(values['lockstep']),
                       command_timeout_ms=int(values['command_timeout_ms']),
                       max_command_age_ms=int(values['max_command_age_ms']),
                       loop_priority=int(values['loop_priority']),
                       loop_cpu=int(values['loop_cpu']),
                       expected_subscribers=int(values['expected_subscribers']),
                       start_delay_ms=int(values['start_delay_ms']),
                       safe_state=values['safe_state'], autostart=bool(values['autostart']))


def build_trajectory(run: RunConfig) -> Trajectory:
    """Return the run's trajectory, built as the runner builds it (the cylinder's stroke)."""
    return make_trajectory(run.trajectory, load_cylinder(run.cylinder), **run.trajectory_params)


# --------------------------------------------------------------------------------------------
# trajectory node
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class TrajectoryConfig:
    """The trajectory the node plays, and what it does at the end."""

    run: RunConfig
    auto_start: bool
    exit_on_end: bool
    start_lead_ms: int


def trajectory_specs() -> list[ParamSpec]:
    """Parameters of the `trajectory` node."""
    return [
        _cylinder_spec(),
        *[replace(s, description=s.description + '; a change applies at the next (re)start')
          for s in _trajectory_specs(read_only=False)],
        ParamSpec('auto_start', True, 'Start with the first sample received; false = wait for '
                  'the ~/restart service'),
        ParamSpec('exit_on_end', False,
                  'Exit the node when the trajectory has ended (a launch file can end with it)'),
        ParamSpec('start_lead_ms', 100,
                  'A (re)start at runtime plays from the newest sample seen plus this lead, so '
                  'that every copy of the player (a distributed controller) starts at the same '
                  'sample', unit='ms', low=1, high=10_000),
    ]


def build_trajectory_config(values: Mapping[str, Any]) -> TrajectoryConfig:
    """Validate the trajectory node's values by building the trajectory."""
    run = replace(DEFAULTS, cylinder=values['cylinder'], trajectory=values['trajectory'],
                  trajectory_params=parse_trajectory_params(values['trajectory_params']))
    run.validate()
    build_trajectory(run)
    return TrajectoryConfig(run=run, auto_start=bool(values['auto_start']),
                            exit_on_end=bool(values['exit_on_end']),
                            start_lead_ms=int(values['start_lead_ms']))


# --------------------------------------------------------------------------------------------
# metrics node
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class MetricsConfig:
    """How the metrics node reports."""

    settle_band: float
    report_every: int


def metrics_specs() -> list[ParamSpec]:
    """Parameters of the `metrics` node."""
    from pneumatic_servo.experiment.metrics import SETTLE_BAND
    return [
        ParamSpec('settle_band_m', SETTLE_BAND,
                  'Settling band of the settling time ts (thesis 5.2.3: 1 mm)', unit='m',
                  low=1e-6, high=0.1),
        ParamSpec('report_every', 100,
                  'Publish the running RMSE and SPS every this many samples', low=1,
                  high=1_000_000),
    ]


def build_metrics_config(values: Mapping[str, Any]) -> MetricsConfig:
    """Return the metrics node's values as a config."""
    return MetricsConfig(settle_band=float(values['settle_band_m']),
                         report_every=int(values['report_every']))


# --------------------------------------------------------------------------------------------
# daq node
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class DaqConfig:
    """Which rig the DAQ node drives and how often it reports."""

    rig: str
    backend: str
    status_period_ms: int
    expected_subscribers: int
    max_command_age_ms: int
    loop_priority: int
    loop_cpu: int
    autostart: bool = True


def daq_specs() -> list[ParamSpec]:
    """Parameters of the `daq` node (the rig; its safe state is the rig config's)."""
    from pneumatic_servo.hardware.config import BACKENDS
    return [
        ParamSpec('rig', 'rig_sim',
                  'Rig config: config/<name>.yaml (rig_ni_pcie6365, rig_sim) or a path; it holds '
                  'the channels, scales, safety thresholds and the safe state', read_only=True),
        ParamSpec('backend', '', "Hardware backend; '' = the rig config's", read_only=True,
                  choices=('',) + tuple(BACKENDS)),
        ParamSpec('status_period_ms', 1000, 'Period of the DAQ status on /diagnostics',
                  unit='ms', low=10, high=60_000),
        ParamSpec('expected_subscribers', 0,
                  'Subscribers of the sample topic (a bag recorder) to wait for before the '
                  'loop starts; the outputs stay in the safe state meanwhile', read_only=True,
                  low=0, high=100),
        *_loop_specs(),
    ]


def build_daq_config(values: Mapping[str, Any]) -> DaqConfig:
    """Validate the daq node's values; the rig config is loaded (and checked) here."""
    from pneumatic_servo.hardware.config import load_rig
    load_rig(values['rig'])
    return DaqConfig(rig=values['rig'], backend=values['backend'],
                     status_period_ms=int(values['status_period_ms']),
                     expected_subscribers=int(values['expected_subscribers']),
                     max_command_age_ms=int(values['max_command_age_ms']),
                     loop_priority=int(values['loop_priority']),
                     loop_cpu=int(values['loop_cpu']), autostart=bool(values['autostart']))
