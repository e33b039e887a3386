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
Bad inputs of the tests and of benchmarks/fuzz.py: seed files, their mutations, one CLI call.

`outcome` runs `pneumatic-servo` in a child process (a timeout and an address-space limit
bound each case) and classifies what it did: exit 0 with finite results, exit 2 with one
error line and nothing written (`ok`), or one of the defects the fuzzers count.
"""

from __future__ import annotations

from dataclasses import dataclass
import json
import math
import os
from pathlib import Path
import re
import shutil
import sqlite3
import sys
from typing import Sequence

import yaml

from pneumatic_servo.experiment.runner import RunConfig, simulate
from pneumatic_servo.resources import config_path
from pneumatic_servo.wire.bag import write_run

ROOT = Path(__file__).resolve().parent.parent
#: A case that runs longer than this [s] is a hang (the issue's bound).
TIMEOUT_S = 20.0
#: Address space of a case's process [bytes]: more is a defect (the issue's bound).
MEMORY_BYTES = 1 << 30
#: What the outcome of a case can be: `ok`, or one of the defects.
DEFECTS = ('traceback', 'exit code', 'multi-line error', 'empty error', 'hang', 'memory',
           'non-finite result', 'file left behind')


def seed_bag(directory: Path, name: str = 'bag', storage: str = 'sqlite3',
             duration: float = 0.3) -> Path:
    """Write a short simulated SMC3 run (sine, the HFC) as a bag: the seed of bag mutations."""
    cfg = RunConfig(controller='smc3', trajectory='square',
                    trajectory_params={'duration': duration, 'period': duration})
    return write_run(directory / name, simulate(cfg).run, storage)


def storage_file(bag: Path) -> Path:
    """Return a bag's one storage file."""
    (file,) = [p for p in bag.iterdir() if p.name != 'metadata.yaml']
    return file


def sqlite_exec(bag: Path, *statements: str) -> None:
    """Run SQL statements on a sqlite3 bag's storage file (a mutation of its rows)."""
    db = sqlite3.connect(storage_file(bag))
    try:
        for sql in statements:
            db.execute(sql)
        db.commit()
    finally:
        db.close()


def cylinder_doc(base: str = 'hfc') -> dict:
    """Return a preset's cylinder file as a YAML document (the seed of cylinder mutations)."""
    return yaml.safe_load(config_path(base).read_text(encoding='utf-8'))


def write_doc(path: Path, doc: object) -> Path:
    """Write `doc` as YAML at `path`."""
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')
    return path


def alias_bomb(levels: int = 9, fan: int = 9) -> str:
    """Return YAML text whose anchors, each `fan` times the last, expand to fan**levels."""
    lines = ['a0: &a0 [x]']
    for k in range(1, levels):
        lines.append(f'a{k}: &a{k} [' + ', '.join([f'*a{k - 1}'] * fan) + ']')
    return '\n'.join(lines) + '\n'


@dataclass
class Outcome:
    """What one CLI call did: its classification, exit code and the first stderr line."""

    kind: str
    code: int | None
    error: str


def _finite_json(line: str) -> bool:
    def finite(value: object) -> bool:
        if isinstance(value, float):
            return math.isfinite(value)
        if isinstance(value, dict):
            return all(finite(v) for v in value.values())
        if isinstance(value, list):
            return all(finite(v) for v in value)
        return True
    try:
        return finite(json.loads(line))
    except ValueError:
        return False


def _child(argv: Sequence[str], cwd: Path, out: int, err: int) -> None:  # pragma: no cover
    """Run the CLI in a forked child: its own directory, memory bound and output files."""
    import resource
    import traceback
    import warnings

    from pneumatic_servo.experiment import cli
    code = 1
    try:
        os.chdir(cwd)
        os.dup2(out, 1)
        os.dup2(err, 2)
        sys.stdout = open(1, 'w', encoding='utf-8', closefd=False)  # noqa: SIM115
        sys.stderr = open(2, 'w', encoding='utf-8', closefd=False)  # noqa: SIM115
        limit = _address_space() + MEMORY_BYTES
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
        warnings.simplefilter('error', RuntimeWarning)  # overflow, invalid: a silent inf
        code = cli.main(list(argv))
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    except BaseException:  # noqa: B036 - the child reports everything, as python itself would
        traceback.print_exc()
        code = 1
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except Exception:  # noqa: BLE001,S110 - exiting anyway
                pass
        os._exit(code if 0 <= code < 256 else 1)


