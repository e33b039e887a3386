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
Sim-backend DAQ loop at 1 kHz: period jitter and the watchdog's detection-to-safe latency.

Run: `python benchmarks/daq_loop.py [--seconds S] [--trials N] [--rig rig_sim]`. Prints the
loop period p50/p99/max and the |period - 1 ms| jitter of (a) a bare `time.sleep` deadline loop
(the baseline: what the OS timer gives alone), (b) the loop's own sleep-then-spin timer with no
work, and (c) the full `RigHardware` (sim backend: plant step, counts/volts, calibration, safety)
with a command applied every period, all on the steady clock (`time.monotonic`). Then, over N
trials, the time from the watchdog deadline (last command + watchdog period) to the safe state
being written to the sim backend's lines, and the same in samples. No asserts: figures only.
"""

import argparse
import math
import time

from pneumatic_servo.hardware import rig as loop_module
from pneumatic_servo.hardware.config import load_rig
from pneumatic_servo.hardware.rig import RigHardware
from pneumatic_servo.hardware.sim import SimBackend

FILL_BOTH = (True, False, True, False)


def _stats(periods: list[float], dt: float) -> str:
    s = sorted(periods)
    jitter = sorted(abs(p - dt) for p in periods)

    def pct(values: list[float], q: float) -> float:
        return values[max(0, math.ceil(q / 100.0 * len(values)) - 1)]

    late = sum(1 for p in periods if p > loop_module.OVERRUN_FACTOR * dt)
    return (f'period p50 {pct(s, 50) * 1e3:7.4f} p99 {pct(s, 99) * 1e3:7.4f} max '
            f'{s[-1] * 1e3:7.3f} ms | jitter p50 {pct(jitter, 50) * 1e6:6.1f} p99 '
            f'{pct(jitter, 99) * 1e6:7.1f} max {jitter[-1] * 1e6:8.1f} us | overruns {late}')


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


def spin_timer(n: int, dt: float) -> list[float]:
    """Return the loop's timer (sleep to SPIN_S before the deadline, then spin) with no work."""
    stamps = []
    deadline = time.monotonic()
    for _ in range(n):
        deadline += dt
        remaining = deadline - time.monotonic()
        if remaining > loop_module.SPIN_S:
            time.sleep(remaining - loop_module.SPIN_S)
        while time.monotonic() < deadline:
            pass
        stamps.append(time.monotonic())
    return [b - a for a, b in zip(stamps, stamps[1:], strict=False)]


def daq_loop(rig: str, n: int) -> list[float]:
    """Return the full RigHardware on the sim backend, a command every period."""
    cfg = load_rig(rig)
    loop = RigHardware(cfg, SimBackend(cfg))
    loop.start()
    stamps = []
    for _ in range(n):
        loop.read()
        stamps.append(time.monotonic())
        loop.apply(FILL_BOTH, time.monotonic())
    status = loop.status()
    loop.shutdown()
    if status.fault is not None:
        print(f'  (loop tripped during the run: {status.message})')
    return [b - a for a, b in zip(stamps, stamps[1:], strict=False)]


def watchdog_latency(rig: str, trials: int) -> tuple[list[float], list[int]]:
    """Per trial: seconds and samples from the watchdog deadline to the safe lines written."""
    cfg = load_rig(rig)
    period = cfg.safety.watchdog_period
    seconds, samples = [], []
    for _ in range(trials):
        backend = SimBackend(cfg)
        loop = RigHardware(cfg, backend)
        loop.start()
        last_command = math.nan
        last_index = -1
        for _ in range(20):
            loop.read()
            last_command = time.monotonic()
            loop.apply(FILL_BOTH, last_command)
            last_index = backend.sample_index
        while loop.trip is None:  # the controller "died": read() keeps running
            loop.read()
            loop.apply(None, time.monotonic())
        k, stamp, lines = backend.line_changes[-1]
        assert lines == cfg.safety.safe_state
        seconds.append(stamp - (last_command + period))
        samples.append(k - last_index)
        loop.shutdown()
    return seconds, samples


def main() -> None:
    """Print the figures."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--seconds', type=float, default=3.0, help='duration of each timing run')
    p.add_argument('--trials', type=int, default=30, help='watchdog trials')
    p.add_argument('--rig', default='rig_sim')
    args = p.parse_args()
    cfg = load_rig(args.rig)
    dt = cfg.dt
    n = int(args.seconds / dt)
    print(f'{n} periods of {dt * 1e3:g} ms per run, steady clock (time.monotonic)')
    print(f'(a) bare sleep loop (baseline): {_stats(bare_sleep(n, dt), dt)}')
    print(f'(b) sleep+spin timer, no work : {_stats(spin_timer(n, dt), dt)}')
    print(f'(c) RigHardware, sim backend      : {_stats(daq_loop(args.rig, n), dt)}')
    seconds, samples = watchdog_latency(args.rig, args.trials)
    seconds.sort()
    print(f'watchdog {cfg.safety.watchdog_period * 1e3:g} ms, {args.trials} trials: '
          f'deadline -> safe lines written p50 {seconds[len(seconds) // 2] * 1e6:.0f} us, '
          f'max {seconds[-1] * 1e6:.0f} us; samples after the last command: '
          f'{min(samples)}..{max(samples)} (the deadline is '
          f'{round(cfg.safety.watchdog_period / dt)} samples)')


if __name__ == '__main__':
    main()
