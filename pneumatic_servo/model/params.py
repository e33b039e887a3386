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
Cylinder parameters: frozen SI dataclasses, the YAML loader and reusable validated readers.

Every numeric leaf of a config file is a mapping `{value: <number>, unit: '<unit>', source:
'<thesis table/equation or "assumption: why">'}`. The readers here check the unit string,
finiteness, the allowed range and unknown keys, and raise `ConfigError` naming the file, the field
path, the value and the allowed range. They are public so that other config files
(controllers.yaml, dvmpc.yaml) are validated the same way.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import os
from pathlib import Path
from typing import Any, Iterable, Mapping, Union

from pneumatic_servo.errors import ConfigError, shown
from pneumatic_servo.model import friction as _friction
from pneumatic_servo.resources import config_path, read_yaml

LEAF_KEYS = ('value', 'unit', 'source')
#: Optional leaf key: the standard error of an identified value, in the leaf's unit.
STD_ERROR_KEY = 'std_error'
#: Plausible gas temperatures [K], -50 C to 100 C: a value below is most likely in Celsius.
GAS_T_RANGE = (223.15, 373.15)
#: Specific gas constants of real gases [J/(kg K)]: SF6 57 to hydrogen 4124 (air 287).
GAS_R_RANGE = (50.0, 5000.0)
#: Sampling periods accepted [s]: below 10 us a run's arrays outgrow memory (1 h = 3.6e8 rows).
DT_RANGE = (1e-5, 0.1)
#: Finest encoder counts accepted [m]: 1 nm; a finer one cannot be quantized in float64 runs.
ENCODER_RESOLUTION_RANGE = (1e-9, 1e-3)


# ---------------------------------------------------------------------------------------------
# Dataclasses (SI units, positions in the thesis frame Va = Aa*y)
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class GasParams:
    """Air properties: gas constant R [J/(kg K)], heat ratio K [-], temperature T [K], P0 [Pa]."""

    R: float = 287.0
    K: float = 1.4
    T: float = 293.15
    p0: float = 101325.0


@dataclass(frozen=True, slots=True)
class Geometry:
    """Chamber areas [m^2], stroke [m] and dead volumes [m^3] of a double-acting cylinder."""

    area_a: float
    area_b: float
    stroke: float
    dead_volume_a: float
    dead_volume_b: float

    @property
    def y_a0(self) -> float:
        """Minimum piston position [m]: chamber A holds only its dead volume (Va = Aa*y)."""
        return self.dead_volume_a / self.area_a

    @property
    def y_b0(self) -> float:
        """Maximum piston position [m]: y_a0 + stroke."""
        return self.y_a0 + self.stroke

    @property
    def length(self) -> float:
        """
        Return the length L [m] of (3.4.8), Vb = Ab*(L - y).

        Vb(y_b0) is the dead volume of B.
        """
        return self.y_b0 + self.dead_volume_b / self.area_b

    def volume_a(self, y: float) -> float:
        """Chamber A volume [m^3] at position y, (3.4.7)."""
        return self.area_a * y

    def volume_b(self, y: float) -> float:
        """Chamber B volume [m^3] at position y, (3.4.8)."""
        return self.area_b * (self.length - y)


@dataclass(frozen=True, slots=True)
class ValveParams:
    """One valve pair (fill + vent) of Table 3.6.1 with its switching delays (3.6.7)."""

    c_fill: float           # sqrt(m kg), unchoked filling (3.6.8)
    c_dis: float            # m s, discharge (3.6.9), outflow c_dis*(P - P0) (erratum 3)
    c_choked_fill: float    # m s, choked filling c*Ps (3.6.8)
    zeta_choked: float      # -, choked while P < zeta*Ps
    tau_open: float         # s, energising delay (state += Ts/tau_open, erratum 5)
    tau_close: float        # s, de-energising delay (state -= Ts/tau_close)


