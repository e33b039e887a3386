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

"""Rig config validation and the NI-DAQmx backend's start-up errors and task set-up."""

from __future__ import annotations

import builtins
import collections
import copy
import enum
from pathlib import Path
import types
from typing import Any

import pytest
import yaml

from pneumatic_servo.errors import ConfigError
from pneumatic_servo.hardware.base import HardwareUnavailable
from pneumatic_servo.hardware.config import load_rig
from pneumatic_servo.hardware.nidaqmx_backend import NidaqmxBackend
from pneumatic_servo.hardware.rig import make_backend, RigHardware
from pneumatic_servo.resources import config_path

BASE = yaml.safe_load(config_path('rig_ni_pcie6365').read_text(encoding='utf-8'))


def _write(tmp_path: Path, edit) -> Path:
    doc = copy.deepcopy(BASE)
    edit(doc)
    path = tmp_path / 'rig.yaml'
    path.write_text(yaml.safe_dump(doc), encoding='utf-8')
    return path


def _set(dotted: str, value: Any):
    def edit(doc: dict) -> None:
        *parents, last = dotted.split('.')
        node = doc
        for key in parents:
            node = node[key]
        if isinstance(node.get(last), dict) and 'value' in node[last] and \
                not isinstance(value, dict):
            node[last]['value'] = value
        else:
            node[last] = value
    return edit


def test_shipped_rig_configs_load() -> None:
    ni = load_rig('rig_ni_pcie6365')
    assert ni.backend == 'nidaqmx' and ni.rate == 1000.0 and ni.device == 'Dev1'
    assert ni.pressure.channels == ('Dev1/ai0', 'Dev1/ai1', 'Dev1/ai2')
    assert ni.valve_lines[3] == 'Dev1/port0/line3'
    assert ni.safety.safe_state == (False, False, False, False)
    assert ni.pressure.calibrations[0].p_high == pytest.approx(689475.7293168361)
    sim = load_rig('rig_sim')
    assert sim.backend == 'sim' and sim.sim.initial_position == 0.222


