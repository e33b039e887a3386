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
Memory and time of long runs: a streamed bag and its evaluation, against the in-memory way.

SMC3 on a sine of `--seconds` (default 1000 s) is simulated with its bag streamed to disk
(`pneumatic-servo simulate`'s path: BagRecorder, scored on the way), then the bag is scored
(`pneumatic-servo evaluate`'s path: read_arrays and the metrics), once per storage. The
baseline is the in-memory way every sample used to take: simulate() keeping the Run, write_run,
read_run and score_run, on `--baseline-seconds` (default 100 s) since it grows with the run.
Each phase runs in a forked child, so its peak RSS is its own (the parent's imports included).
Prints wall and CPU time and peak RSS per phase, and the load average. Figures only.
Run: `python benchmarks/long_run.py [--seconds 1000] [--baseline-seconds 100]`.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
from pathlib import Path
import resource
import tempfile
import time
from typing import Callable

from pneumatic_servo.experiment.evaluation import score_arrays, score_run
from pneumatic_servo.experiment.runner import RunConfig, simulate
from pneumatic_servo.wire.bag import BagRecorder, read_arrays, read_run, STORAGES, write_run


def _config(seconds: float) -> RunConfig:
    return RunConfig(controller='smc3', trajectory='sine',
                     trajectory_params={'duration': seconds})


def _phase(work: Callable[[], None], send) -> None:
    wall, cpu = time.perf_counter(), time.process_time()
    work()
    send.send((time.perf_counter() - wall, time.process_time() - cpu,
               resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024))


def measure(label: str, work: Callable[[], None]) -> None:
    """Run `work` in a forked child; print its wall time, CPU time and peak RSS."""
    ctx = multiprocessing.get_context('fork')
    receive, send = ctx.Pipe(duplex=False)
    child = ctx.Process(target=_phase, args=(work, send))
    child.start()
    wall, cpu, rss = receive.recv()
    child.join()
    print(f'  {label:44s} wall {wall:7.1f} s  cpu {cpu:7.1f} s  peak RSS {rss:6.0f} MiB')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--seconds', type=float, default=1000.0)
    parser.add_argument('--baseline-seconds', type=float, default=100.0)
    args = parser.parse_args()
    print('load average {:.2f} {:.2f} {:.2f}'.format(*os.getloadavg()))
    with tempfile.TemporaryDirectory() as tmp:
        for storage in STORAGES:
            bag = Path(tmp) / f'run_{storage}'

            def record(bag=bag, storage=storage) -> None:
                cfg = _config(args.seconds)
                with BagRecorder(bag, controller=cfg.controller, storage=storage) as rec:
                    simulate(cfg, recorders=[rec])

            print(f'{args.seconds:g} s streamed, {storage}:')
            measure('simulate, bag streamed and scored', record)
            size = sum(f.stat().st_size for f in bag.iterdir()) / 2 ** 20
            measure(f'evaluate ({size:.0f} MiB bag)', lambda bag=bag: score_arrays(
                *read_arrays(bag)))
        base = Path(tmp) / 'baseline'

        def in_memory() -> None:
            write_run(base, simulate(_config(args.baseline_seconds)).run)

        print(f'{args.baseline_seconds:g} s in memory (the baseline), sqlite3:')
        measure('simulate keeping the run, then write_run', in_memory)
        measure('read_run and score_run', lambda: score_run(read_run(base)))
    print('load average {:.2f} {:.2f} {:.2f}'.format(*os.getloadavg()))


if __name__ == '__main__':
    main()
