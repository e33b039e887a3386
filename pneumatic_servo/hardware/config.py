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
The rig config (config/rig_*.yaml): DAQ channels, scales and safety thresholds, validated.

Numbers are `{value, unit, source}` leaves read with the cylinder loader's validated readers;
channel, terminal and line names are checked against NI-DAQmx physical-channel patterns and
against the configured device, so that a typo is refused at load time with a ConfigError naming
the file, the field and the value, never found by the driver halfway through a start.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
import re
from typing import Any, Mapping, Tuple

from pneumatic_servo.errors import ConfigError, shown
from pneumatic_servo.hardware.base import SENSORS
from pneumatic_servo.hardware.calibration import EncoderCalibration, PressureCalibration
from pneumatic_servo.hardware.homing import HomingConfig
from pneumatic_servo.model.params import (
    check_keys,
    cylinder_ref,
    CylinderParams,
    load_cylinder,
    load_yaml,
    read_bool,
    read_choice,
    read_int,
    read_quantity,
)
from pneumatic_servo.resources import config_path
from pneumatic_servo.signals import ALL_CLOSED, ValveCommand

#: Safe states by config name: 'hold' de-energises every valve (the chambers are sealed and the
#: piston is braked by the trapped air); 'vent' opens V2 and V4 so both chambers exhaust.
SAFE_STATES: Mapping[str, ValveCommand] = {
    'hold': ALL_CLOSED,
    'vent': (False, True, False, True),
}
BACKENDS = ('nidaqmx', 'sim')
TIMINGS = ('auto', 'hardware', 'software')
DECODINGS = ('X1', 'X2', 'X4')
TERMINAL_CONFIGS = ('RSE', 'NRSE', 'DIFF', 'PSEUDO_DIFF')
VALVE_KEYS = ('v1', 'v2', 'v3', 'v4')
#: `safety.hardware_watchdog`: 'required' arms the card's watchdog timer at start (a backend
#: without one refuses to start); 'off' for a card without it (use an external relay watchdog).
HARDWARE_WATCHDOG = ('required', 'off')

_DEVICE = r'[A-Za-z][A-Za-z0-9_-]*'
_PATTERNS = {
    'device': (re.compile(rf'^{_DEVICE}$'), 'Dev1'),
    'ai': (re.compile(rf'^/?{_DEVICE}/ai[0-9]+$'), 'Dev1/ai0'),
    'ctr': (re.compile(rf'^/?{_DEVICE}/ctr[0-9]+$'), 'Dev1/ctr0'),
    'pfi': (re.compile(rf'^/{_DEVICE}/PFI[0-9]+$'), '/Dev1/PFI8'),
    'line': (re.compile(rf'^/?{_DEVICE}/port[0-9]+/line[0-9]+$'), 'Dev1/port0/line0'),
}
_TOP_KEYS = ('name', 'description', 'backend', 'cylinder', 'rate', 'daq', 'safety', 'sim')
_SENSOR_KEYS = ('channel', 'v_low', 'v_high', 'p_low', 'p_high', 'tolerance')


@dataclass(frozen=True, slots=True)
class EncoderConfig:
    """The quadrature encoder: counter, A/B input terminals, decoding and calibration."""

    counter: str
    a_input: str
    b_input: str
    decoding: str
    calibration: EncoderCalibration


@dataclass(frozen=True, slots=True)
class PressureConfig:
    """The three pressure inputs (order of `SENSORS`), their wiring mode, range and scales."""

    terminal_config: str
    input_min: float
    input_max: float
    channels: Tuple[str, str, str]
    calibrations: Tuple[PressureCalibration, PressureCalibration, PressureCalibration]


@dataclass(frozen=True, slots=True)
class SafetyConfig:
    """
    Safety supervisor settings, SI.

    `y_min`/`y_max` are the cylinder's stroke ends [m], `area_a`/`area_b` its piston areas
    [m^2] and `p0` the atmospheric pressure [Pa] (for the pneumatic force of the stall check);
    `hardware_watchdog_timeout` is None when `safety.hardware_watchdog` is 'off'.
    """

    safe_state_name: str
    safe_state: ValveCommand
    watchdog_period: float
    soft_limit: float
    max_speed: float
    supply_min: float
    stroke_margin: float
    stall_force: float
    stall_time: float
    max_overruns: int
    hardware_watchdog_timeout: float | None
    homing: HomingConfig
    y_min: float
    y_max: float
    area_a: float
    area_b: float
    p0: float


