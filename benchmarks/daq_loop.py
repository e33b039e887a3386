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
Sim-backend rig at 1 kHz in the control loop: period jitter and each fault's safe-output latency.

Run: `python benchmarks/daq_loop.py [--seconds S] [--trials N] [--rig rig_sim]`. Prints the
loop period p50/p99/max and the |period - 1 ms| jitter of (a) a bare `time.sleep` deadline loop
(the baseline: what the OS timer gives alone), (b) the loop's `Pacer` (sleep, then spin) with no
work, and (c) `RigHardware` (sim backend: plant step, counts/volts, calibration, safety, the
emulated card's watchdog fed) inside `ControlLoop` with `Pacer(1 ms)` and a command every
period, all on the steady clock. Then, per fault, over N trials with the loop running in real
time: the time from the detection (the trip's clock time) to the safe state written to the sim
backend's lines (p50, max, us), and how many periods after the fault first showed that was.
Last, the hardware watchdog: the loop thread stops (no shutdown), and the emulated card's own
timer thread expires it; printed: last feed -> safe lines (p50, max) against the timeout.
No asserts: figures only.
"""

import argparse
import math
import threading
import time
from typing import Callable

from pneumatic_servo.hardware.config import load_rig, RigConfig
from pneumatic_servo.hardware.rig import RigHardware
from pneumatic_servo.hardware.sim import SimBackend, SimCard
from pneumatic_servo.loop.control_loop import ControlLoop, OVERRUN_FACTOR, Pacer
from pneumatic_servo.signals import Reference, ValveCommand

FILL_BOTH: ValveCommand = (True, False, True, False)
PUSH_B: ValveCommand = (True, False, False, True)
#: The period of the emulated card's timer thread [s].
CARD_TICK_S = 1e-3


def _pct(values: list[float], q: float) -> float:
    return values[max(0, math.ceil(q / 100.0 * len(values)) - 1)]


def _stats(periods: list[float], dt: float) -> str:
    s = sorted(periods)
    jitter = sorted(abs(p - dt) for p in periods)
    late = sum(1 for p in periods if p > OVERRUN_FACTOR * dt)
    return (f'period p50 {_pct(s, 50) * 1e3:7.4f} p99 {_pct(s, 99) * 1e3:7.4f} max '
            f'{s[-1] * 1e3:7.3f} ms | jitter p50 {_pct(jitter, 50) * 1e6:6.1f} p99 '
            f'{_pct(jitter, 99) * 1e6:7.1f} max {jitter[-1] * 1e6:8.1f} us | overruns {late}')


def bare_sleep(n: int, dt: float) -> list[float]:
    """Deadline loop with time.sleep only: the baseline."""
    stamps = []
    deadline = time.monotonic()
    for _ in range(n):
        deadline += dt
        remaining = deadline - time.monotonic()
        if remaining > 0:
            time.sleep(remaining)
        stamps.append(time.monotonic())
    return [b - a for a, b in zip(stamps, stamps[1:], strict=False)]


def pacer_only(n: int, dt: float) -> list[float]:
    """Return the periods of the loop's Pacer with no work."""
    pacer = Pacer(dt)
    pacer.start()
    stamps = []
    for _ in range(n):
        pacer.wait()
        stamps.append(time.monotonic())
    return [b - a for a, b in zip(stamps, stamps[1:], strict=False)]


class _Constant:
    """Reference and controller: hold `command` (what a fault trial's controller does)."""

    def __init__(self, command: ValveCommand, delay: float = 0.0) -> None:
        self.command = command
        self.delay = delay

    def reference(self, sample):
        return Reference(sample.t, 0.222, 0.0, 0.0)

    def step(self, sample, ref, truth=None):
        if self.delay:
            time.sleep(self.delay)
        return self.command

    def internals(self):
        return {}


class _Stamps:
    """A recorder keeping the sample clock times (period statistics of the whole loop)."""

    def __init__(self) -> None:
        self.t: list[float] = []

    def record(self, *args) -> None:
        self.t.append(time.monotonic())


def rig_in_loop(cfg: RigConfig, n: int) -> list[float]:
    """Return the periods of RigHardware in ControlLoop with Pacer(dt), a command every period."""
    rig = RigHardware(cfg, SimBackend(cfg))
    rig.start()
    k = _Constant(FILL_BOTH)
    stamps = _Stamps()
    ControlLoop(rig, k, k, [stamps], dt=cfg.dt, pacer=Pacer(cfg.dt)).run(n)
    status = rig.status()
    rig.shutdown()
    if status.fault is not None:
        print(f'  (tripped during the run: {status.message})')
    return [b - a for a, b in zip(stamps.t, stamps.t[1:], strict=False)]


def _clock_backwards(rig: RigHardware) -> None:
    real = rig._clock
    rig._clock = lambda: real() - 1.0  # noqa: SLF001 - the fault: the rig's own clock breaks


#: fault id -> (command, controller delay [s], injection at the start period)
FAULTS: dict[str, tuple[ValveCommand, float, Callable[[SimBackend, RigHardware], None]]] = {
    'sensor_nan': (FILL_BOTH, 0.0, lambda b, r: b.inject_volts('chamber_b', math.nan)),
    'sensor_range': (FILL_BOTH, 0.0, lambda b, r: b.inject_volts('chamber_a', 0.05)),
    'supply_low': (FILL_BOTH, 0.0, lambda b, r: b.inject_supply_drop(4.0e5)),
    'encoder_jump': (FILL_BOTH, 0.0, lambda b, r: b.inject_encoder_jump(600)),
    'encoder_range': (FILL_BOTH, 0.0, lambda b, r: b.inject_encoder_jump(-30000)),
    'encoder_stall': (PUSH_B, 0.0, lambda b, r: b.inject_encoder_freeze()),
    'timestamp': (FILL_BOTH, 0.0, lambda b, r: b.inject_timestamp(math.nan)),
    'clock': (FILL_BOTH, 0.0, lambda b, r: _clock_backwards(r)),
    'exception': (FILL_BOTH, 0.0, lambda b, r: b.inject_read_error(OSError('read timed out'))),
    'watchdog': (FILL_BOTH, 0.0, lambda b, r: None),   # the controller stops answering
    'loop_overrun': (FILL_BOTH, 0.0, lambda b, r: None),   # the controller becomes slow
}
START = 50


def fault_latency(cfg: RigConfig, fault: str, trials: int) -> tuple[list[float], list[int]]:
    """Per trial: detection -> safe lines written [s], and periods from the fault to it."""
    command, _, inject = FAULTS[fault]
    seconds, samples = [], []
    for _ in range(trials):
        backend = SimBackend(cfg)
        rig = RigHardware(cfg, backend)
        rig.start()
        k = _Constant(command)
        loop = ControlLoop(rig, k, k, dt=cfg.dt, pacer=Pacer(cfg.dt))
        loop.run(START)
        inject(backend, rig)
        if fault == 'watchdog':
            loop.budget = 1e-9   # every update late: no fresh command reaches the rig
        if fault == 'loop_overrun':
            k.delay = 2 * cfg.dt
        loop.run(None, should_stop=lambda: rig.trip is not None or loop.k > START + 5000)
        trip = rig.trip
        rig.shutdown()
        if trip is None or trip.fault.value != fault:
            print(f'  {fault}: trial tripped {trip.fault.value if trip else "nothing"}')
            continue
        stamp = next(t for _, t, lines in reversed(backend.line_changes)
                     if lines == cfg.safety.safe_state and t >= trip.time)
        seconds.append(stamp - trip.time)
        samples.append(loop.k - START - 1)   # 0: tripped in the period the fault first showed
    return seconds, samples


def card_latency(cfg: RigConfig, trials: int) -> list[float]:
    """Per trial: the last feed -> the emulated card's safe lines, the loop thread stopped."""
    out = []
    for _ in range(trials):
        card = SimCard(time.monotonic, timer_period=CARD_TICK_S)
        backend = SimBackend(cfg, card=card)
        rig = RigHardware(cfg, backend)
        rig.start()
        k = _Constant(FILL_BOTH)
        loop = ControlLoop(rig, k, k, dt=cfg.dt, pacer=Pacer(cfg.dt))
        thread = threading.Thread(target=loop.run, args=(START,))
        thread.start()
        thread.join()   # the loop thread is gone: nothing feeds the card any more
        while not card.expired:
            time.sleep(CARD_TICK_S)
        out.append(card.expired_at - card.last_feed)
        rig.shutdown()
    return out


def _fmt_us(values: list[float]) -> str:
    s = sorted(values)
    return f'p50 {_pct(s, 50) * 1e6:7.1f} max {s[-1] * 1e6:8.1f} us' if s else 'no trial'


def main() -> None:
    """Print the figures."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    p.add_argument('--seconds', type=float, default=3.0, help='duration of each timing run')
    p.add_argument('--trials', type=int, default=10, help='trials per fault')
    p.add_argument('--rig', default='rig_sim')
    args = p.parse_args()
    cfg = load_rig(args.rig)
    dt = cfg.dt
    n = int(args.seconds / dt)
    print(f'{n} periods of {dt * 1e3:g} ms per run, steady clock (time.monotonic)')
    print(f'(a) bare sleep loop (baseline)    : {_stats(bare_sleep(n, dt), dt)}')
    print(f'(b) Pacer, no work                : {_stats(pacer_only(n, dt), dt)}')
    print(f'(c) RigHardware in ControlLoop    : {_stats(rig_in_loop(cfg, n), dt)}')
    print(f'fault -> safe output, {args.trials} trials each (loop at {1 / dt:g} Hz):')
    for fault in FAULTS:
        seconds, samples = fault_latency(cfg, fault, args.trials)
        span = f'{min(samples)}..{max(samples)}' if samples else '-'
        print(f'  {fault:14s} detection -> safe lines {_fmt_us(seconds)}; '
              f'periods after the fault: {span}')
    timeout = cfg.safety.hardware_watchdog_timeout
    if timeout is not None:
        seconds = card_latency(cfg, args.trials)
        s = sorted(seconds)
        print(f'  hardware_watchdog (loop thread stopped, emulated card, timer tick '
              f'{CARD_TICK_S * 1e3:g} ms): last feed -> safe lines p50 {_pct(s, 50) * 1e3:.2f} '
              f'max {s[-1] * 1e3:.2f} ms (timeout {timeout * 1e3:g} ms)')


if __name__ == '__main__':
    main()
