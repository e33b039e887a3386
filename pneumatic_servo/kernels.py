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
The DVMPC kernels compiled into numba's cache before a node starts, said, and interruptible.

The controller node builds every controller at start, DVMPC included, whose compiled search
takes about a minute of one core to compile (numba, LLVM; 59 s of CPU measured). Inside
LLVM the interpreter runs no signal handler, so a node compiling in its own process ignores
SIGINT and SIGTERM until it is done. `ensure_compiled` compiles in a child process instead (the
kernels are `cache=True`: the child's compilation lands in numba's on-disk cache, beside the
installed sources or in numba's user-wide cache), says so when the child is not done at once,
and ends the child at once on SIGINT or SIGTERM: the node has opened nothing yet, so its
outputs are in their safe state. Later starts load the cache (about a second).
"""

from __future__ import annotations

from pathlib import Path
import signal
import subprocess
import sys
import threading
import time
from typing import Callable

#: What a node says before it waits for the compilation.
MESSAGE = 'compiling DVMPC kernels once, about a minute of CPU'
#: How long [s] loading from the cache may take, once imported, before the compilation is said.
PATIENCE_S = 5.0
#: What the child prints once imported: the patience counts from there (imports take seconds).
IMPORTED = b'imported\n'
#: The child's working directory: the folder that holds this package. `python -m` puts the
#: working directory first on the path, so a node started in a source checkout would otherwise
#: warm the checkout's cache while it imports (and compiles) the installed package itself.
CHILD_CWD = str(Path(__file__).resolve().parent.parent)


class Interrupted(Exception):
    """SIGINT or SIGTERM arrived while the kernels compiled; `signum` says which."""

    def __init__(self, signum: int) -> None:
        super().__init__(f'interrupted by {signal.Signals(signum).name} while compiling the '
                         f'DVMPC kernels; nothing was started')
        self.signum = signum


def compile_now() -> float:
    """Compile (or load from numba's cache) the DVMPC search on a small problem; seconds."""
    from pneumatic_servo.control.dvmpc.prediction import NominalModel, ValveTables
    from pneumatic_servo.control.dvmpc.solvers import warm_up
    from pneumatic_servo.model.params import load_cylinder
    sys.stdout.buffer.write(IMPORTED)
    sys.stdout.flush()
    cylinder = load_cylinder('hfc')
    model = NominalModel.from_cylinder(cylinder, cylinder.mass)
    return warm_up(model, ValveTables(model, 1, 1, True), cylinder.dt)


def ensure_compiled(log: Callable[[str], None], patience: float = PATIENCE_S,
                    command: list[str] | None = None) -> bool:
    """
    Compile the DVMPC kernels into numba's cache in a child process; return whether it said so.

    `log` gets MESSAGE if the child is still at work `patience` s after its imports (a load
    from the cache takes about a second on a loaded machine; compiling, minutes).
    SIGINT and SIGTERM kill the child and raise Interrupted within a poll period (0.1 s). A
    child that fails (numba missing, a read-only cache) is not fatal: the node then compiles
    as before, in its own process, and the failure is logged.
    """
    child = subprocess.Popen(command or [sys.executable, '-m', 'pneumatic_servo.kernels'],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=CHILD_CWD)
    imported: list[float] = []

    def watch() -> None:
        if child.stdout.readline() == IMPORTED:
            imported.append(time.monotonic())
        child.stdout.read()

    threading.Thread(target=watch, daemon=True).start()
    got: list[int] = []
    previous = {s: signal.signal(s, lambda signum, frame: got.append(signum))
                for s in (signal.SIGINT, signal.SIGTERM)}
    announced = False
    try:
        while child.poll() is None:
            if got:
                child.kill()
                child.wait()
                raise Interrupted(got[0])
            if not announced and imported and time.monotonic() - imported[0] > patience:
                log(MESSAGE)
                announced = True
            time.sleep(0.1)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        if child.poll() is None:
            child.kill()
            child.wait()
    if child.returncode != 0:
        last = (child.stderr.read().decode('utf-8', 'replace').strip().splitlines() or
                [f'exit code {child.returncode}'])[-1]
        log(f'compiling the DVMPC kernels ahead failed ({last}); the node compiles them itself')
    child.stderr.close()
    return announced


if __name__ == '__main__':
    compile_now()