@pytest.mark.parametrize('field, value, words', [
    ('daq.pressure.chamber_a.channel', 'Dev1/a0', ['daq.pressure.chamber_a.channel',
                                                   "'Dev1/a0'", 'Dev1/ai0']),
    ('daq.pressure.chamber_b.channel', 'Dev2/ai1', ['daq.pressure.chamber_b.channel',
                                                    "'Dev2/ai1'", 'Dev1']),
    ('daq.pressure.supply.channel', 'Dev1/ai0', ['must be distinct']),
    ('daq.encoder.counter', 'Dev1/counter0', ['daq.encoder.counter', 'Dev1/ctr0']),
    ('daq.encoder.a_input', 'Dev1/PFI8', ['daq.encoder.a_input', '/Dev1/PFI8']),
    ('daq.valves.v2', 'Dev1/port0', ['daq.valves.v2', 'Dev1/port0/line0']),
    ('daq.valves.v4', 'Dev1/port0/line0', ['must be distinct']),
    ('daq.device', '1Dev', ['daq.device', "'1Dev'"]),
    ('daq.timing', 'fast', ['daq.timing', "'fast'", 'hardware']),
    ('daq.encoder.decoding', 'X3', ['daq.encoder.decoding', 'X4']),
    ('daq.pressure.terminal_config', 'SE', ['daq.pressure.terminal_config', 'RSE']),
    ('daq.pressure.chamber_a.v_high', 0.3, ['daq.pressure.chamber_a.v_high', '0.3',
                                            '(0.5, 5]']),
    ('daq.pressure.chamber_b.p_low', -1.0, ['daq.pressure.chamber_b.p_low', '-1.0']),
    ('daq.pressure.chamber_a.p_high', {'value': 100.0, 'unit': 'psi', 'source': 'x'},
     ['daq.pressure.chamber_a.p_high', "'psi'", "'Pa'"]),
    ('daq.pressure.supply.tolerance', 0.6, ['daq.pressure.supply', 'valid band', '5.1']),
    ('daq.pressure.supply.p_high', 5.0e5, ['p_high', 'saturate']),
    ('daq.encoder.resolution', 0.0, ['daq.encoder.resolution', '0.0']),
    ('daq.encoder.direction', 0, ['daq.encoder.direction']),
    ('daq.encoder.offset', 0.7, ['daq.encoder.offset', '0.7']),
    ('rate', 500.0, ['rate', 'inconsistent']),
    ('safety.safe_state', 'open', ['safety.safe_state', "'open'", 'hold, vent']),
    ('safety.watchdog_period', 0.001, ['safety.watchdog_period', '0.001']),
    ('safety.soft_limit', 0.4, ['safety.soft_limit', '0.4']),
    ('safety.supply_min', 6.0e5, ['safety.supply_min', '600000']),
    ('safety.max_speed', float('nan'), ['safety.max_speed', 'nan']),
    ('backend', 'labjack', ['backend', "'labjack'"]),
    ('cylinder', 'nonexistent', ['nonexistent']),
    ('safety.extra', 1, ['unknown key', 'extra']),
    ('safety.stroke_margin', -0.001, ['safety.stroke_margin', '-0.001']),
    ('safety.stall_force', 0.0, ['safety.stall_force', '0.0']),
    ('safety.stall_time', 0.0005, ['safety.stall_time', '0.0005']),
    ('safety.max_overruns', 0, ['safety.max_overruns', '0', '[1, 100000]']),
    ('safety.hardware_watchdog', 'maybe', ['safety.hardware_watchdog', "'maybe'", 'required']),
    ('safety.hardware_watchdog_timeout', 5.0, ['safety.hardware_watchdog_timeout', '5.0']),
    ('safety.homing.end', 'c', ['safety.homing.end', "'c'", 'a, b']),
    ('safety.homing.speed', 0.0, ['safety.homing.speed', '0.0']),
    ('safety.homing.required', 'yes', ['safety.homing.required', "'yes'", 'true or false']),
    ('safety.homing.timeout', -1.0, ['safety.homing.timeout', '-1.0']),
])
def test_bad_rig_config_is_refused_naming_file_field_and_value(tmp_path: Path, field: str,
                                                               value: Any,
                                                               words: list[str]) -> None:
    path = _write(tmp_path, _set(field, value))
    with pytest.raises(ConfigError) as info:
        load_rig(path)
    message = str(info.value)
    assert str(path) in message or 'nonexistent' in message
    for word in words:
        assert word in message, (word, message)


def test_missing_field_is_refused(tmp_path: Path) -> None:
    path = _write(tmp_path, lambda d: d['safety'].pop('watchdog_period'))
    with pytest.raises(ConfigError, match='missing field safety.watchdog_period'):
        load_rig(path)


# -- NI-DAQmx backend: start-up errors and the task set-up, against a stand-in module --------

def test_missing_nidaqmx_package_is_named(monkeypatch: pytest.MonkeyPatch) -> None:
    real_import = builtins.__import__

    def no_nidaqmx(name: str, *args: Any, **kwargs: Any) -> Any:
        if name == 'nidaqmx' or name.startswith('nidaqmx.'):
            raise ImportError(f'No module named {name!r}')
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, '__import__', no_nidaqmx)
    loop = RigHardware(load_rig('rig_ni_pcie6365'))
    with pytest.raises(HardwareUnavailable, match=r"'nidaqmx'.*pip install"):
        loop.start()


