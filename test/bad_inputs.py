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
import random
import re
import shutil
import sqlite3
import stat
import struct
import sys
from typing import Sequence

import yaml

from pneumatic_servo.experiment.runner import RunConfig, simulate
from pneumatic_servo.resources import config_path
from pneumatic_servo.rt.scheduling import cpu_wait
from pneumatic_servo.wire.bag import write_run

ROOT = Path(__file__).resolve().parent.parent
#: A case that runs longer than this [s] of its own time is a hang (the issue's bound).
TIMEOUT_S = 20.0
#: Wall time [s] after which a case is a hang however long it waited for a CPU.
WALL_LIMIT_S = 600.0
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


def load_spec_main(argv: Sequence[str]) -> int:
    """Load a study spec as `study` does before its cluster starts: the spec fuzzer's 'CLI'."""
    from pneumatic_servo.errors import InputError, one_line
    from pneumatic_servo.studies.spec import load_spec
    try:
        spec = load_spec(argv[0])
    except InputError as exc:
        print(f'pneumatic-servo: error: {one_line(exc)}', file=sys.stderr)
        return 2
    print(f'{len(spec.tasks)} runs')
    return 0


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
        if sys.platform == 'linux':  # killed with its parent (a stopped fuzz run's worker)
            import ctypes
            ctypes.CDLL(None).prctl(1, 9)  # PR_SET_PDEATHSIG, SIGKILL
        limit = _address_space() + MEMORY_BYTES
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
        warnings.simplefilter('error', RuntimeWarning)  # overflow, invalid: a silent inf
        code = (load_spec_main(argv[1:]) if argv[0] == 'load-spec' else cli.main(list(argv)))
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

    `['load-spec', SPEC]` loads a study spec instead (`load_spec_main`).
    The child starts from this process's imports (milliseconds, not the interpreter's second),
    may take MEMORY_BYTES beyond this process's address space, and is killed (a hang) after
    `timeout` s of its own time: wall time less the time it waited for a CPU (running or
    blocked, as on a FIFO, counts; queueing behind other jobs does not), or WALL_LIMIT_S.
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
        start = time.monotonic()
        while True:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                break
            wall = time.monotonic() - start
            if wall > timeout and (wall - cpu_wait(pid) > timeout or wall > WALL_LIMIT_S):
                os.kill(pid, 9)
                os.waitpid(pid, 0)
                return Outcome('hang', None, f'over {timeout:g} s ({wall:.0f} s of wall time)')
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


def keep_case(work: Path, dst: Path) -> Path:
    """
    Copy a defect's case directory to `dst` for its reader: links as links, no special file.

    A case's odd paths include a link to /dev/zero and a FIFO: followed, the copy reads
    forever (it once filled the disk with 79 GB of zeros) or blocks.
    """
    def special(directory: str, names: list[str]) -> list[str]:
        kept = []
        for name in names:
            mode = os.lstat(os.path.join(directory, name)).st_mode
            if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode) or stat.S_ISLNK(mode)):
                kept.append(name)
        return kept

    shutil.rmtree(dst, ignore_errors=True)   # an earlier run's copy of the same case number
    shutil.copytree(work, dst, symlinks=True, ignore=special)
    return dst


# -- mutations: each takes a seeded random.Random and a fresh copy of its seed ----------------

#: Values a mutation puts where a number was: extremes, wrong types, the fuzzer's findings.
ODD_VALUES = (0, -1, 1e-300, 5e-324, 1e300, -1e300, 10 ** 400, 2 ** 63, '.nan', '.inf', '-.inf',
              '', 'x', None, True, [], {}, [1, 2], {'a': 1}, '1e3', 0.5, 1.0, 1e-6, 2e6)


def _odd_value(rng: random.Random) -> object:
    if rng.random() < 0.5:
        return rng.choice(ODD_VALUES)
    return rng.choice((1.0, -1.0)) * 10.0 ** rng.uniform(-320, 308)


def _leaves(node: object, path: tuple = ()) -> list[tuple]:
    """Return the paths of every scalar in a YAML document."""
    if isinstance(node, dict):
        return [p for k, v in node.items() for p in _leaves(v, path + (k,))]
    if isinstance(node, list):
        return [p for k, v in enumerate(node) for p in _leaves(v, path + (k,))]
    return [path]