@dataclass(frozen=True, slots=True)
class ValvePair:
    """Valve A (V1 fills, V2 vents chamber A) and valve B (V3 fills, V4 vents chamber B)."""

    a: ValveParams
    b: ValveParams


@dataclass(frozen=True, slots=True)
class HfcFriction:
    """
    Pressure-dependent, direction-dependent friction (3.5.3)-(3.5.7), erratum-1 signs.

    F_s,p = fs0_p + alpha_p*dP, F_s,n = -fs0_n + alpha_n*dP, F_c,p = fc0_p + beta_p*dP,
    F_c,n = -fc0_n + beta_n*dP [N], dP = Pa - Pb [Pa]; cv [N s/m], vs [m/s].
    """

    fs0_p: float
    fs0_n: float
    alpha_p: float
    alpha_n: float
    fc0_p: float
    fc0_n: float
    beta_p: float
    beta_n: float
    cv_p: float
    cv_n: float
    vs_p: float
    vs_n: float

    def as_hfc(self) -> HfcFriction:
        """Return the model in the general (HFC) form the plant integrates: itself."""
        return self

    def static_limits(self, dp: float) -> tuple[float, float]:
        """Return (f_neg, f_pos) [N]: the piston sticks while f_neg <= F_p <= f_pos."""
        return _friction.static_limits(self, dp)

    def kinetic(self, v: float, dp: float) -> float:
        """Return the sliding friction [N] at velocity v != 0; never pushes along the motion."""
        return _friction.kinetic(self, v, dp)


@dataclass(frozen=True, slots=True)
class ClassicalFriction:
    """Classical Stribeck/Coulomb/viscous friction (3.5.2): fs, fc [N], cv [N s/m], vs [m/s]."""

    fs: float
    fc: float
    cv: float
    vs: float

    def as_hfc(self) -> HfcFriction:
        """Return the same law in the HFC form: symmetric and independent of dP."""
        return HfcFriction(fs0_p=self.fs, fs0_n=self.fs, alpha_p=0.0, alpha_n=0.0,
                           fc0_p=self.fc, fc0_n=self.fc, beta_p=0.0, beta_n=0.0,
                           cv_p=self.cv, cv_n=self.cv, vs_p=self.vs, vs_n=self.vs)

    def static_limits(self, dp: float) -> tuple[float, float]:
        """Return (f_neg, f_pos) = (-fs, fs) [N]; dp is accepted for a common interface."""
        return _friction.static_limits(self.as_hfc(), dp)

    def kinetic(self, v: float, dp: float) -> float:
        """Return the sliding friction [N] at velocity v != 0."""
        return _friction.kinetic(self.as_hfc(), v, dp)


FrictionModel = Union[HfcFriction, ClassicalFriction]


@dataclass(frozen=True, slots=True, kw_only=True)
class SensorParams:
    """Measurement chain: encoder counts [m], pressure noise std [Pa], RC cut-off [Hz]."""

    encoder_resolution: float = 1e-5
    pressure_noise_std: float
    pressure_filter_hz: float = 95.0
    enabled: bool = True


@dataclass(frozen=True, slots=True, kw_only=True)
class CylinderParams:
    """Everything the plant (and model-based controllers) need about one cylinder rig."""

    name: str
    gas: GasParams
    geometry: Geometry
    valves: ValvePair
    friction: FrictionModel
    sensors: SensorParams
    mass: float         # kg, moving mass
    ps: float           # Pa absolute, supply pressure
    dt: float = 1e-3    # s, sampling period
    substeps: int = 1   # internal integration steps per sampling period


# ---------------------------------------------------------------------------------------------
# Validated readers, reusable by every config loader
# ---------------------------------------------------------------------------------------------