@dataclass(frozen=True, slots=True)
class SimConfig:
    """Sim backend settings: where the piston starts [m] and the plant's noise seed."""

    initial_position: float
    seed: int


@dataclass(frozen=True, slots=True)
class RigConfig:
    """A validated rig config."""

    name: str
    file: Path
    backend: str
    cylinder: CylinderParams
    #: The cylinder as the nodes' `cylinder` parameter takes it: a preset or an absolute path.
    cylinder_ref: str
    rate: float
    device: str
    timing: str
    encoder: EncoderConfig
    pressure: PressureConfig
    valve_lines: Tuple[str, str, str, str]
    safety: SafetyConfig
    sim: SimConfig

    @property
    def dt(self) -> float:
        """Return the sampling period [s]."""
        return 1.0 / self.rate


def _lookup(doc: Mapping[str, Any], field_path: str, file: Path) -> Any:
    node: Any = doc
    for key in field_path.split('.'):
        if not isinstance(node, Mapping) or key not in node:
            raise ConfigError(f'{file}: missing field {field_path}')
        node = node[key]
    return node


def _read_name(doc: Mapping[str, Any], field_path: str, kind: str, file: Path,
               device: str | None = None) -> str:
    """Return a channel/terminal/line name matching the NI pattern of `kind` on `device`."""
    value = _lookup(doc, field_path, file)
    pattern, example = _PATTERNS[kind]
    if not isinstance(value, str) or not pattern.match(value):
        raise ConfigError(f'{file}: {field_path} = {shown(value)} is not a valid NI-DAQmx {kind} '
                          f'name; expected the form {shown(example)}')
    if device is not None and value.lstrip('/').split('/')[0] != device:
        raise ConfigError(f'{file}: {field_path} = {shown(value)} is not on the configured device '
                          f'daq.device = {shown(device)}')
    return value


def _read_encoder(doc: Mapping[str, Any], device: str, cyl: CylinderParams,
                  file: Path) -> EncoderConfig:
    check_keys(doc, 'daq.encoder', ('counter', 'a_input', 'b_input', 'decoding', 'resolution',
                                    'direction', 'offset'), file)
    geo = cyl.geometry
    direction = read_int(doc, 'daq.encoder.direction', -1, 1, file)
    if direction == 0:
        raise ConfigError(f'{file}: daq.encoder.direction = 0 must be +1 or -1')
    return EncoderConfig(
        counter=_read_name(doc, 'daq.encoder.counter', 'ctr', file, device),
        a_input=_read_name(doc, 'daq.encoder.a_input', 'pfi', file, device),
        b_input=_read_name(doc, 'daq.encoder.b_input', 'pfi', file, device),
        decoding=read_choice(doc, 'daq.encoder.decoding', DECODINGS, file),
        calibration=EncoderCalibration(
            resolution=read_quantity(doc, 'daq.encoder.resolution', 'm', 0.0, 1e-3, file,
                                     low_open=True),
            offset=read_quantity(doc, 'daq.encoder.offset', 'm', geo.y_a0, geo.y_b0, file),
            direction=direction))


def _read_sensor(doc: Mapping[str, Any], sensor: str, device: str, input_min: float,
                 input_max: float, file: Path) -> tuple[str, PressureCalibration]:
    base = f'daq.pressure.{sensor}'
    check_keys(doc, base, _SENSOR_KEYS, file)
    channel = _read_name(doc, f'{base}.channel', 'ai', file, device)
    v_low = read_quantity(doc, f'{base}.v_low', 'V', input_min, input_max, file)
    v_high = read_quantity(doc, f'{base}.v_high', 'V', v_low, input_max, file, low_open=True)
    p_low = read_quantity(doc, f'{base}.p_low', 'Pa', 0.0, 1e7, file)
    p_high = read_quantity(doc, f'{base}.p_high', 'Pa', p_low, 1e7, file, low_open=True)
    tolerance = read_quantity(doc, f'{base}.tolerance', 'V', 0.0, 1.0, file)
    cal = PressureCalibration(v_low=v_low, v_high=v_high, p_low=p_low, p_high=p_high,
                              tolerance=tolerance)
    low, high = cal.valid_volts
    if low < input_min or high > input_max:
        raise ConfigError(
            f'{file}: {base}: the valid band [{low:g}, {high:g}] V (v_low/v_high -+ tolerance) '
            f'must lie inside daq.pressure.input range [{input_min:g}, {input_max:g}] V, or the '
            f'DAQ clips a faulty reading before it can be detected')
    return channel, cal


