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
What a real-time process asks of the OS: SCHED_FIFO, locked memory, a CPU, a quiet collector.

Each call returns what was had, or why not, in words for the status: a refusal (no permission)
is not an error, the loop then runs without it and says so. The garbage collector's policy:
the heap built before the loop (interpreter, numpy, numba, the controllers) is collected once
and frozen out of the collector's reach (`gc.freeze`), automatic collection stays on for what
the loop itself allocates (short-lived objects, mostly freed by reference counting), and every
collection during the loop is timed (`GcTimer`), so the status shows what it costs.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import time

from pneumatic_servo.loop.recording import Histogram

_MCL_CURRENT, _MCL_FUTURE = 1, 2


def set_realtime_priority(priority: int) -> str:
    """
    Give the calling thread SCHED_FIFO at `priority` (1-99), as ros2_control's loop asks.

    With SCHED_RESET_ON_FORK: a process or thread it starts begins at normal priority, so only
    the threads that ask are real time (a node's executor thread would otherwise hand
    SCHED_FIFO to everything spawned after it, e.g. a compile that then starves the machine).
    Returns what was set, or why not (no permission: run as root or grant CAP_SYS_NICE /
    an rtprio limit in /etc/security/limits.conf); the loop then runs at normal priority.
    """
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK,
                              os.sched_param(priority))
    except (AttributeError, OSError) as exc:
        return f'normal (SCHED_FIFO {priority} refused: {exc})'
    return f'SCHED_FIFO {priority}'


def lock_memory() -> str:
    """
    Lock the process's pages in RAM, now and future (mlockall), so no page fault stalls the loop.

    Returns 'locked' or why not (needs CAP_IPC_LOCK or a large enough RLIMIT_MEMLOCK).
    """
    try:
        libc = ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6', use_errno=True)
        if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
            return f'not locked (mlockall refused: {os.strerror(ctypes.get_errno())})'
    except (OSError, AttributeError) as exc:
        return f'not locked (no mlockall: {exc})'
    return 'locked'


def pin_cpu(cpu: int) -> str:
    """Pin the calling thread to `cpu` (-1: leave it free); return what was had, or why not."""
    if cpu < 0:
        return 'any'
    try:
        os.sched_setaffinity(0, {cpu})
    except (AttributeError, OSError, ValueError) as exc:
        return f'any (CPU {cpu} refused: {exc})'
    return str(cpu)


def cpu_wait(pid: int) -> float:
    """
    Return how long [s] process `pid`'s main thread has waited for a CPU (runnable, not running).

    From /proc/<pid>/schedstat (0.0 where there is none). What a process waited for a CPU is
    the machine's load, not the process's own stall: a watchdog on another process subtracts
    it before it calls that process hung.
    """
    try:
        with open(f'/proc/{pid}/schedstat', encoding='ascii') as f:
            return int(f.read().split()[1]) * 1e-9
    except (OSError, IndexError, ValueError):
        return 0.0


class OwnStall:
    """
    How long a wait on process `pid` has lasted, less the time `pid` spent waiting for a CPU.

    `update(waited)` takes the wall time the wait has lasted (0 when none is under way) and
    returns its own part: a reader that is merely starved by a loaded machine is not hung.
    """

    def __init__(self, pid: int) -> None:
        self._pid = pid
        self._start: float | None = None

    def update(self, waited: float) -> float:
        """Return the wait's wall time `waited` less `pid`'s CPU wait since it began."""
        if waited <= 0.0:
            self._start = None
            return 0.0
        if self._start is None:
            self._start = cpu_wait(self._pid)
        return max(0.0, waited - (cpu_wait(self._pid) - self._start))


class GcTimer:
    """Times every garbage collection from `start()` on (gc.callbacks), in a histogram."""

    def __init__(self) -> None:
        self.durations = Histogram()
        self._began = 0.0

    def start(self) -> None:
        """Collect and freeze the start-up heap, then time each later collection."""
        gc.collect()
        gc.freeze()
        gc.callbacks.append(self._on_gc)

    def stop(self) -> None:
        """Stop timing."""
        if self._on_gc in gc.callbacks:
            gc.callbacks.remove(self._on_gc)

    def _on_gc(self, phase: str, _info: dict) -> None:
        if phase == 'start':
            self._began = time.perf_counter()
        else:
            self.durations.add(time.perf_counter() - self._began)

    def report(self) -> dict[str, float | int]:
        """Return the count and the p99 and longest collection (ms) for the status."""
        d = self.durations
        return {'gc_policy': 'start-up heap frozen, automatic collection timed',
                'gc_collections': d.count, 'gc_p99_ms': d.percentile(99.0) * 1e3,
                'gc_max_ms': d.max * 1e3}
