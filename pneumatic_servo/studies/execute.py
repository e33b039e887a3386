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
Run a study's tasks on Dask distributed: one task per run, rows appended as runs end.

`run_task` is what a worker executes: it builds the (perturbed) plant, calls the headless
runner's `simulate` and returns the table row; a run that fails is recorded with its error
instead of stopping the study. `run_study` skips the runs already in the table (resume),
submits the others to a Dask client (an embedded local cluster by default, or a scheduler's
address) and appends each row the moment its future completes.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache
import os
from pathlib import Path
import time
from typing import Any, Iterator, Sequence, TextIO

from pneumatic_servo.errors import one_line
from pneumatic_servo.experiment.runner import resolved, simulate
from pneumatic_servo.model.params import CylinderParams, load_cylinder
from pneumatic_servo.progress import Progress
from pneumatic_servo.studies.perturb import GROUPS, perturb
from pneumatic_servo.studies.spec import RunTask
from pneumatic_servo.studies.table import metric_cells, package_version, Table


class MissingExtra(RuntimeError):
    """Dask distributed (or Optuna) is not installed: the `studies` extra is needed."""


def import_distributed() -> Any:
    """Import dask.distributed, or raise MissingExtra with the install command."""
    try:
        import distributed
    except ImportError:
        raise MissingExtra("studies need Dask distributed: pip install 'pneumatic_servo"
                           "[studies]'") from None
    return distributed


@lru_cache(maxsize=8)
def _cylinder(name: str) -> CylinderParams:
    return load_cylinder(name)


def plant_of(task: RunTask) -> CylinderParams | None:
    """Return the task's perturbed cylinder, None for the published one."""
    if task.mc_sample < 0:
        return None
    return perturb(_cylinder(task.config.cylinder), task.factors)


def setting_cells(task: RunTask) -> dict[str, Any]:
    """Return the setting columns of a task's row."""
    c = resolved(task.config, _cylinder(task.config.cylinder))   # the file's masses filled in
    cells = {'run_id': task.run_id, 'grid': task.grid, 'cylinder': c.cylinder,
             'controller': c.controller, 'zoh_ms': c.zoh_ms, 'mass_kg': float(c.mass),
             'model_mass_kg': float(c.model_mass), 'trajectory': c.trajectory,
             'seed': c.seed, 'mc_sample': task.mc_sample, 'gains': dict(c.gains)}
    cells.update({f'f_{g}': float(task.factors.get(g, 1.0)) for g in GROUPS})
    return cells


def run_task(task: RunTask, bag_dir: str | None = None) -> dict[str, Any]:
    """
    Run one task on this process and return its table row.

    Any exception of the run (a setting the controller refuses, a numerical failure) becomes
    a row with status 'error' and the message, so that one bad run never stops a study and a
    resumed study does not retry it. With `bag_dir` (a directory the worker can reach; made
    if missing) the run's bag is written there as `<run_id>`.
    """
    row = setting_cells(task)
    row['version'] = package_version()
    try:
        result = simulate(task.config, plant_cylinder=plant_of(task))   # the model: nominal
    except Exception as exc:  # noqa: BLE001 - recorded in the table, see the docstring
        first = f'{type(exc).__name__}: {exc}'.splitlines()[0]
        row.update(status='error', error=one_line(first))   # no control character: see table
        return row
    row.update(status='ok', error='', wall_time_s=result.wall_time,
               **metric_cells(result.metrics))
    if bag_dir is not None:
        from pneumatic_servo.wire.bag import write_run
        Path(bag_dir).mkdir(parents=True, exist_ok=True)
        write_run(Path(bag_dir) / task.run_id, result.run)
    return row


@dataclass
class Outcome:
    """What `run_study` did: runs in the spec, skipped as done, run now, failed now."""

    total: int
    skipped: int
    ran: int
    failed: int
    wall_time: float


#: An embedded cluster's scheduler still serves HTTP (health checks) without a dashboard, on
#: port 8787 unless told: a free loopback port, so that two studies on one machine neither
#: collide nor warn.
FREE_PORT = {'dashboard_address': '127.0.0.1:0'}


@contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None) -> Iterator[Any]:
    """
    Yield a Dask client: to `scheduler` if given, else an embedded local cluster.

    The local cluster has `workers` single-threaded worker processes (default: every core),
    because the runs are pure-Python loops that hold the GIL, and no dashboard.
    """
    distributed = import_distributed()
    if scheduler:
        with distributed.Client(scheduler) as client:
            yield client
        return
    import dask
    n = workers or os.cpu_count() or 1
    # No dashboard, hence no use for the workers' statistical profiler, whose hour of call
    # trees (one per second) made a worker grow by about 1 MiB per 100 runs.
    with dask.config.set({'distributed.worker.profile.enabled': False}), \
            distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                     dashboard_address=None, scheduler_kwargs=FREE_PORT
                                     ) as cluster, \
            distributed.Client(cluster) as client:
        yield client


def _priority(task: RunTask) -> int:
    """
    Return a task's Dask priority: DVMPC first, the shorter its period the earlier.

    A DVMPC run takes 10-100 times as long as a sliding-mode run (1 ms without a hold: about
    5 s); started first, the long runs do not end a study with one busy worker.
    """
    if task.config.controller != 'dvmpc':
        return 0
    return 2000 - min(task.config.zoh_ms, 1000)


def run_study(tasks: Sequence[RunTask], table: Table, client: Any, *,
              bag_dir: str | None = None, stream: TextIO | None = None) -> Outcome:
    """Run the tasks not yet in `table` on `client`, appending each row as its run ends."""
    distributed = import_distributed()
    start = time.perf_counter()
    done = table.done()
    todo = [t for t in tasks if t.run_id not in done]
    bar = Progress(len(todo), 'runs', stream)
    # the futures of finished runs are dropped at once, so that workers free their rows
    pending = {}
    for t in todo:
        future = client.submit(run_task, t, bag_dir, pure=False, priority=_priority(t))
        pending[future.key] = future
    failed = 0
    try:
        for future in distributed.as_completed(list(pending.values())):
            row = future.result()
            del pending[future.key]
            future.release()
            table.append([row])
            failed += row['status'] != 'ok'
            bar.update(row['status'] != 'ok')
    finally:
        bar.close()
        client.cancel(list(pending.values()))
    return Outcome(len(tasks), len(tasks) - len(todo), len(todo), failed,
                   time.perf_counter() - start)