def _set(doc: object, path: tuple, value: object) -> None:
    node = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value


def mutate_doc(rng: random.Random, doc: object) -> str:
    """Return a YAML document's text after one to three structural or value mutations."""
    for _ in range(rng.randint(1, 3)):
        leaves = [p for p in _leaves(doc) if p]
        if not leaves:
            break
        path = rng.choice(leaves)
        what = rng.random()
        if what < 0.6:
            _set(doc, path, _odd_value(rng))
        elif what < 0.8:  # drop a key or an item
            node = doc
            for key in path[:-2]:
                node = node[key]
            parent = node[path[-2]] if len(path) > 1 else doc
            if isinstance(parent, dict):
                parent.pop(path[-1], None)
            elif isinstance(parent, list) and parent:
                parent.pop(path[-1] if isinstance(path[-1], int) else 0)
        else:  # an unknown key beside a known one
            node = doc
            for key in path[:-1]:
                node = node[key]
            if isinstance(node, dict):
                node[rng.choice(('valu', 'unit ', 'extra', 'Value'))] = _odd_value(rng)
    text = yaml.safe_dump(doc, sort_keys=False, allow_unicode=True)
    return text.replace("'.nan'", '.nan').replace("'.inf'", '.inf').replace("'-.inf'", '-.inf')


def mutate_text(rng: random.Random, data: bytes) -> bytes:
    """Return `data` after byte-level mutations: flips, cuts, insertions, YAML syntax."""
    data = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        if not data:
            data += b'x'
        k = rng.randrange(len(data))
        what = rng.random()
        if what < 0.3:
            data[k] = rng.randrange(256)
        elif what < 0.45:
            del data[k:]
        elif what < 0.7:
            data[k:k] = rng.choice((b'&a ', b'*a', b'[', b']', b'{', b': ', b'\n? [a, b]\n: 1\n',
                                    b'\t', b'\xff\xfe', b'\x00', b'!!python/object:os.system ',
                                    b'---\n', b'"', b"'", b'- ', b'9' * rng.randint(1, 500)))
        else:
            j = rng.randrange(len(data))
            data[k:k] = data[j:j + rng.randint(1, 200)]
    return bytes(data)


def mutate_sqlite_bag(rng: random.Random, bag: Path) -> None:
    """Mutate a sqlite3 bag's rows: message bytes, deletions, duplicates, topic rows."""
    db = sqlite3.connect(storage_file(bag))
    try:
        for _ in range(rng.randint(1, 4)):
            ids = [r[0] for r in db.execute('SELECT id FROM messages')]
            if not ids:
                break
            what = rng.random()
            rid = rng.choice(ids)
            (data,) = db.execute('SELECT data FROM messages WHERE id = ?', (rid,)).fetchone()
            if not data:
                continue
            if what < 0.4:
                raw = bytearray(data)
                for _ in range(rng.randint(1, 8)):
                    raw[rng.randrange(len(raw))] = rng.randrange(256)
                if rng.random() < 0.3:
                    k = rng.randrange(len(raw) - 8)
                    raw[k:k + 8] = struct.pack('<d', _number(rng))
                db.execute('UPDATE messages SET data = ? WHERE id = ?', (bytes(raw), rid))
            elif what < 0.55:
                db.execute('UPDATE messages SET data = ? WHERE id = ?',
                           (data[:rng.randrange(len(data))], rid))
            elif what < 0.7:
                db.execute('DELETE FROM messages WHERE topic_id = ?', (rng.randint(1, 6),))
            elif what < 0.8:
                db.execute('INSERT INTO messages (topic_id, timestamp, data) SELECT topic_id, '
                           'timestamp, data FROM messages WHERE id = ?', (rid,))
            elif what < 0.9:
                db.execute('UPDATE topics SET type = ? WHERE id = ?',
                           (rng.choice(('std_msgs/msg/String', '', 'x/y')), rng.randint(1, 6)))
            else:
                db.execute('DELETE FROM messages WHERE id > ?', (rng.choice(ids),))
        db.commit()
    finally:
        db.close()