def _read_pressure(doc: Mapping[str, Any], device: str, file: Path) -> PressureConfig:
    check_keys(doc, 'daq.pressure', ('terminal_config', 'input_min', 'input_max') + SENSORS,
               file)
    input_min = read_quantity(doc, 'daq.pressure.input_min', 'V', -10.0, 10.0, file)
    input_max = read_quantity(doc, 'daq.pressure.input_max', 'V', input_min, 10.0, file,
                              low_open=True)
    read = [_read_sensor(doc, s, device, input_min, input_max, file) for s in SENSORS]
    channels = tuple(ch for ch, _ in read)
    if len(set(channels)) != len(channels):
        raise ConfigError(f'{file}: daq.pressure channels {", ".join(channels)} must be '
                          f'distinct')
    return PressureConfig(
        terminal_config=read_choice(doc, 'daq.pressure.terminal_config', TERMINAL_CONFIGS,
                                    file),
        input_min=input_min, input_max=input_max,
        channels=channels,  # type: ignore[arg-type]
        calibrations=tuple(cal for _, cal in read))  # type: ignore[arg-type]


def _read_safety(doc: Mapping[str, Any], cyl: CylinderParams, supply: PressureCalibration,
                 rate: float, file: Path) -> SafetyConfig:
    check_keys(doc, 'safety', ('safe_state', 'watchdog_period', 'soft_limit', 'max_speed',
                               'supply_min', 'stroke_margin', 'stall_force', 'stall_time',
                               'max_overruns', 'hardware_watchdog',
                               'hardware_watchdog_timeout', 'homing'), file)
    check_keys(doc, 'safety.homing', ('required', 'end', 'speed', 'stop_time', 'min_travel',
                                      'timeout'), file)
    geo = cyl.geometry
    name = read_choice(doc, 'safety.safe_state', tuple(SAFE_STATES), file)
    supply_min = read_quantity(doc, 'safety.supply_min', 'Pa', supply.p_low, cyl.ps, file,
                               low_open=True, high_open=True)
    if cyl.ps > supply.p_high:
        raise ConfigError(f'{file}: daq.pressure.supply.p_high = {supply.p_high:g} Pa is below '
                          f'the cylinder supply pressure {cyl.ps:g} Pa: the sensor would '
                          f'saturate in normal operation')
    return SafetyConfig(
        safe_state_name=name, safe_state=SAFE_STATES[name],
        watchdog_period=read_quantity(doc, 'safety.watchdog_period', 's', 2.0 / rate, 1.0, file),
        soft_limit=read_quantity(doc, 'safety.soft_limit', 'm', 0.0, geo.stroke / 2.0, file,
                                 high_open=True),
        max_speed=read_quantity(doc, 'safety.max_speed', 'm/s', 0.0, 100.0, file,
                                low_open=True),
        supply_min=supply_min,
        stroke_margin=read_quantity(doc, 'safety.stroke_margin', 'm', 0.0, geo.stroke / 2.0,
                                    file, high_open=True),
        stall_force=read_quantity(doc, 'safety.stall_force', 'N', 0.0, 1e5, file,
                                  low_open=True),
        stall_time=read_quantity(doc, 'safety.stall_time', 's', 2.0 / rate, 1.0, file),
        max_overruns=read_int(doc, 'safety.max_overruns', 1, 100000, file),
        hardware_watchdog_timeout=(
            read_quantity(doc, 'safety.hardware_watchdog_timeout', 's', 2.0 / rate, 1.0, file)
            if read_choice(doc, 'safety.hardware_watchdog', HARDWARE_WATCHDOG, file)
            == 'required' else None),
        homing=HomingConfig(
            required=read_bool(doc, 'safety.homing.required', file),
            end=read_choice(doc, 'safety.homing.end', ('a', 'b'), file),
            speed=read_quantity(doc, 'safety.homing.speed', 'm/s', 0.0, 1.0, file,
                                low_open=True),
            stop_time=read_quantity(doc, 'safety.homing.stop_time', 's', 2.0 / rate, 5.0, file),
            min_travel=read_quantity(doc, 'safety.homing.min_travel', 'm', 0.0, geo.stroke,
                                     file),
            timeout=read_quantity(doc, 'safety.homing.timeout', 's', 0.0, 600.0, file,
                                  low_open=True)),
        y_min=geo.y_a0, y_max=geo.y_b0, area_a=geo.area_a, area_b=geo.area_b,
        p0=cyl.gas.p0)