class _FakeNi:
    """A stand-in for the nidaqmx package: records calls, serves canned readings."""

    def __init__(self, devices=('Dev1',), driver=True, refuse_hw=False,
                 watchdog=True) -> None:
        ni = self
        self.calls: list[tuple] = []
        self.watchdog_expired = False
        self.counts = 1234.0
        self.volts = [1.0, 2.0, 3.0]

        class Error(Exception):
            pass

        class DaqError(Error):
            pass

        class DaqNotFoundError(Error):
            pass

        self.errors = types.SimpleNamespace(Error=Error, DaqError=DaqError,
                                            DaqNotFoundError=DaqNotFoundError)

        def enum_of(name: str, members: str) -> type:
            return enum.Enum(name, members)

        self.constants = types.SimpleNamespace(
            TerminalConfiguration=enum_of('TerminalConfiguration', 'RSE NRSE DIFF PSEUDO_DIFF'),
            VoltageUnits=enum_of('VoltageUnits', 'VOLTS'),
            EncoderType=enum_of('EncoderType', 'X_1 X_2 X_4 TWO_PULSE_COUNTING'),
            LengthUnits=enum_of('LengthUnits', 'METERS INCHES TICKS'),
            LineGrouping=enum_of('LineGrouping', 'CHAN_PER_LINE CHAN_FOR_ALL_LINES'),
            Level=enum_of('Level', 'HIGH LOW TRISTATE NO_CHANGE'),
            AcquisitionType=enum_of('AcquisitionType', 'FINITE CONTINUOUS HW_TIMED_SINGLE_POINT'))

        class System:
            @staticmethod
            def local() -> Any:
                if not driver:
                    raise DaqNotFoundError('Could not find an installation of NI-DAQmx.')
                return types.SimpleNamespace(
                    devices=[types.SimpleNamespace(name=n) for n in devices])

        class Device:
            def __init__(self, name: str) -> None:
                self.product_type = 'PCIe-6365'

        class WatchdogTask:
            def __init__(self, device_name: str, task_name: str = '', timeout: float = 10
                         ) -> None:
                if not watchdog:
                    raise DaqError('Requested value is not a supported value for this property')
                self.name = task_name
                ni.calls.append((task_name, 'WatchdogTask', (device_name,), {'timeout': timeout}))

            def cfg_watchdog_do_expir_states(self, states: list) -> list:
                ni.calls.append((self.name, 'cfg_watchdog_do_expir_states', (list(states),), {}))
                return []

            @property
            def expired(self) -> bool:
                return ni.watchdog_expired

            def __getattr__(self, method: str) -> Any:   # start, reset_timer, close, ...
                return lambda: ni.calls.append((self.name, method, (), {}))

        self.system = types.SimpleNamespace(System=System, Device=Device,
                                            WatchdogTask=WatchdogTask)
        self.types = types.SimpleNamespace(DOExpirationState=collections.namedtuple(
            'DOExpirationState', ['physical_channel', 'expiration_state']))

        class Collection:
            def __init__(self, task: 'Task', kind: str) -> None:
                self.task, self.kind = task, kind

            def __getattr__(self, method: str) -> Any:
                def add(*args: Any, **kwargs: Any) -> Any:
                    ni.calls.append((self.task.name, method, args, kwargs))
                    return types.SimpleNamespace()
                return add

        class Timing:
            def __init__(self, task: 'Task') -> None:
                self.task = task

            def cfg_samp_clk_timing(self, rate: float, **kwargs: Any) -> None:
                ni.calls.append((self.task.name, 'cfg_samp_clk_timing', (rate,), kwargs))
                self.task.timed = True

        class Task:
            def __init__(self, name: str = '') -> None:
                self.name, self.timed = name, False
                self.ai_channels = Collection(self, 'ai')
                self.ci_channels = Collection(self, 'ci')
                self.do_channels = Collection(self, 'do')
                self.timing = Timing(self)
                self.in_stream = self.out_stream = self

            def start(self) -> None:
                if refuse_hw and self.timed:
                    raise DaqError('Specified property is not supported by the device')
                ni.calls.append((self.name, 'start', (), {}))

            def close(self) -> None:
                ni.calls.append((self.name, 'close', (), {}))

        self.Task = Task

        class AnalogMultiChannelReader:
            def __init__(self, stream: Any) -> None:
                pass

            def read_one_sample(self, data: Any, timeout: float) -> None:
                data[:] = ni.volts

        class CounterReader:
            def __init__(self, stream: Any) -> None:
                pass

            def read_one_sample_double(self, timeout: float) -> float:
                return ni.counts

        class DigitalMultiChannelWriter:
            def __init__(self, stream: Any) -> None:
                pass

            def write_one_sample_one_line(self, data: Any, timeout: float) -> None:
                ni.calls.append(('do', 'write', (tuple(bool(x) for x in data),), {}))

        self.stream_readers = types.SimpleNamespace(
            AnalogMultiChannelReader=AnalogMultiChannelReader, CounterReader=CounterReader)
        self.stream_writers = types.SimpleNamespace(
            DigitalMultiChannelWriter=DigitalMultiChannelWriter)


def test_missing_driver_is_named() -> None:
    backend = NidaqmxBackend(load_rig('rig_ni_pcie6365'), module=_FakeNi(driver=False))
    with pytest.raises(HardwareUnavailable, match='NI-DAQmx driver is not installed'):
        backend.connect()