def _number(rng: random.Random) -> float:
    return rng.choice((float('nan'), float('inf'), -float('inf'), 1e300, -1.0, 0.0, 5e6,
                       rng.uniform(-1.0, 1.0)))


def mutate_bytes(rng: random.Random, file: Path) -> None:
    """Mutate a storage file's bytes: flips, a truncation, a length field, a float."""
    raw = bytearray(file.read_bytes())
    for _ in range(rng.randint(1, 4)):
        what = rng.random()
        k = rng.randrange(len(raw))
        if what < 0.4:
            raw[k] = rng.randrange(256)
        elif what < 0.55:
            del raw[max(k, 9):]
        elif what < 0.8 and len(raw) > k + 8:
            raw[k:k + 8] = struct.pack('<Q', rng.choice((0, 1, 2 ** 31, 2 ** 40, 2 ** 63 - 1,
                                                         rng.randrange(2 ** 64))))
        elif len(raw) > k + 8:
            raw[k:k + 8] = struct.pack('<d', _number(rng))
    file.write_bytes(bytes(raw))


def mutate_bag(rng: random.Random, bag: Path) -> None:
    """Apply one family of mutations to a bag: metadata, rows (sqlite) or bytes."""
    what = rng.random()
    meta = bag / 'metadata.yaml'
    if what < 0.3:
        meta.write_text(mutate_doc(rng, yaml.safe_load(meta.read_text(encoding='utf-8'))),
                        encoding='utf-8')
    elif what < 0.4:
        meta.write_bytes(mutate_text(rng, meta.read_bytes()))
    elif what < 0.7 and storage_file(bag).suffix == '.db3':
        mutate_sqlite_bag(rng, bag)
    else:
        mutate_bytes(rng, storage_file(bag))


SHORT = ['--trajectory', 'sine', '--trajectory-param', 'duration=0.2']


def bag_command(rng: random.Random, bag: Path, out: Path) -> tuple[list[str], list[Path]]:
    """Return a command reading `bag` (and the outputs it may write)."""
    what = rng.random()
    if what < 0.5:
        return ['evaluate', str(bag)] + (['--json'] if rng.random() < 0.5 else []), []
    if what < 0.8:
        return ['validate', 'hfc', str(bag)] + (['--json'] if rng.random() < 0.5 else []), []
    return ['identify', str(bag), '--base', 'hfc', '--out', str(out / 'id.yaml'),
            '--only', rng.choice(('friction', 'valves'))], [out / 'id.yaml']


def cylinder_command(rng: random.Random, cyl: Path, out: Path) -> tuple[list[str], list[Path]]:
    """Return a command reading the cylinder file `cyl`."""
    what = rng.random()
    if what < 0.6:
        return ['simulate', '--controller', rng.choice(('smc3', 'smci7')), '--cylinder',
                str(cyl), *SHORT, '--bag', str(out / 'o'), '--json'], [out / 'o']
    return ['excite', 'push', '--cylinder', str(cyl), '--duration-s', '0.2', '--bag',
            str(out / 'x')], [out / 'x']


def gains_command(gains: Path, out: Path, controller: str) -> tuple[list[str], list[Path]]:
    """Return a command reading the gains file `gains`."""
    return ['simulate', '--controller', controller, '--gains', str(gains), *SHORT, '--bag',
            str(out / 'o'), '--json'], [out / 'o']


#: Flags and values the flag fuzzer combines (some valid, most not).
FLAG_POOL = (
    ('--zoh-ms', ('0', '5', '-1', '1000000', 'x', '1e3', '99999999999999999999')),
    ('--mass-kg', ('2.14', '0', '-1', 'nan', 'inf', '1e300', '5e-324', '1' * 400)),
    ('--model-mass-kg', ('1', '0', 'nan', '-0.0', '1e-300')),
    ('--seed', ('0', '-1', '1' * 30, 'x')),
    ('--estimator', ('filtered', 'ideal', 'none')),
    ('--gain', ('eps=0.001', 'eps=nan', 'eps=-1', 'x=1', '=1', 'eps=', 'omega=1e300')),
    ('--trajectory', ('sine', 'square', 'multistep', 'scurve', 'multisine', 'nope')),
    ('--trajectory-param', ('duration=0.2', 'duration=-1', 'duration=1e300', 'duration=nan',
                            f'duration={10 ** 400}', 'period=0', 'amplitude=1e9',
                            'targets=[0.3, 0.4]', 'targets=[]', 'hold=0', 'x=1',
                            'duration=[1, 2]', 'duration=*a', 'duration={a: 1}')),
    ('--cylinder', ('hfc', 'lfc', 'nope', '/dev/null', '/proc', 'x.yaml')),
    ('--storage', ('sqlite3', 'mcap', 'rosbag')),
    ('--controller', ('smc3', 'smc7', 'smci3', 'nope')),
)