def _resolve(name_or_path: str | Path) -> Path:
    text = str(name_or_path)
    if isinstance(name_or_path, Path) or text.endswith(('.yaml', '.yml')) or '/' in text:
        return Path(name_or_path)
    return config_path(text)


def _resolve_cylinder(value: Any, file: Path) -> tuple[CylinderParams, str]:
    """Return the rig's cylinder and its reference for the nodes (a path beside the rig file)."""
    if not isinstance(value, str) or not value:
        raise ConfigError(f'{file}: cylinder = {shown(value)} must name a cylinder config '
                          f'(hfc, lfc or a path)')
    value = cylinder_ref(value, file.parent)
    return load_cylinder(value), value


def load_rig(name_or_path: str | Path) -> RigConfig:
    """Load and validate a rig config: 'rig_ni_pcie6365', 'rig_sim' or a file path."""
    file = _resolve(name_or_path)
    doc = load_yaml(file)
    check_keys(doc, '', _TOP_KEYS, file)
    name = _lookup(doc, 'name', file)
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(f'{file}: name = {shown(name)} must be a non-empty string')
    backend = read_choice(doc, 'backend', BACKENDS, file)
    cyl, cylinder_ref = _resolve_cylinder(_lookup(doc, 'cylinder', file), file)
    rate = read_quantity(doc, 'rate', 'Hz', 1.0, 10000.0, file)
    if abs(rate * cyl.dt - 1.0) > 1e-9:
        raise ConfigError(f'{file}: rate = {rate:g} Hz is inconsistent with the cylinder '
                          f'{cyl.name} sampling period dt = {cyl.dt:g} s (the controllers are '
                          f'discretised at 1/dt = {1.0 / cyl.dt:g} Hz)')
    check_keys(doc, 'daq', ('device', 'timing', 'encoder', 'pressure', 'valves'), file)
    device = _read_name(doc, 'daq.device', 'device', file)
    encoder = _read_encoder(doc, device, cyl, file)
    pressure = _read_pressure(doc, device, file)
    check_keys(doc, 'daq.valves', VALVE_KEYS, file)
    lines = tuple(_read_name(doc, f'daq.valves.{v}', 'line', file, device) for v in VALVE_KEYS)
    if len(set(lines)) != len(lines):
        raise ConfigError(f'{file}: daq.valves lines {", ".join(lines)} must be distinct')
    sim = SimConfig(initial_position=encoder.calibration.offset, seed=0)
    if 'sim' in doc:
        check_keys(doc, 'sim', ('initial_position', 'seed'), file)
        sim = SimConfig(
            initial_position=read_quantity(doc, 'sim.initial_position', 'm',
                                           cyl.geometry.y_a0, cyl.geometry.y_b0, file),
            seed=read_int(doc, 'sim.seed', 0, 2**31 - 1, file))
    return RigConfig(
        name=name, file=file, backend=backend, cylinder=cyl, cylinder_ref=cylinder_ref,
        rate=rate, device=device,
        timing=read_choice(doc, 'daq.timing', TIMINGS, file), encoder=encoder,
        pressure=pressure, valve_lines=lines,  # type: ignore[arg-type]
        safety=_read_safety(doc, cyl, pressure.calibrations[2], rate, file), sim=sim)
