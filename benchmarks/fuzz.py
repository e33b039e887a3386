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
A long fuzz run of the CLI and the loaders: counts per outcome, and the defects found.

Each case mutates one seed (a sqlite3 or mcap bag: metadata, rows, bytes; a cylinder file; a
gains file; a study spec; a combination of flags) and runs the command that reads it in a
forked child with a 20 s timeout and a 1 GB memory bound (test/bad_inputs.py, the mutations
the CI fuzz tests use, with other seeds). An outcome is `ok` (exit 0 with finite results, or
exit 2 with one error line and nothing written) or a defect: traceback, exit code, multi-line
error, empty error, hang, memory, non-finite result, file left behind.
Run: `nice -n 19 python benchmarks/fuzz.py --cases 10000 [--seed 1] [--jobs 2]`; case k's
mutation is seeded by f'{seed}:{k}' alone, so the outcomes do not depend on --jobs.
Exit code 1 if any defect. SIGINT or SIGTERM stop it with the counts of the cases done.
"""

from __future__ import annotations

import argparse
from collections import Counter
import multiprocessing
from pathlib import Path
import random
import shutil
import signal
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / 'test')]

import bad_inputs  # noqa: E402,I100,I201 - from test/, found through sys.path
import independent_inputs  # noqa: E402,I100,I201

#: The mutation sets: the CI tests' (test/bad_inputs.py) and an independent one.
MUTATIONS = {'tests': bad_inputs, 'independent': independent_inputs}


def _table(counts: dict[str, Counter]) -> None:
    """Print the counts per family and outcome."""
    kinds = ['ok (exit 0)', 'ok (exit 2)', *bad_inputs.DEFECTS]
    print(f'{"family":<14}' + ''.join(f'{k:>18}' for k in kinds))
    total: Counter = Counter()
    for family, c in counts.items():
        print(f'{family:<14}' + ''.join(f'{c[k]:>18}' for k in kinds))
        total.update(c)
    print(f'{"total":<14}' + ''.join(f'{total[k]:>18}' for k in kinds), flush=True)


#: What every case of a run shares (set before the workers fork): seeds, timeout, work root.
_RUN: dict = {}


def _case(k: int) -> tuple[int, str, str, list[str], str]:
    """
    Run case `k` (its mutation seeded by f'{seed}:{k}' only); return its family and outcome.

    A worker of any --jobs runs it in a directory of its own, so the outcome of case k does
    not depend on the number of jobs nor on which worker runs it.
    """
    rng = random.Random(f'{_RUN["seed"]}:{k}')
    mutations = _RUN['mutations']
    family = mutations.FAMILIES[k % len(mutations.FAMILIES)]
    work = _RUN['tmp'] / f'case{k}'
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir()
    try:
        argv, outputs = mutations.make_case(family, rng, _RUN['seeds'], work)
        got = bad_inputs.outcome(argv, work / 'out', outputs, _RUN['timeout'])
        if got.kind != 'ok':
            bad_inputs.keep_case(
                work, Path(tempfile.gettempdir()) / f'fuzz_defect_{_RUN["name"]}_{k}')
        kind = got.kind if got.kind != 'ok' else f'ok (exit {got.code})'
        return k, family, kind, argv, got.error
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _worker_signals() -> None:
    """Leave SIGINT to the main process and let SIGTERM (the pool's terminate) end a worker."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def main() -> int:
    """Run the cases; print counts per family and outcome, then up to 30 defects."""
    p = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    p.add_argument('--cases', type=int, default=1000, help='number of cases (default 1000)')
    p.add_argument('--seed', type=int, default=1, help='seed of the mutations (default 1; the '
                                                       'CI tests derive theirs from hypothesis)')
    p.add_argument('--timeout', type=float, default=20.0, help='per-case timeout in s')
    p.add_argument('--jobs', type=int, default=1,
                   help='cases run at once (default 1; the outcomes do not depend on it)')
    p.add_argument('--mutations', choices=sorted(MUTATIONS), default='tests',
                   help="the CI tests' mutations (default) or an independent set "
                        '(test/independent_inputs.py: other seeds and strategies)')
    args = p.parse_args()
    if args.jobs < 1:
        p.error(f'--jobs {args.jobs} is out of range (at least 1)')
    mutations = MUTATIONS[args.mutations]
    counts: dict[str, Counter] = {f: Counter() for f in mutations.FAMILIES}
    defects: list[str] = []
    start = time.monotonic()
    signal.signal(signal.SIGTERM, signal.default_int_handler)  # stop as Ctrl-C does
    n = 0
    with tempfile.TemporaryDirectory(prefix='fuzz.') as tmp:
        seeds = mutations.make_seeds(Path(tmp) / 'seeds')
        mutations.warm_up(seeds)
        print(f'seeds and warm-up in {time.monotonic() - start:.0f} s', flush=True)
        _RUN.update(seed=args.seed, tmp=Path(tmp), seeds=seeds, timeout=args.timeout,
                    mutations=mutations, name=f'{args.mutations}_{args.seed}')
        try:
            with multiprocessing.get_context('fork').Pool(
                    args.jobs, initializer=_worker_signals) as pool:
                for n, (k, family, kind, argv, error) in enumerate(
                        pool.imap(_case, range(args.cases)), 1):
                    counts[family][kind] += 1
                    if not kind.startswith('ok'):
                        defects.append(f'case {k} [{family}] {kind}: {" ".join(argv)[:160]} '
                                       f'-> {error[:200]}')
                        print(defects[-1], flush=True)
                    if n % 250 == 0 and n < args.cases:
                        print(f'{n} cases, {len(defects)} defects, '
                              f'{time.monotonic() - start:.0f} s', flush=True)
                    if n % 1000 == 0 and n < args.cases:
                        _table(counts)
        except KeyboardInterrupt:
            print(f'stopped (SIGINT or SIGTERM) after the first {n} cases')
    print(f'{n} cases ({args.mutations} mutations, seed {args.seed}, {args.jobs} jobs) in '
          f'{time.monotonic() - start:.0f} s')
    _table(counts)
    for line in defects[:30]:
        print(line)
    return 1 if defects else 0


if __name__ == '__main__':
    sys.exit(main())