def flag_command(rng: random.Random, out: Path) -> tuple[list[str], list[Path]]:
    """Return a simulate call with a random combination of flags (short unless overridden)."""
    argv = ['simulate', *SHORT]
    controller = False
    for flag, values in rng.sample(FLAG_POOL, rng.randint(1, 4)):
        argv += [flag, rng.choice(values)]
        controller |= flag == '--controller'
    if not controller:
        argv += ['--controller', 'smc3']
    argv += ['--bag', str(out / 'o'), '--json']
    return argv, [out / 'o']


#: The fuzzers' families of cases.
FAMILIES = ('sqlite3 bag', 'mcap bag', 'cylinder file', 'gains file', 'study spec', 'flags')


def make_seeds(directory: Path) -> Path:
    """Write the seeds every family mutates into `directory`; return it."""
    directory.mkdir(parents=True, exist_ok=True)
    seed_bag(directory, 'bag')
    seed_bag(directory, 'mbag', storage='mcap')
    shutil.copyfile(config_path('hfc'), directory / 'cyl.yaml')
    for controller in ('smc3', 'smci7'):
        shutil.copyfile(config_path(f'tuned/{controller}_hfc_zoh0_tuned'),
                        directory / f'{controller}_gains.yaml')
    shutil.copyfile(config_path('studies/chapter5'), directory / 'spec.yaml')
    return directory


def warm_up(seeds: Path) -> None:
    """Compile (numba) and import what the cases use, once, before the children fork."""
    import contextlib
    import io

    from pneumatic_servo.experiment import cli
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        cli.main(['validate', 'hfc', str(seeds / 'bag')])
        for only in ('valves', 'friction'):
            out = seeds / f'warm_{only}.yaml'
            cli.main(['identify', str(seeds / 'bag'), '--base', 'hfc', '--out', str(out),
                      '--only', only])
            if out.exists():
                out.unlink()


def mutant(rng: random.Random, source: Path, target: Path) -> Path:
    """Write a mutation of YAML file `source` to `target`: of its document (70 %) or bytes."""
    if rng.random() < 0.7:
        target.write_text(mutate_doc(rng, yaml.safe_load(source.read_text(encoding='utf-8'))),
                          encoding='utf-8')
    else:
        target.write_bytes(mutate_text(rng, source.read_bytes()))
    return target


def make_case(family: str, rng: random.Random, seeds: Path,
              work: Path) -> tuple[list[str], list[Path]]:
    """Write one mutated input of `family` under `work`; return its command and outputs."""
    out = work / 'out'
    out.mkdir()
    if family in ('sqlite3 bag', 'mcap bag'):
        bag = fresh_copy(seeds / ('bag' if family == 'sqlite3 bag' else 'mbag'), work / 'b')
        mutate_bag(rng, bag)
        return bag_command(rng, bag, out)
    if family == 'cylinder file':
        cyl = mutant(rng, seeds / 'cyl.yaml', work / 'cyl.yaml')
        return cylinder_command(rng, cyl, out)
    if family == 'gains file':
        controller = rng.choice(('smc3', 'smci7'))
        source = seeds / f'{controller}_gains.yaml'
        gains = mutant(rng, source, work / 'gains.yaml')
        return gains_command(gains, out, controller)
    if family == 'study spec':
        spec = mutant(rng, seeds / 'spec.yaml', work / 'spec.yaml')
        return ['load-spec', str(spec)], []
    return flag_command(rng, out)