def _address_space() -> int:
    """Return this process's address space [bytes] (VmSize): the bound is on top of it."""
    with open('/proc/self/status', encoding='ascii') as f:
        for line in f:
            if line.startswith('VmSize:'):
                return int(line.split()[1]) * 1024
    return 0


def outcome(argv: Sequence[str], cwd: Path, outputs: Sequence[Path] = (),
            timeout: float = TIMEOUT_S) -> Outcome:
    """
    Run `pneumatic-servo argv` in `cwd`, in a forked child, and classify what it did.

    The child starts from this process's imports (milliseconds, not the interpreter's second),
    may take MEMORY_BYTES beyond this process's address space, and is killed after `timeout`.
    `outputs` are paths the call may write: after a refusal (exit 2) none may exist, nor any
    new entry of `cwd`. With `--json` every stdout line must be JSON with finite numbers; any
    other stdout must hold no nan or inf.
    """
    import tempfile
    import time
    before = set(os.listdir(cwd))
    with tempfile.TemporaryFile() as out_f, tempfile.TemporaryFile() as err_f:
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:  # pragma: no cover
            _child(argv, cwd, out_f.fileno(), err_f.fileno())
        deadline = time.monotonic() + timeout
        while True:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                break
            if time.monotonic() > deadline:
                os.kill(pid, 9)
                os.waitpid(pid, 0)
                return Outcome('hang', None, f'over {timeout:g} s')
            time.sleep(0.005)
        code = os.waitstatus_to_exitcode(status)
        out_f.seek(0)
        err_f.seek(0)
        stdout = out_f.read().decode('utf-8', 'replace')
        stderr = err_f.read().decode('utf-8', 'replace')
    return classify(argv, code, stdout, stderr, set(os.listdir(cwd)) - before, outputs)


def classify(argv: Sequence[str], code: int, stdout: str, stderr: str, new: set[str],
             outputs: Sequence[Path] = ()) -> Outcome:
    """Return the outcome of a finished call from its exit code, output and new files."""
    err = [line for line in stderr.splitlines() if not line.startswith('warning: ')]
    first = err[0] if err else ''
    if 'Traceback' in stderr:
        kind = 'memory' if 'MemoryError' in stderr else 'traceback'
        return Outcome(kind, code, stderr.strip().splitlines()[-1])
    if code not in (0, 2):
        return Outcome('memory' if code < 0 else 'exit code', code, first)
    if code == 2:
        if not first.strip():
            return Outcome('empty error', 2, '')
        if len(err) > 1:
            return Outcome('multi-line error', 2, ' | '.join(err[:3]))
        if not first.startswith('pneumatic-servo: error: ') or \
                not first[len('pneumatic-servo: error: '):].strip():
            return Outcome('empty error', 2, first)
        if new or any(os.path.lexists(p) for p in outputs):
            return Outcome('file left behind', 2, f'{sorted(new)[:3]} {first}')
        return Outcome('ok', 2, first)
    if '--json' in argv:
        if not all(_finite_json(line) for line in stdout.splitlines() if line.strip()):
            return Outcome('non-finite result', 0, stdout[:200])
    elif re.search(r'(?<![A-Za-z_])(nan|inf)(?![A-Za-z_])', stdout, re.IGNORECASE):
        return Outcome('non-finite result', 0, stdout[:200])
    return Outcome('ok', 0, '')


def fresh_copy(src: Path, dst: Path) -> Path:
    """Copy a seed (a bag directory or a file) to `dst`, replacing what is there."""
    if dst.is_dir() and not dst.is_symlink():
        shutil.rmtree(dst)
    elif os.path.lexists(dst):
        dst.unlink()
    if src.is_dir():
        shutil.copytree(src, dst)
    else:
        shutil.copyfile(src, dst)
    return dst