def _fmt_range(low: float, high: float, low_open: bool, high_open: bool) -> str:
    return f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML file whose top level is a mapping (`resources.read_yaml`); else ConfigError."""
    path = Path(path)
    data = read_yaml(path)
    if not isinstance(data, dict):
        raise ConfigError(f'{path}: top level must be a mapping, got {type(data).__name__}')
    return data


def _lookup(mapping: Mapping[str, Any], field_path: str, file: str | Path) -> Any:
    node: Any = mapping
    walked = []
    for key in field_path.split('.'):
        if not isinstance(node, Mapping):
            raise ConfigError(f'{file}: {".".join(walked)} must be a mapping, '
                              f'got {shown(node)}')
        if key not in node:
            raise ConfigError(f'{file}: missing field {field_path}')
        node = node[key]
        walked.append(key)
    return node


def check_keys(mapping: Mapping[str, Any], field_path: str, allowed: Iterable[str],
               file: str | Path) -> Mapping[str, Any]:
    """Return the mapping at field_path ('' = root) after refusing keys outside `allowed`."""
    node = _lookup(mapping, field_path, file) if field_path else mapping
    if not isinstance(node, Mapping):
        raise ConfigError(f'{file}: {field_path} must be a mapping, got {shown(node)}')
    allowed = tuple(allowed)
    unknown = sorted(str(k)[:40] for k in node if k not in allowed)
    if unknown:
        where = field_path or 'top level'
        raise ConfigError(f'{file}: unknown key(s) {", ".join(unknown)} in {where}; '
                          f'allowed: {", ".join(allowed)}')
    return node


def _read_leaf(mapping: Mapping[str, Any], field_path: str, unit: str,
               file: str | Path) -> Any:
    leaf = _lookup(mapping, field_path, file)
    if not isinstance(leaf, Mapping):
        raise ConfigError(f'{file}: {field_path} = {shown(leaf)} must be a mapping '
                          f'{{value, unit, source}} (unit {unit!r})')
    unknown = sorted(str(k)[:40] for k in leaf if k not in LEAF_KEYS + (STD_ERROR_KEY,))
    if unknown:
        raise ConfigError(f'{file}: unknown key(s) {", ".join(unknown)} in {field_path}; '
                          f'allowed: {", ".join(LEAF_KEYS)} (and {STD_ERROR_KEY})')
    for key in LEAF_KEYS:
        if key not in leaf:
            raise ConfigError(f'{file}: missing field {field_path}.{key}')
    if leaf['unit'] != unit:
        raise ConfigError(f'{file}: {field_path} has unit {leaf["unit"]!r}, expected {unit!r}')
    source = leaf['source']
    if not isinstance(source, str) or not source.strip():
        raise ConfigError(f'{file}: {field_path}.source must be a non-empty string naming the '
                          f'thesis table/equation or "assumption: <reason>"')
    return leaf['value']


def read_quantity(mapping: Mapping[str, Any], field_path: str, unit: str, low: float,
                  high: float, file: str | Path, *, low_open: bool = False,
                  high_open: bool = False) -> float:
    """
    Return the finite number at `field_path` in unit `unit`, inside [low, high].

    `low_open` / `high_open` exclude the bound. The leaf must be `{value, unit, source}`.
    """
    value = _read_leaf(mapping, field_path, unit, file)
    rng = _fmt_range(low, high, low_open, high_open)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f'{file}: {field_path} = {shown(value)} is not a number; allowed range '
                          f'{rng} {unit}')
    value = float(value)
    too_low = value <= low if low_open else value < low
    too_high = value >= high if high_open else value > high
    if not math.isfinite(value) or too_low or too_high:
        raise ConfigError(f'{file}: {field_path} = {shown(value)} {unit} is out of range {rng}')
    return value


def read_int(mapping: Mapping[str, Any], field_path: str, low: int, high: int,
             file: str | Path, unit: str = '1') -> int:
    """Return the integer at `field_path` (a `{value, unit, source}` leaf) inside [low, high]."""
    value = _read_leaf(mapping, field_path, unit, file)
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ConfigError(f'{file}: {field_path} = {shown(value)} must be an integer in '
                          f'[{low}, {high}]')
    return value


def read_bool(mapping: Mapping[str, Any], field_path: str, file: str | Path) -> bool:
    """Return the plain boolean at `field_path`."""
    value = _lookup(mapping, field_path, file)
    if not isinstance(value, bool):
        raise ConfigError(f'{file}: {field_path} = {shown(value)} must be true or false')
    return value


def read_choice(mapping: Mapping[str, Any], field_path: str, choices: Iterable[str],
                file: str | Path) -> str:
    """Return the plain string at `field_path`, one of `choices`."""
    value = _lookup(mapping, field_path, file)
    choices = tuple(choices)
    if value not in choices:
        raise ConfigError(f'{file}: {field_path} = {shown(value)} must be one of '
                          f'{", ".join(choices)}')
    return value


# ---------------------------------------------------------------------------------------------
# Cylinder loader
# ---------------------------------------------------------------------------------------------

_TOP_KEYS = ('name', 'description', 'gas', 'cylinder', 'supply', 'valves', 'friction',
             'sensors', 'simulation')
_VALVE_KEYS = ('c_fill', 'c_dis', 'c_choked_fill', 'zeta_choked', 'tau_open', 'tau_close')
_HFC_KEYS = ('fs0_p', 'fs0_n', 'alpha_p', 'alpha_n', 'fc0_p', 'fc0_n', 'beta_p', 'beta_n',
             'cv_p', 'cv_n', 'vs_p', 'vs_n')
_CLASSICAL_KEYS = ('fs', 'fc', 'cv', 'vs')


#: The cylinder presets (config/<name>.yaml); a path to a cylinder file is accepted beside them.
CYLINDERS = ('hfc', 'lfc')


def cylinder_label(cylinder: str) -> str:
    """Return a preset's name, or a cylinder file's stem: what reports and file names show."""
    return cylinder if cylinder in CYLINDERS else Path(cylinder).stem


def cylinder_ref(value: str, folder: Path) -> str:
    """
    Return how a cylinder named in a file (a rig config, a study spec, a gains file) is kept.

    A preset as given; anything else is a cylinder file's path, relative to that file's
    `folder` unless absolute, returned absolute so that it reads the same from anywhere.
    """
    return value if value in CYLINDERS else str((folder / value).resolve())


def cylinder_file(name_or_path: str | Path) -> Path:
    """Return the file of a cylinder: config/<name>.yaml for a preset name, else the path."""
    text = str(name_or_path)
    if isinstance(name_or_path, Path) or text.endswith(('.yaml', '.yml')) or '/' in text:
        return Path(name_or_path)
    return config_path(text)


def _read_gas(doc: Mapping[str, Any], file: Path) -> GasParams:
    check_keys(doc, 'gas', ('R', 'K', 'T', 'p0'), file)
    return GasParams(
        R=read_quantity(doc, 'gas.R', 'J/(kg K)', *GAS_R_RANGE, file),
        K=read_quantity(doc, 'gas.K', '1', 1.0, 2.0, file, low_open=True),
        T=read_quantity(doc, 'gas.T', 'K', *GAS_T_RANGE, file),
        p0=read_quantity(doc, 'gas.p0', 'Pa', 5e4, 1.5e5, file))


def _read_geometry(doc: Mapping[str, Any], file: Path) -> Geometry:
    check_keys(doc, 'cylinder', ('area_a', 'area_b', 'stroke', 'dead_volume_a',
                                 'dead_volume_b', 'mass'), file)
    area_a = read_quantity(doc, 'cylinder.area_a', 'm^2', 0.0, 0.1, file, low_open=True)
    area_b = read_quantity(doc, 'cylinder.area_b', 'm^2', 0.0, area_a, file, low_open=True)
    return Geometry(
        area_a=area_a, area_b=area_b,
        stroke=read_quantity(doc, 'cylinder.stroke', 'm', 0.0, 10.0, file, low_open=True),
        dead_volume_a=read_quantity(doc, 'cylinder.dead_volume_a', 'm^3', 0.0, 1e-3, file,
                                    low_open=True),
        dead_volume_b=read_quantity(doc, 'cylinder.dead_volume_b', 'm^3', 0.0, 1e-3, file,
                                    low_open=True))


def _read_valve(doc: Mapping[str, Any], side: str, file: Path) -> ValveParams:
    base = f'valves.{side}'
    check_keys(doc, base, _VALVE_KEYS, file)
    return ValveParams(
        c_fill=read_quantity(doc, f'{base}.c_fill', 'sqrt(m kg)', 0.0, 1e-3, file,
                             low_open=True),
        c_dis=read_quantity(doc, f'{base}.c_dis', 'm s', 0.0, 1e-5, file, low_open=True),
        c_choked_fill=read_quantity(doc, f'{base}.c_choked_fill', 'm s', 0.0, 1e-5, file,
                                    low_open=True),
        zeta_choked=read_quantity(doc, f'{base}.zeta_choked', '1', 0.0, 1.0, file,
                                  low_open=True, high_open=True),
        tau_open=read_quantity(doc, f'{base}.tau_open', 's', 0.0, 1.0, file, low_open=True),
        tau_close=read_quantity(doc, f'{base}.tau_close', 's', 0.0, 1.0, file, low_open=True))


def _read_friction(doc: Mapping[str, Any], file: Path) -> FrictionModel:
    model = read_choice(doc, 'friction.model', ('hfc', 'classical'), file)
    if model == 'hfc':
        check_keys(doc, 'friction', ('model',) + _HFC_KEYS, file)
        force = {k: read_quantity(doc, f'friction.{k}', 'N', 0.0, 1e4, file)
                 for k in ('fs0_p', 'fs0_n', 'fc0_p', 'fc0_n')}
        slope = {k: read_quantity(doc, f'friction.{k}', 'N/Pa', 0.0, 1e-2, file)
                 for k in ('alpha_p', 'alpha_n', 'beta_p', 'beta_n')}
        visc = {k: read_quantity(doc, f'friction.{k}', 'N s/m', 0.0, 1e5, file)
                for k in ('cv_p', 'cv_n')}
        strib = {k: read_quantity(doc, f'friction.{k}', 'm/s', 0.0, 10.0, file, low_open=True)
                 for k in ('vs_p', 'vs_n')}
        for side in ('p', 'n'):
            _kinetic_below_static(force[f'fc0_{side}'], force[f'fs0_{side}'], f'fc0_{side}',
                                  f'fs0_{side}', file)
        return HfcFriction(**force, **slope, **visc, **strib)
    check_keys(doc, 'friction', ('model',) + _CLASSICAL_KEYS, file)
    law = ClassicalFriction(
        fs=read_quantity(doc, 'friction.fs', 'N', 0.0, 1e4, file),
        fc=read_quantity(doc, 'friction.fc', 'N', 0.0, 1e4, file),
        cv=read_quantity(doc, 'friction.cv', 'N s/m', 0.0, 1e5, file),
        vs=read_quantity(doc, 'friction.vs', 'm/s', 0.0, 10.0, file, low_open=True))
    _kinetic_below_static(law.fc, law.fs, 'fc', 'fs', file)
    return law


def _kinetic_below_static(fc: float, fs: float, fc_name: str, fs_name: str,
                          file: Path) -> None:
    """Refuse a Coulomb (kinetic) force above the static one: no breakaway peak would exist."""
    if fc > fs:
        raise ConfigError(f'{file}: friction.{fc_name} = {shown(fc)} N is out of range '
                          f'[0, {fs:g}]: '
                          f'kinetic friction may not exceed static friction.{fs_name} = {fs:g} N')


def _read_dt(doc: Mapping[str, Any], file: Path) -> float:
    """
    Return simulation.dt, refused unless the velocity estimator's low-pass can run at it.

    The estimator's cut-off (config/controllers.yaml estimator.cutoff) must lie below the
    Nyquist frequency 1/(2 dt); a longer period would fail later inside a controller.
    """
    controllers = config_path('controllers')
    cutoff = read_quantity(load_yaml(controllers), 'estimator.cutoff', 'Hz', 0.0, 1e4,
                           controllers, low_open=True)
    dt = read_quantity(doc, 'simulation.dt', 's', *DT_RANGE, file)
    if dt >= 0.5 / cutoff:
        raise ConfigError(f'{file}: simulation.dt = {dt!r} s is out of range '
                          f'(0, {0.5 / cutoff:g}) s: '
                          f"the velocity estimator's {cutoff:g} Hz low-pass "
                          f'({controllers.name} estimator.cutoff) needs 1/(2 dt) above it')
    return dt


def _read_sensors(doc: Mapping[str, Any], file: Path) -> SensorParams:
    check_keys(doc, 'sensors', ('enabled', 'encoder_resolution', 'pressure_noise_std',
                                'pressure_filter_hz'), file)
    return SensorParams(
        enabled=read_bool(doc, 'sensors.enabled', file),
        encoder_resolution=read_quantity(doc, 'sensors.encoder_resolution', 'm',
                                         *ENCODER_RESOLUTION_RANGE, file),
        pressure_noise_std=read_quantity(doc, 'sensors.pressure_noise_std', 'Pa', 0.0, 1e5,
                                         file),
        pressure_filter_hz=read_quantity(doc, 'sensors.pressure_filter_hz', 'Hz', 0.0, 1e6,
                                         file, low_open=True))


#: Cylinders loaded, by the identity and version of their file and of controllers.yaml: a
#: study loads one per run. CylinderParams is frozen, so one object serves every caller.
_LOADED: dict[tuple, CylinderParams] = {}


def _version(path: Path) -> tuple:
    try:
        st = os.stat(path)
    except OSError:
        return (str(path),)
    return (str(path), st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)


def load_cylinder(name_or_path: str | Path) -> CylinderParams:
    """Load and validate a cylinder config: 'hfc', 'lfc' (config/<name>.yaml) or a file path."""
    file = cylinder_file(name_or_path)
    key = (_version(file), _version(config_path('controllers')))
    if key not in _LOADED:
        if len(_LOADED) > 64:
            _LOADED.clear()
        _LOADED[key] = _load_cylinder(file)
    return _LOADED[key]


def _load_cylinder(file: Path) -> CylinderParams:
    doc = load_yaml(file)
    check_keys(doc, '', _TOP_KEYS, file)
    name = _lookup(doc, 'name', file)
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(f'{file}: name = {shown(name)} must be a non-empty string')
    gas = _read_gas(doc, file)
    geometry = _read_geometry(doc, file)
    check_keys(doc, 'supply', ('ps',), file)
    ps = read_quantity(doc, 'supply.ps', 'Pa', gas.p0, 2e6, file, low_open=True)
    check_keys(doc, 'valves', ('a', 'b'), file)
    valves = ValvePair(a=_read_valve(doc, 'a', file), b=_read_valve(doc, 'b', file))
    check_keys(doc, 'simulation', ('dt', 'substeps'), file)
    return CylinderParams(
        name=name, gas=gas, geometry=geometry, valves=valves,
        friction=_read_friction(doc, file), sensors=_read_sensors(doc, file),
        mass=read_quantity(doc, 'cylinder.mass', 'kg', 1e-3, 1000.0, file),
        ps=ps,
        dt=_read_dt(doc, file),
        substeps=read_int(doc, 'simulation.substeps', 1, 1000, file))