def test_missing_device_is_named() -> None:
    backend = NidaqmxBackend(load_rig('rig_ni_pcie6365'), module=_FakeNi(devices=('Dev3',)))
    with pytest.raises(HardwareUnavailable, match=r"'Dev1' not found; devices present: Dev3"):
        backend.connect()


def test_hardware_timed_setup_and_scaled_reads() -> None:
    ni = _FakeNi()
    cfg = load_rig('rig_ni_pcie6365')
    loop = RigHardware(cfg, NidaqmxBackend(cfg, module=ni), clock=lambda: 5.0)
    loop.start()
    assert loop.hardware_timed and loop.backend.hardware_id == 'Dev1 (PCIe-6365)'
    calls = {(task, method): kwargs for task, method, _, kwargs in ni.calls}
    ai_clock = calls[('rig_ni_pcie6365_ai', 'cfg_samp_clk_timing')]
    ci_clock = calls[('rig_ni_pcie6365_ci', 'cfg_samp_clk_timing')]
    assert ai_clock['sample_mode'].name == 'HW_TIMED_SINGLE_POINT'
    assert ci_clock['source'] == '/Dev1/ai/SampleClock'
    encoder = calls[('rig_ni_pcie6365_ci', 'add_ci_lin_encoder_chan')]
    assert encoder['decoding_type'].name == 'X_4' and encoder['units'].name == 'TICKS'
    assert calls[('rig_ni_pcie6365_ai', 'add_ai_voltage_chan')]['terminal_config'].name == 'RSE'
    starts = [task for task, method, _, _ in ni.calls if method == 'start']
    assert starts.index('rig_ni_pcie6365_ci') < starts.index('rig_ni_pcie6365_ai')
    s = loop.read()
    # hand-computed: 0.020372 m + 1234 * 10 um; 25 psi/V above 0.5 V
    assert s.y == pytest.approx(0.020372 + 0.01234)
    assert s.pa == pytest.approx(12.5 * 6894.757293168361)
    assert s.pb == pytest.approx(37.5 * 6894.757293168361)
    assert s.t == 0.0 and loop.read().t == pytest.approx(1e-3)
    loop.shutdown()
    assert ni.calls[-5][1] == 'write' and ni.calls[-5][2] == ((False,) * 4,)
    assert [m for _, m, _, _ in ni.calls[-4:]] == ['close'] * 4


def test_hardware_watchdog_setup_feed_expiry_and_clear() -> None:
    """Check the card's timer holds the four valve lines' safe levels, and its life cycle."""
    ni = _FakeNi()
    ni.volts = [2.0, 2.0, 4.0]   # supply 87.5 psia = 603 kPa: above supply_min
    cfg = load_rig('rig_ni_pcie6365')
    clock = [5.0]
    rig = RigHardware(cfg, NidaqmxBackend(cfg, module=ni), clock=lambda: clock[0])
    rig.start()
    calls = [(task, method, args, kwargs) for task, method, args, kwargs in ni.calls
             if task == 'rig_ni_pcie6365_watchdog']
    assert calls[0] == ('rig_ni_pcie6365_watchdog', 'WatchdogTask', ('Dev1',),
                        {'timeout': cfg.safety.hardware_watchdog_timeout})
    (states,) = calls[1][2]
    assert [(s.physical_channel, s.expiration_state.name) for s in states] == [
        (f'Dev1/port0/line{i}', 'LOW') for i in range(4)]   # hold: all de-energised
    assert calls[2][1] == 'start'
    assert ni.calls.index(('rig_ni_pcie6365_do', 'start', (), {})) < ni.calls.index(calls[0])
    n = len(ni.calls)
    rig.read()
    rig.apply((True, False, True, False))
    assert ('rig_ni_pcie6365_watchdog', 'reset_timer', (), {}) in ni.calls[n:]
    ni.watchdog_expired = True           # the card timed out (the process was stalled)
    clock[0] += 1.0
    rig.read()
    status = rig.status()
    assert status.fault == 'hardware_watchdog' and status.values['outputs'] == '0000'
    assert status.values['hardware_watchdog'] == 'expired' and status.values['outputs_confirmed']
    n = len(ni.calls)
    ok, message = rig.reset_safety()
    assert ok, message
    assert [m for _, m, _, _ in ni.calls[n:]] == ['clear_expiration', 'reset_timer']
    ni.watchdog_expired = False
    rig.read()
    assert rig.trip is None
    rig.shutdown()


