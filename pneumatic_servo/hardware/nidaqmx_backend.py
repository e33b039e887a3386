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
NI-DAQmx backend (NI's official `nidaqmx` package, the optional extra `[nidaqmx]`).

Three tasks on the configured device: an AI task with the three pressure sensors (voltage,
RSE/NRSE/DIFF per config), a CI task with the quadrature encoder as a linear-encoder channel
in ticks (X1/X2/X4 decoding; the config's calibration turns ticks into metres), and an
on-demand DO task with the four valve lines, so that a write (the safe state above all) reaches
the valves at once, not on a clock edge.

Timing: with `daq.timing: hardware` or `auto` the AI task runs hardware-timed single-point at
the config rate and the counter samples on the AI sample clock (`/<dev>/ai/SampleClock`), so
both readings of a sample are taken on the same hardware edge and `read()` blocks until it.
If the device refuses that (`auto` only), both tasks are read on demand and the loop paces
itself on the steady clock; its measured period statistics are in the loop's status.

Hardware watchdog: `arm_watchdog()` creates the card's watchdog timer task
(`nidaqmx.system.WatchdogTask` on the device) with a DO expiration state per valve line (the
configured safe state: LOW for a de-energised valve, HIGH for an energised one) and starts it;
`feed_watchdog()` resets its timer every period. If the process hangs, is killed or loses the
CPU for longer than the timeout, the card itself drives the lines to their expiration states
and holds them there until `clear_watchdog()` (the reset path) clears the expiry.

`nidaqmx` is imported in `connect()` only; without it, without the NI-DAQmx driver, or without
the device, `connect()` raises HardwareUnavailable naming what is missing.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from pneumatic_servo.hardware.base import HardwareBackend, HardwareUnavailable, RawSample
from pneumatic_servo.hardware.config import RigConfig
from pneumatic_servo.signals import ALL_CLOSED, ValveCommand

_DECODING = {'X1': 'X_1', 'X2': 'X_2', 'X4': 'X_4'}


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


class NidaqmxBackend(HardwareBackend):
    """The rig on an NI X-series (or similar) card through NI-DAQmx."""

    name = 'nidaqmx'

    def __init__(self, config: RigConfig, *, module: Any = None) -> None:
        """Prepare for `config`; `module` replaces the imported nidaqmx package (tests)."""
        self._cfg = config
        self._module = module
        self._tasks: list[Any] = []
        self._hw = False
        self._product = 'unknown product'
        self._k = 0
        self._t0 = 0.0
        self._buf = np.zeros(len(config.pressure.channels), dtype=np.float64)
        self._ai_reader: Any = None
        self._ci_reader: Any = None
        self._do_writer: Any = None
        self._ni: Any = None
        self._watchdog: Any = None
        self.timing_note = ''

    @property
    def hardware_timed(self) -> bool:
        """Return True once connect() got the hardware-timed single-point configuration."""
        return self._hw

    @property
    def hardware_id(self) -> str:
        """Device name and NI product type."""
        return f'{self._cfg.device} ({self._product})'

    def _import(self) -> Any:
        if self._module is not None:
            return self._module
        try:
            import nidaqmx
            import nidaqmx.constants
            import nidaqmx.errors
            import nidaqmx.stream_readers
            import nidaqmx.stream_writers
            import nidaqmx.system
            import nidaqmx.types
        except ImportError as exc:
            raise HardwareUnavailable(
                f"{self._cfg.file}: backend 'nidaqmx' needs NI's Python package 'nidaqmx', "
                f'which is not installed ({exc}); install it with '
                f'pip install "nidaqmx>=0.9" (the [nidaqmx] extra of this package), or run '
                f'with backend: sim') from exc
        return nidaqmx

    def _check_device(self, ni: Any) -> None:
        device = self._cfg.device
        try:
            names = [d.name for d in ni.system.System.local().devices]
        except ni.errors.DaqNotFoundError as exc:
            raise HardwareUnavailable(
                f'the NI-DAQmx driver is not installed ({_first_line(exc)}); install NI-DAQmx '
                f"for this OS (python -m nidaqmx installdriver, or NI's driver packages)"
            ) from exc
        except ni.errors.Error as exc:
            raise HardwareUnavailable(f'NI-DAQmx cannot list the devices: '
                                      f'{_first_line(exc)}') from exc
        if device not in names:
            raise HardwareUnavailable(
                f'{self._cfg.file}: NI device daq.device = {device!r} not found; devices '
                f'present: {", ".join(names) or "none"} (see NI MAX or nidaqmx.system.'
                f"System.local().devices; set daq.device to the card's name)")
        self._product = str(ni.system.Device(device).product_type)

    def _build(self, ni: Any, hardware: bool) -> None:
        """Create, configure and start the AI, CI and DO tasks."""
        c = ni.constants
        cfg = self._cfg
        enc, pr = cfg.encoder, cfg.pressure
        ai = ni.Task(f'{cfg.name}_ai')
        self._tasks.append(ai)
        for channel in pr.channels:
            ai.ai_channels.add_ai_voltage_chan(
                channel, terminal_config=c.TerminalConfiguration[pr.terminal_config],
                min_val=pr.input_min, max_val=pr.input_max, units=c.VoltageUnits.VOLTS)
        ci = ni.Task(f'{cfg.name}_ci')
        self._tasks.append(ci)
        chan = ci.ci_channels.add_ci_lin_encoder_chan(
            enc.counter, decoding_type=c.EncoderType[_DECODING[enc.decoding]],
            units=c.LengthUnits.TICKS, initial_pos=0.0)
        chan.ci_encoder_a_input_term = enc.a_input
        chan.ci_encoder_b_input_term = enc.b_input
        do = ni.Task(f'{cfg.name}_do')
        self._tasks.append(do)
        do.do_channels.add_do_chan(','.join(cfg.valve_lines),
                                   line_grouping=c.LineGrouping.CHAN_PER_LINE)
        if hardware:
            ai.timing.cfg_samp_clk_timing(cfg.rate,
                                          sample_mode=c.AcquisitionType.HW_TIMED_SINGLE_POINT)
            ci.timing.cfg_samp_clk_timing(cfg.rate, source=f'/{cfg.device}/ai/SampleClock',
                                          sample_mode=c.AcquisitionType.HW_TIMED_SINGLE_POINT)
        do.start()
        ci.start()  # armed before the AI task starts the shared sample clock
        ai.start()
        self._ai_reader = ni.stream_readers.AnalogMultiChannelReader(ai.in_stream)
        self._ci_reader = ni.stream_readers.CounterReader(ci.in_stream)
        self._do_writer = ni.stream_writers.DigitalMultiChannelWriter(do.out_stream)
        self._hw = hardware

    def connect(self) -> None:
        """Check package, driver and device, then start the tasks with all lines low."""
        ni = self._import()
        self._ni = ni
        self._check_device(ni)
        want_hw = self._cfg.timing != 'software'
        try:
            self._build(ni, want_hw)
        except ni.errors.DaqError as exc:
            self._close_tasks()
            if not want_hw or self._cfg.timing == 'hardware':
                raise HardwareUnavailable(
                    f'{self.hardware_id}: cannot start the DAQ tasks'
                    f'{" hardware-timed" if want_hw else ""}: {_first_line(exc)} (check the '
                    f'channel names in {self._cfg.file}; daq.timing: auto falls back to '
                    f'software timing)') from exc
            self.timing_note = (f'hardware-timed single point refused ({_first_line(exc)}); '
                                f'software-timed')
            try:
                self._build(ni, False)
            except ni.errors.DaqError as exc2:
                self._close_tasks()
                raise HardwareUnavailable(f'{self.hardware_id}: cannot start the DAQ tasks: '
                                          f'{_first_line(exc2)}') from exc2
        self.write(ALL_CLOSED)
        self._k = 0
        self._t0 = time.monotonic()

    def read(self) -> RawSample:
        """Read the three volts and the count (waiting for the sample clock if hardware-timed)."""
        timeout = max(0.1, 100.0 / self._cfg.rate)
        self._ai_reader.read_one_sample(self._buf, timeout=timeout)
        counts = self._ci_reader.read_one_sample_double(timeout=timeout)
        if self._hw:
            t = self._k / self._cfg.rate
        else:
            t = time.monotonic() - self._t0
        self._k += 1
        volts = self._buf.tolist()
        return RawSample(t=t, counts=float(counts), volts=(volts[0], volts[1], volts[2]))

    def write(self, lines: ValveCommand) -> None:
        """Drive V1..V4 on demand."""
        self._do_writer.write_one_sample_one_line(np.array(lines, dtype=bool), timeout=0.1)

    def _close_tasks(self) -> None:
        tasks, self._tasks = self._tasks, []
        for task in reversed(tasks):
            try:
                task.close()
            except Exception:  # noqa: BLE001 - closing what could be opened; nothing to report
                pass
        self._ai_reader = self._ci_reader = self._do_writer = self._watchdog = None

    def close(self) -> None:
        """Clear the tasks and the watchdog task (static DO lines keep their last level)."""
        self._close_tasks()

    def arm_watchdog(self, timeout: float, safe_state: ValveCommand) -> bool:
        """Create and start the card's watchdog timer task with the safe state per DO line."""
        ni = self._ni
        level = ni.constants.Level
        states = [ni.types.DOExpirationState(physical_channel=line,
                                             expiration_state=level.HIGH if on else level.LOW)
                  for line, on in zip(self._cfg.valve_lines, safe_state, strict=True)]
        try:
            task = ni.system.WatchdogTask(self._cfg.device, f'{self._cfg.name}_watchdog',
                                          timeout=timeout)
        except ni.errors.DaqError as exc:
            raise HardwareUnavailable(
                f'{self.hardware_id}: no watchdog timer ({_first_line(exc)}); with a card '
                f'without one set safety.hardware_watchdog: off in {self._cfg.file} and wire an '
                f'external watchdog relay in the valve supply') from exc
        self._tasks.append(task)
        try:
            task.cfg_watchdog_do_expir_states(states)
            task.start()
        except ni.errors.DaqError as exc:
            raise HardwareUnavailable(f'{self.hardware_id}: cannot start the watchdog timer '
                                      f'on {", ".join(self._cfg.valve_lines)}: '
                                      f'{_first_line(exc)}') from exc
        self._watchdog = task
        return True

    def feed_watchdog(self) -> bool:
        """Reset the card's watchdog timer; return False if it has expired."""
        if self._watchdog.expired:
            return False
        self._watchdog.reset_timer()
        return True

    def watchdog_expired(self) -> bool:
        """Return the card's watchdog `expired` flag."""
        return bool(self._watchdog.expired)

    def clear_watchdog(self) -> None:
        """Clear the card's expiry (the lines unlock at their safe level) and restart it."""
        self._watchdog.clear_expiration()
        self._watchdog.reset_timer()
