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
The chapter-5 study end to end on Dask, its scaling, and a worker's memory over a long study.

Run: `python benchmarks/study.py [--memory-runs 1000]`. Prints:
- the baseline, measured in this process: the 70 runs of config/studies/chapter5.yaml one
  after another through `simulate` (no bags, no Dask), as one would script it by hand;
- `pneumatic-servo study`'s path (`run_study` on an embedded local cluster, no bags) with 1
  and 2 worker processes: wall time end to end (cluster start included; target < 20 s with
  every core), runs per second once the cluster is up, and the ratio to the baseline;
- the workers' share of time in run loops and on a CPU, and the load average, because this
  machine's cores are shared;
- the resident memory of each worker after every tenth of a study of `--memory-runs` SMC3 runs
  on perturbed plants (Monte Carlo), which should stay flat.
"""

import argparse
import os
from pathlib import Path
import tempfile
import time

from pneumatic_servo.experiment.runner import simulate
from pneumatic_servo.resources import config_path
from pneumatic_servo.studies.execute import dask_client, plant_of, run_study
from pneumatic_servo.studies.spec import load_spec
from pneumatic_servo.studies.table import Table


class _Quiet:
    """A stream that swallows the progress bar."""

    def write(self, text: str) -> int:
        return len(text)

    def flush(self) -> None:
        pass


def baseline(tasks) -> float:
    """Wall time (s) of the study's runs one after another in this process."""
    start = time.perf_counter()
    for task in tasks:
        try:
            simulate(task.config, plant_cylinder=plant_of(task))
        except ValueError:
            pass
    return time.perf_counter() - start


def on_dask(tasks, workers: int, folder: Path) -> tuple[float, float, float]:
    """
    Run the study on `workers` local worker processes.

    Returns the wall time end to end, the runs per second once the cluster is up, the
    workers' busy share (the runs' own loop times summed over running time x workers) and
    their CPU share (the CPU time the workers got over running time x workers: below 100 %
    when other processes take the cores).
    """
    start = time.perf_counter()
    table = Table(folder / f'w{workers}.csv')
    with dask_client(None, workers) as client:
        def cpu() -> float:
            import psutil
            return sum(sum(t) for t in client.run(
                lambda: tuple(psutil.Process().cpu_times())[:2]).values())
        up, cpu0 = time.perf_counter(), cpu()
        outcome = run_study(tasks, table, client, stream=_Quiet())
        end, cpu1 = time.perf_counter(), cpu()
    assert outcome.ran == len(tasks)
    span = (end - up) * workers
    busy = sum(r['wall_time_s'] or 0.0 for r in table.rows()) / span
    return time.perf_counter() - start, len(tasks) / (end - up), busy, (cpu1 - cpu0) / span


def memory(runs: int, folder: Path) -> None:
    """Print each worker's RSS after every tenth of a `runs`-run Monte Carlo study."""
    spec = folder / 'mc.yaml'
    spec.write_text('grids: [{controllers: smc3, monte_carlo: {samples: %d, seed: 1, '
                    'friction: {distribution: uniform, low: 0.8, high: 1.2}, dead_volumes: '
                    '{distribution: uniform, low: 0.7, high: 1.3}}}]\n' % runs)
    tasks = load_spec(spec).tasks
    table = Table(folder / 'mc.csv')
    chunk = max(1, runs // 10)
    with dask_client(None, 2) as client:
        def rss() -> list[float]:
            import psutil
            return sorted(v / 2**20 for v in client.run(
                lambda: psutil.Process().memory_info().rss).values())
        print(f'worker RSS [MiB] over a {runs}-run SMC3 Monte Carlo study (2 workers):')
        first = None
        for k in range(0, runs, chunk):
            run_study(tasks[:k + chunk], table, client, stream=_Quiet())
            now = rss()
            first = first or now
            print(f'  after {min(k + chunk, runs):5d} runs: '
                  + ', '.join(f'{v:.0f}' for v in now))
        growth = [b - a for a, b in zip(first, now)]
        print('  growth from the first tenth to the end: '
              + ', '.join(f'{g:+.0f}' for g in growth) + ' MiB')


def main() -> None:
    """Print the figures."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    p.add_argument('--memory-runs', type=int, default=1000)
    args = p.parse_args()
    tasks = load_spec(config_path('studies/chapter5')).tasks
    base = baseline(tasks)
    print(f'baseline: the {len(tasks)} chapter-5 runs one after another in this process: '
          f'{base:.1f} s ({len(tasks) / base:.2f} runs/s)')
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for workers in (1, 2):
            wall, rate, busy, share = on_dask(tasks, workers, folder)
            print(f'study on Dask, {workers} worker(s): {wall:.1f} s end to end '
                  f'(target < 20 s), {rate:.2f} runs/s after the cluster start, '
                  f'{base / wall:.2f}x the baseline; workers in run loops {100 * busy:.0f} %, '
                  f'on a CPU {100 * share:.0f} % of the time')
        print(f'load average after: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores')
        if args.memory_runs:
            memory(args.memory_runs, folder)


if __name__ == '__main__':
    main()