def test_card_without_a_watchdog_timer_is_refused_naming_the_setting() -> None:
    cfg = load_rig('rig_ni_pcie6365')
    ni = _FakeNi(watchdog=False)
    rig = RigHardware(cfg, NidaqmxBackend(cfg, module=ni))
    with pytest.raises(HardwareUnavailable, match='safety.hardware_watchdog: off'):
        rig.start()
    assert ni.calls[-1][1] == 'close'   # every task opened was closed again


def test_auto_timing_falls_back_to_software() -> None:
    ni = _FakeNi(refuse_hw=True)
    backend = NidaqmxBackend(load_rig('rig_ni_pcie6365'), module=ni)
    backend.connect()
    assert not backend.hardware_timed and 'refused' in backend.timing_note


def test_hardware_timing_refused_is_an_error(tmp_path: Path) -> None:
    cfg = load_rig(_write(tmp_path, _set('daq.timing', 'hardware')))
    backend = NidaqmxBackend(cfg, module=_FakeNi(refuse_hw=True))
    with pytest.raises(HardwareUnavailable, match='hardware-timed'):
        backend.connect()


def test_make_backend_imports_nothing_for_sim() -> None:
    assert make_backend(load_rig('rig_sim')).name == 'sim'
    with pytest.raises(ValueError, match='unknown backend'):
        make_backend(load_rig('rig_sim'), 'labjack')


def test_backend_uses_only_names_the_real_nidaqmx_has() -> None:
    """Where NI's package is installed, every constant and method the backend uses exists."""
    ni = pytest.importorskip('nidaqmx')
    import nidaqmx.constants as c
    import nidaqmx.stream_readers as readers
    import nidaqmx.stream_writers as writers
    channels = pytest.importorskip('nidaqmx.task.channels')  # the nidaqmx >= 1.0 layout
    collections = pytest.importorskip('nidaqmx.task.collections')
    CIChannel = channels.CIChannel
    AIChannelCollection = collections.AIChannelCollection
    CIChannelCollection = collections.CIChannelCollection
    DOChannelCollection = collections.DOChannelCollection
    for name in ('RSE', 'NRSE', 'DIFF', 'PSEUDO_DIFF'):
        assert name in c.TerminalConfiguration.__members__
    for name in ('X_1', 'X_2', 'X_4'):
        assert name in c.EncoderType.__members__
    assert c.LengthUnits.TICKS and c.LineGrouping.CHAN_PER_LINE and c.VoltageUnits.VOLTS
    assert c.AcquisitionType.HW_TIMED_SINGLE_POINT
    assert hasattr(CIChannel, 'ci_encoder_a_input_term')
    assert hasattr(CIChannel, 'ci_encoder_b_input_term')
    for cls, method in ((AIChannelCollection, 'add_ai_voltage_chan'),
                        (CIChannelCollection, 'add_ci_lin_encoder_chan'),
                        (DOChannelCollection, 'add_do_chan'),
                        (readers.AnalogMultiChannelReader, 'read_one_sample'),
                        (readers.CounterReader, 'read_one_sample_double'),
                        (writers.DigitalMultiChannelWriter, 'write_one_sample_one_line')):
        assert hasattr(cls, method), (cls, method)
    assert hasattr(ni.errors, 'DaqNotFoundError') and hasattr(ni.system.System, 'local')
    import inspect

    import nidaqmx.system
    import nidaqmx.types
    watchdog = nidaqmx.system.WatchdogTask
    parameters = list(inspect.signature(watchdog).parameters)
    assert parameters[:3] == ['device_name', 'task_name', 'timeout']
    for method in ('cfg_watchdog_do_expir_states', 'start', 'reset_timer', 'clear_expiration',
                   'expired', 'close'):
        assert hasattr(watchdog, method), method
    assert nidaqmx.types.DOExpirationState._fields == ('physical_channel', 'expiration_state')
    assert c.Level.HIGH and c.Level.LOW
