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
Where a solve ahead runs: inline (at once, the headless runner) or in a worker thread.

DVMPC with `solve_ahead` (`dvmpc.controller`) starts, at the sample where a hold's command is
applied, the solve for the next hold from the state the model predicts at its start, and takes
the result at that hold's first sample. `Inline` solves at once, so the result is always there
and a run is deterministic; `Worker` (the real-time process) solves in a thread of its own while
the loop's thread keeps answering samples: the compiled search releases the interpreter lock
(numba `nogil`), and the Python around it (the prediction, building the problem) yields it to
the loop's thread within the process's switch interval. A job not done at its boundary is the
controller's deadline miss; the worker takes only the newest job (an older one waiting is
dropped: its hold has passed). A worker that is never idle (each solve ending after the next
was submitted: a solve longer than the period) rests `REST` of each solve's time before the
next, so that a real-time thread stays under the kernel's real-time budget (95 % of a CPU per
second by default): on this machine a saturated solve thread at SCHED_FIFO had the kernel
throttle every real-time thread of its CPU, and the loop stalled 37 ms and tripped the rig's
watchdog.
"""

from __future__ import annotations

import queue
import threading
import time
from typing import Any, Callable, Optional

#: The rest of a saturated worker after each solve, as a share of that solve's time: at most
#: 1 / (1 + REST) = 80 % busy.
REST = 0.25


class Job:
    """One solve: `run()` sets `value` (the function's result), `elapsed` (s), then `done`."""

    __slots__ = ('fn', 'value', 'elapsed', 'done')

    def __init__(self, fn: Callable[[], Any]):
        self.fn = fn
        self.value: Any = None
        self.elapsed = 0.0
        self.done = False   # set last: a reader that sees it sees the value

    def run(self) -> None:
        """Compute the value (the caller's thread)."""
        t0 = time.perf_counter()
        self.value = self.fn()
        self.elapsed = time.perf_counter() - t0
        self.done = True


class Inline:
    """Run each job at once, in the submitting thread: ready at its boundary by construction."""

    def submit(self, job: Job) -> None:
        """Run `job` now."""
        job.run()


class Worker:
    """
    One daemon thread that runs the newest submitted job; `submit` never blocks.

    It rests `REST` of a job's time after it when the next job was already waiting (saturated),
    so that it is never busy for long without a pause (the module's docstring says why).

    `setup()` runs first in the thread (the real-time process gives it SCHED_FIFO just below
    the loop). A job that raises is reported through `on_error` and never becomes done.
    """

    def __init__(self, setup: Callable[[], None] = lambda: None,
                 on_error: Callable[[BaseException], None] = lambda exc: None,
                 sleep: Callable[[float], None] = time.sleep):
        self._jobs: queue.SimpleQueue = queue.SimpleQueue()
        self._setup = setup
        self._on_error = on_error
        self._sleep = sleep
        #: Rests taken because the next job was already waiting (the worker saturated).
        self.rests = 0
        self._thread: Optional[threading.Thread] = None
        #: Jobs dropped unrun because a newer one was submitted before they started.
        self.dropped = 0

    def start(self) -> None:
        """Start the thread (once)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name='dvmpc_solve', daemon=True)
            self._thread.start()

    def submit(self, job: Job) -> None:
        """Queue `job` (a C-level put: no lock the worker could hold)."""
        self._jobs.put(job)

    def stop(self) -> None:
        """End the thread after its current job."""
        self._jobs.put(None)
        if self._thread is not None:
            self._thread.join(5.0)

    def _run(self) -> None:
        self._setup()
        while True:
            job = self._jobs.get()
            while job is not None and not self._jobs.empty():
                job = self._jobs.get_nowait()   # the newest only: an older one's hold is over
                self.dropped += 1
            if job is None:
                return
            t0 = time.perf_counter()
            try:
                job.run()
            except Exception as exc:  # noqa: BLE001 - the controller counts it as a miss
                self._on_error(exc)
            if not self._jobs.empty():     # saturated: the next one came while this ran
                self.rests += 1
                self._sleep(REST * (time.perf_counter() - t0))


#: The runner of every DVMPC that is not given another.
INLINE = Inline()
