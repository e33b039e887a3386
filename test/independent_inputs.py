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
A second, independent set of bad inputs for `benchmarks/fuzz.py --mutations independent`.

Written without the mutations of bad_inputs.py (only its `outcome`, the one CLI call and its
classification, is shared), on other seeds (LFC and excitation bags, SMC7/SMCI3/DVMPC gains,
the Monte Carlo spec, a study table) and structure-aware:
- YAML documents: wrong types, unit factors, deletions, unknown keys, nesting, swaps at every
  leaf and node; and text aimed at the reader's stated bounds (depth 32, 100 000 nodes,
  1 MiB, 19 digits, string keys, tags, merge keys, encodings, several documents).
- Bags rewritten message by message (rosbags' writer, the seed's storage): dropped,
  duplicated, reordered, truncated or re-stamped messages, a field of a message set to an odd
  value, a wrong message type, a renamed or extra topic; or their metadata.yaml edited.
- Flags drawn from the CLI's own argparse parser (every option of a command, its type and
  choices) with boundary values and odd paths (directories, FIFOs, /proc files, dangling
  symlinks, overlong names).
- Study tables (`report`): cells, rows, header and CSV syntax.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import dataclasses
import io
import math
import os
from pathlib import Path
import random
import shutil
from typing import Any

import numpy as np
import yaml

from pneumatic_servo.experiment.gains import GainsFile, write_gains_file
from pneumatic_servo.resources import config_path

#: libyaml's safe loader and dumper where PyYAML has them (ten times faster).
_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
_DUMPER = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)
#: The families of this set, in the order case k cycles through them.
FAMILIES = ('cylinder doc', 'gains doc', 'spec doc', 'yaml text', 'bag messages',
            'bag metadata', 'flags', 'study table')

#: Values a leaf or a flag is set to: wrong types, boundaries, non-finite and unit mistakes.
ODD = (0, -0.0, -1, 1, 1e308, -1e308, 5e-324, 1e-9, 1e9, math.nan, math.inf, -math.inf,
       2 ** 63, 2 ** 64, 10 ** 19 - 1, 10 ** 19, True, False, None, '', ' ', 'nan', '1 mm',
       '1e3', [], {}, [1, 2], {'value': 1}, 'x' * 70, '\u0663', '1_0')
#: Factors of a unit mistake (mm for m, ms for s, kPa for Pa, ...) and of a sign error.
UNIT_FACTORS = (1e3, 1e-3, 1e6, 1e-6, -1.0, 10.0, 0.1)
#: Text of a flag's number.
NUMBERS = ('0', '-1', '-0', 'nan', 'inf', '-inf', '+inf', 'NaN', 'Infinity', '1e308', '-1e308',
           '5e-324', '1e-400', '1e400', '2e9', '9223372036854775808', '1_0', '\u0663', '0x10',
           '', '  1  ', '1e', '.5', '1e-3', '3', '0.001')
#: Commands the flag family draws (study, tune and compare run for minutes even when valid).
COMMANDS = ('simulate', 'excite', 'evaluate', 'validate', 'identify', 'report')
#: Short settings so that a valid case runs in a second: a trajectory kind's parameters.
SHORT = {'sine': 'duration=0.2', 'square': 'duration=0.2', 'multisine': 'duration=0.2',
         'multistep': 'hold=0.05', 'scurve': 'move_time=0.05'}


def _cli(argv: list[str]) -> int:
    """Run the CLI in this process, quietly (seeds and warm-up)."""
    from pneumatic_servo.experiment import cli
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return cli.main(argv)


def _seed_table(path: Path) -> None:
    """Write a study table of three runs of the Monte Carlo spec (one of them a failure)."""
    from pneumatic_servo.studies.execute import run_task
    from pneumatic_servo.studies.spec import load_spec
    from pneumatic_servo.studies.table import Table
    spec = load_spec(config_path('studies/monte_carlo'))
    # a fixed wall time, so that the seed's bytes, and every case's edit of them, are the
    # same in every run of a seed
    rows = [dict(run_task(task), wall_time_s=0.125) for task in spec.tasks[:2]]
    failed = dict(rows[1], status='failed', error='a failure, for the report', rmse_mm=None)
    Table(path).append([*rows, failed])


def make_seeds(directory: Path) -> Path:
    """Write the seeds of every family into `directory` (others than the tests'); return it."""
    directory.mkdir(parents=True, exist_ok=True)
    short = ['--trajectory', 'sine', '--trajectory-param', 'duration=0.25']
    for name, storage, cylinder, controller in (('lfc_sq', 'sqlite3', 'lfc', 'smci3'),
                                                ('hfc_mc', 'mcap', 'hfc', 'smc7')):
        code = _cli(['simulate', '--cylinder', cylinder, '--controller', controller, *short,
                     '--seed', '3', '--storage', storage, '--bag', str(directory / name)])
        assert code == 0, name
    code = _cli(['excite', 'random', '--cylinder', 'hfc', '--duration-s', '1', '--seed', '4',
                 '--bag', str(directory / 'ex_sq')])
    assert code == 0
    shutil.copyfile(config_path('lfc'), directory / 'cylinder.yaml')
    for controller in ('smc7', 'smci3'):
        shutil.copyfile(config_path(f'tuned/{controller}_hfc_zoh0_tuned'),
                        directory / f'{controller}.gains.yaml')
    # no tuned DVMPC file ships: the published HFC 5 ms weights, written as a gains file
    write_gains_file(directory / 'dvmpc.gains.yaml', GainsFile(
        'dvmpc', 'hfc', 5, {'n_p': 15, 'w_v': 2.0e-6, 'w_du': 5.63e-5, 'w_p': 3.0e-17,
                            'w_ps': 1.5e-16}), 'config/dvmpc.yaml, HFC ZOH 5 ms (published)')
    shutil.copyfile(config_path('studies/monte_carlo'), directory / 'spec.yaml')
    _seed_table(directory / 'table.csv')
    return directory


def warm_up(seeds: Path) -> None:
    """Run every command the cases use once, so that no child compiles (numba) or imports."""
    out = seeds / 'warm'
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir()
    short = ['--trajectory', 'sine', '--trajectory-param', 'duration=0.05']
    for controller in ('smc3', 'smc7', 'smci3', 'smci7', 'dvmpc'):
        _cli(['simulate', '--controller', controller, *short, '--bag', str(out / controller)])
    for mode in ('random', 'push', 'endstop'):
        _cli(['excite', mode, '--duration-s', '0.5', '--bag', str(out / mode)])
    _cli(['evaluate', '--json', str(seeds / 'lfc_sq'), str(seeds / 'hfc_mc')])
    _cli(['validate', 'hfc', str(seeds / 'ex_sq'), '--figures', str(out / 'fig')])
    for only in ([], ['--only', 'valves'], ['--only', 'friction']):
        _cli(['identify', str(seeds / 'ex_sq'), '--base', 'hfc', '--out',
              str(out / f'id{len(only)}{only[-1:]}.yaml'), *only])
    _cli(['report', str(seeds / 'table.csv'), '--out', str(out / 'r.md')])
    for name in ('lfc_sq', 'hfc_mc', 'ex_sq'):
        _read_messages(seeds / name)
    for name in ('cylinder.yaml', 'smc7.gains.yaml', 'smci3.gains.yaml', 'dvmpc.gains.yaml',
                 'spec.yaml'):
        _doc_case(random.Random(0), seeds / name, out / name)
    shutil.rmtree(out, ignore_errors=True)


# ---- YAML documents: structure-aware ------------------------------------------------------

def _nodes(node: Any, path: tuple = ()) -> list[tuple]:
    """Return the path of every node below the root (inner nodes and leaves)."""
    found = []
    items = (node.items() if isinstance(node, dict) else
             enumerate(node) if isinstance(node, list) else ())
    for key, child in items:
        found.append((*path, key))
        found.extend(_nodes(child, (*path, key)))
    return found


def _parent(doc: Any, path: tuple) -> Any:
    for key in path[:-1]:
        doc = doc[key]
    return doc


def _get(doc: Any, path: tuple) -> Any:
    return _parent(doc, path)[path[-1]]


def _typo(rng: random.Random, key: str) -> str:
    if len(key) < 2:
        return key + '_'
    i = rng.randrange(len(key) - 1)
    return rng.choice((key[:i] + key[i + 1] + key[i] + key[i + 2:], key.upper(), key + 's',
                       key.replace('_', '-'), f' {key}', key[:i]))


def mutate_document(rng: random.Random, doc: Any) -> Any:
    """Return `doc` with one to three structural edits (type, unit, key, nesting, swap)."""
    doc = copy.deepcopy(doc)
    for _ in range(rng.randint(1, 3)):
        nodes = _nodes(doc)
        op = rng.choice(('odd', 'odd', 'unit', 'delete', 'unknown', 'retype', 'swap', 'nest',
                         'root') if nodes else ('root',))
        if op == 'root':
            return rng.choice((None, [], {}, 'text', 1, [doc], {'root': doc}))
        path = rng.choice(nodes)
        parent = _parent(doc, path)
        value = parent[path[-1]]
        if op == 'odd':
            parent[path[-1]] = copy.deepcopy(rng.choice(ODD))
        elif op == 'unit':
            numbers = [p for p in nodes if isinstance(_get(doc, p), (int, float))
                       and not isinstance(_get(doc, p), bool)]
            if numbers:
                path = rng.choice(numbers)
                _parent(doc, path)[path[-1]] = _get(doc, path) * rng.choice(UNIT_FACTORS)
        elif op == 'delete':
            del parent[path[-1]]
        elif op == 'unknown' and isinstance(parent, dict):
            parent[_typo(rng, str(path[-1]))] = copy.deepcopy(value)
        elif op == 'retype':
            parent[path[-1]] = rng.choice((list(value.values()) if isinstance(value, dict)
                                           else [value], {}, [], 'x', 0, None))
        elif op == 'swap':
            other = rng.choice(nodes)
            if other[:len(path)] != path and path[:len(other)] != other:
                swap = _get(doc, other)
                _parent(doc, other)[other[-1]] = value
                parent[path[-1]] = swap
        elif op == 'nest':
            parent[path[-1]] = rng.choice(({'value': value}, [value], {'value': [value]}))
    return doc


def dump(doc: Any) -> str:
    """Return YAML text of a mutated document (safe_dump; aliases where objects repeat)."""
    return yaml.dump(doc, Dumper=_DUMPER, sort_keys=False, allow_unicode=True, width=4096)


# ---- YAML text: the reader's bounds --------------------------------------------------------

TAGS = ('!!python/object/apply:os.system', '!!python/name:os.getcwd', '!!binary', '!!timestamp',
        '!!set', '!!omap', '!!str', '!!float', '!!int', '!custom', '!!null', '!!bool')
NON_STRING_KEYS = ('? [a, b]\n: 1', '1: x', 'null: x', 'true: x', '2020-01-01: x', '1.5: x',
                   '? {a: 1}\n: 2', '~: x')
NUMBER_TEXTS = ('1' * 19, '1' * 20, '-' + '9' * 19, '0x' + 'f' * 17, '0o777', '0b101', '1_000',
                '1e400', '-.inf', '.NaN', '+1', '0.', '.5', '1:20', '1e-400', '0x_1', '1__0')


def _value_lines(lines: list[str]) -> list[int]:
    return [i for i, line in enumerate(lines)
            if ': ' in line and not line.lstrip().startswith(('#', '-'))]


def mutate_yaml_text(rng: random.Random, text: str) -> bytes:
    """Return `text` edited at the YAML level, aimed at the bounded reader's stated limits."""
    lines = text.splitlines()
    values = _value_lines(lines) or [0]
    i = rng.choice(values)
    key, _, value = lines[i].partition(': ')
    op = rng.choice(('tag', 'depth', 'nodes', 'size', 'number', 'alias', 'merge', 'duplicate',
                     'encoding', 'documents', 'long', 'key', 'indent'))
    if op == 'tag':
        lines[i] = f'{key}: {rng.choice(TAGS)} {value or "x"}'
    elif op == 'depth':
        d = rng.choice((30, 31, 32, 33, 34, 200, 5000))
        lines[i] = f'{key}: ' + '[' * d + '1' + ']' * d
    elif op == 'nodes':
        n = rng.choice((99_000, 99_999, 100_000, 100_001, 150_000))
        lines.append('extra_nodes: [' + ','.join(['0'] * n) + ']')
    elif op == 'number':
        lines[i] = f'{key}: {rng.choice(NUMBER_TEXTS)}'
    elif op == 'alias':
        j = rng.choice(values)
        k2, _, v2 = lines[j].partition(': ')
        lines[j] = f'{k2}: &anchor {v2}'
        lines.append(rng.choice(('other: *anchor', 'other: *nowhere', 'other: [*anchor, '
                                 '*anchor, *anchor]')))
    elif op == 'merge':
        lines.insert(i + 1, ' ' * (len(key) - len(key.lstrip())) +
                     rng.choice(('<<: {x: 1}', '<<: [1, 2]', '<<: 3')))
    elif op == 'duplicate':
        lines.insert(i + 1, lines[i])
    elif op == 'documents':
        extra = rng.choice(('---', '...', '--- []', '---\n' + text, '%YAML 1.1\n---'))
        lines = ([extra] + lines) if rng.random() < 0.5 else (lines + [extra])
    elif op == 'long':
        lines[i] = f'{key}: ' + 'z' * rng.choice((61, 4096, 200_000))
    elif op == 'key':
        lines.insert(rng.randrange(len(lines) + 1) if rng.random() < 0.3 else len(lines),
                     rng.choice(NON_STRING_KEYS))
    elif op == 'indent':
        lines[i] = rng.choice((' ', '\t', '  ')) + lines[i]
    data = ('\n'.join(lines) + '\n').encode('utf-8')
    if op == 'size':
        limit = 1 << 20
        pad = rng.choice((limit - 1, limit, limit + 1, 4 * limit)) - len(data) - 2
        data = data + b'#' + b'.' * max(pad, 0) + b'\n'
    elif op == 'encoding':
        enc = rng.choice(('bom', 'utf16', 'crlf', 'cr', 'nul', 'ff', 'surrogate', 'latin1'))
        if enc == 'bom':
            data = b'\xef\xbb\xbf' + data
        elif enc == 'utf16':
            data = data.decode('utf-8').encode('utf-16')
        elif enc == 'crlf':
            data = data.replace(b'\n', b'\r\n')
        elif enc == 'cr':
            data = data.replace(b'\n', b'\r')
        elif enc == 'nul':
            at = rng.randrange(len(data))
            data = data[:at] + b'\x00' + data[at:]
        elif enc == 'ff':
            at = rng.randrange(len(data))
            data = data[:at] + b'\xff\xfe' + data[at:]
        elif enc == 'surrogate':
            data += b'bad: "\\ud800"\n'
        else:
            data += 'caf\u00e9: 1\n'.encode('latin-1')
    return data


# ---- Bags: rewritten message by message ---------------------------------------------------

#: A seed bag's messages and custom data, read once (before the workers fork).
_MESSAGES: dict[Path, tuple[list, dict[str, str]]] = {}


def _read_messages(bag: Path) -> tuple[list, dict[str, str]]:
    """Return a bag's messages [(topic, msgtype, ns, raw)] and its custom data."""
    if bag not in _MESSAGES:
        from rosbags.rosbag2 import Reader
        with Reader(bag) as reader:
            messages = [(c.topic, c.msgtype, ns, bytes(raw))
                        for c, ns, raw in reader.messages()]
        info = yaml.safe_load((bag / 'metadata.yaml').read_text(encoding='utf-8'))
        _MESSAGES[bag] = (messages, info['rosbag2_bagfile_information'].get('custom_data')
                          or {})
    return _MESSAGES[bag]


def _field_edit(rng: random.Random, msgtype: str, raw: bytes) -> bytes:
    """Return `raw` with one field of its message set to an odd value, re-serialized."""
    from pneumatic_servo.wire.bag import TYPESTORE
    try:
        msg = TYPESTORE.deserialize_cdr(raw, msgtype)
    except Exception:  # noqa: BLE001 - an earlier edit of this case (type, truncation) broke it
        return raw
    fields = []

    def walk(obj: Any, depth: int = 0) -> None:
        if depth > 6 or not dataclasses.is_dataclass(obj):
            return
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            fields.append((obj, f.name, value))
            if isinstance(value, list):
                for item in value:
                    walk(item, depth + 1)
            else:
                walk(value, depth + 1)
    walk(msg)
    if not fields:
        return raw
    obj, name, value = rng.choice(fields)
    if isinstance(value, np.ndarray):
        choice = rng.choice(('odd', 'empty', 'long'))
        if choice == 'empty' or value.size == 0:
            new = value[:0]
        elif choice == 'long':
            new = np.resize(value, value.size * 50)
        else:
            new = value.copy()
            if new.dtype.kind == 'f':
                new[rng.randrange(new.size)] = rng.choice(
                    (math.nan, math.inf, -math.inf, 1e300, -1e300, 5e-324, -0.0, 1e6))
        setattr(obj, name, new)
    elif isinstance(value, bool):
        setattr(obj, name, not value)
    elif isinstance(value, int):
        setattr(obj, name, rng.choice((0, -1, 2 ** 31 - 1, -2 ** 31, 999_999_999, 10 ** 9)))
    elif isinstance(value, float):
        setattr(obj, name, rng.choice((math.nan, math.inf, 1e300, -1e300, -1.0)))
    elif isinstance(value, str):
        setattr(obj, name, rng.choice(('', 'x' * 10_000, 'position', 'pressure_a', '\u00e9')))
    elif isinstance(value, list):
        if value and rng.random() < 0.5:
            value.append(copy.deepcopy(value[0]))
        elif value:
            del value[rng.randrange(len(value))]
    try:
        return bytes(TYPESTORE.serialize_cdr(msg, msgtype))
    except Exception:  # noqa: BLE001 - a value the type cannot hold: keep the message as it was
        return raw


def mutate_messages(rng: random.Random, messages: list) -> list:
    """Return the messages with one to three edits of their list, stamps, bytes or fields."""
    messages = list(messages)
    topics = sorted({m[0] for m in messages})
    for _ in range(rng.randint(1, 3)):
        topic = rng.choice(topics)
        idx = [i for i, m in enumerate(messages) if m[0] == topic]
        op = rng.choice(('drop', 'drop all', 'duplicate', 'reorder', 'stamp', 'truncate',
                         'garbage', 'field', 'field', 'type', 'rename', 'extra', 'timebase'))
        if not idx:
            continue
        i = rng.choice(idx)
        t, mt, ns, raw = messages[i]
        if op == 'drop':
            a = rng.choice(idx)
            messages = [m for j, m in enumerate(messages)
                        if not (m[0] == topic and a <= j < a + rng.randint(1, 50))]
        elif op == 'drop all':
            messages = [m for m in messages if m[0] != topic]
        elif op == 'duplicate':
            messages.insert(i, messages[i])
        elif op == 'reorder':
            j = rng.choice(idx)
            messages[i] = (t, mt, messages[j][2], raw)
            messages[j] = (t, mt, ns, messages[j][3])
        elif op == 'stamp':
            new = rng.choice((0, 1, 2 ** 63 - 1, 2 ** 62, ns + 1, ns - 1, ns * 1000))
            messages[i] = (t, mt, max(new, 0), raw)
        elif op == 'truncate':
            messages[i] = (t, mt, ns, raw[:rng.randrange(len(raw))])
        elif op == 'garbage':
            messages[i] = (t, mt, ns, raw + rng.randbytes(rng.randint(1, 64)))
        elif op == 'field':
            messages[i] = (t, mt, ns, _field_edit(rng, mt, raw))
        elif op == 'type':
            other = rng.choice(('std_msgs/msg/Float64', 'sensor_msgs/msg/JointState',
                                'rosgraph_msgs/msg/Clock', 'std_msgs/msg/String'))
            messages = [(m[0], other if m[0] == topic else m[1], m[2], m[3]) for m in messages]
        elif op == 'rename':
            name = rng.choice((topic + '/', topic.upper(), '/ns' + topic, topic[:-1]))
            messages = [((name if m[0] == topic else m[0]),) + m[1:] for m in messages]
        elif op == 'extra':
            messages.insert(i, ('/extra/topic', mt, ns, raw))
        elif op == 'timebase':
            scale = rng.choice((1e-3, 1e3, 0.5))
            messages = [(m[0], m[1], int(m[2] * scale) if m[0] == topic else m[2], m[3])
                        for m in messages]
    return messages


def write_messages(bag: Path, messages: list, custom: dict[str, str], storage: str) -> bool:
    """Write the messages as a new bag at `bag`; False if rosbags cannot write them."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from pneumatic_servo.wire.bag import TYPESTORE
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    try:
        with Writer(bag, version=8, storage_plugin=plugin) as writer:
            for key, value in custom.items():
                writer.set_custom_data(key, value)
            conns = {}
            for topic, msgtype, ns, raw in messages:
                if (topic, msgtype) not in conns:
                    conns[topic, msgtype] = writer.add_connection(topic, msgtype,
                                                                  typestore=TYPESTORE)
                writer.write(conns[topic, msgtype], ns, raw)
    except Exception:  # noqa: BLE001 - rosbags refuses the edit: the case is a plain copy
        shutil.rmtree(bag, ignore_errors=True)
        return False
    return True


def mutate_metadata(rng: random.Random, bag: Path) -> None:
    """Edit a bag's metadata.yaml: its document (structure-aware) or targeted fields."""
    meta = bag / 'metadata.yaml'
    doc = yaml.load(meta.read_text(encoding='utf-8'), Loader=_LOADER)
    info = doc['rosbag2_bagfile_information']
    op = rng.choice(('document', 'document', 'text', 'count', 'paths', 'storage', 'version',
                     'times', 'topics', 'custom', 'compression'))
    files = info['relative_file_paths']
    if op == 'document':
        doc = mutate_document(rng, doc)
    elif op == 'text':
        meta.write_bytes(mutate_yaml_text(rng, meta.read_text(encoding='utf-8')))
        return
    elif op == 'count':
        target = rng.choice(info['topics_with_message_count'] + [info])
        target['message_count'] = rng.choice((0, -1, 1, 2 ** 63, 10 ** 12))
    elif op == 'paths':
        info['relative_file_paths'] = rng.choice(
            ([], ['../' + files[0]], ['/etc/hostname'], [''], ['.'], ['metadata.yaml'],
             files * 2, ['/proc/self/status'], ['missing.db3'], ['/dev/zero']))
    elif op == 'storage':
        info['storage_identifier'] = rng.choice(('mcap', 'sqlite3', '', 'parquet', None))
    elif op == 'version':
        info['version'] = rng.choice((0, 1, 4, 9, 99, -1, '8'))
    elif op == 'times':
        key = rng.choice(('duration', 'starting_time'))
        sub = 'nanoseconds' if key == 'duration' else 'nanoseconds_since_epoch'
        info[key][sub] = rng.choice((-1, 2 ** 64, 2 ** 63 - 1, 0, 1.5, 'x'))
    elif op == 'topics':
        topics = info['topics_with_message_count']
        entry = rng.choice(topics)['topic_metadata']
        field = rng.choice(('type', 'serialization_format', 'name', 'offered_qos_profiles'))
        entry[field] = rng.choice(('std_msgs/msg/String', 'json', '', '- {depth: -1}', 42,
                                   'control_msgs/msg/DynamicJointState', None))
    elif op == 'custom':
        custom = info.get('custom_data') or {}
        text = next(iter(custom.values()), '')
        parts = text.split()
        if parts:
            j = rng.randrange(len(parts))
            name = parts[j].split('=')[0]
            parts[j] = f'{name}={rng.choice(NUMBERS)}'
        info['custom_data'] = rng.choice(({'pneumatic_servo': ' '.join(parts)}, {}, None,
                                          {'pneumatic_servo': 'x' * 100_000}, [text]))
    elif op == 'compression':
        info['compression_format'] = rng.choice(('zstd', 'lz4', 'x'))
        info['compression_mode'] = rng.choice(('FILE', 'MESSAGE', ''))
    meta.write_text(dump(doc), encoding='utf-8')


def bag_case(rng: random.Random, seeds: Path, work: Path, metadata: bool) -> Path:
    """Write a mutated copy of one seed bag under `work`; return its path."""
    name = rng.choice(('lfc_sq', 'hfc_mc', 'ex_sq'))
    bag = work / 'bag'
    if metadata:
        shutil.copytree(seeds / name, bag)
        mutate_metadata(rng, bag)
        return bag
    messages, custom = _read_messages(seeds / name)
    storage = 'mcap' if name.endswith('_mc') else 'sqlite3'
    if not write_messages(bag, mutate_messages(rng, messages), custom, storage):
        shutil.copytree(seeds / name, bag)
    return bag


def bag_command(rng: random.Random, bag: Path, out: Path) -> tuple[list[str], list[Path]]:
    """Return a command reading `bag` (evaluate, validate or identify) and its outputs."""
    cylinder = rng.choice(('hfc', 'lfc'))
    command = rng.choice(('evaluate', 'evaluate', 'validate', 'identify'))
    json_flag = ['--json'] if rng.random() < 0.5 else []
    if command == 'evaluate':
        return ['evaluate', *json_flag, str(bag)], []
    if command == 'validate':
        figures = ['--figures', str(out / 'figs')] if rng.random() < 0.3 else []
        return ['validate', cylinder, str(bag), *json_flag, *figures], [out / 'figs']
    only = rng.choice(([], ['--only', 'valves'], ['--only', 'friction']))
    return (['identify', str(bag), '--base', cylinder, '--out', str(out / 'id.yaml'), *only],
            [out / 'id.yaml'])


# ---- Flags: the CLI's own parser ------------------------------------------------------------

def _odd_paths(work: Path) -> list[str]:
    """Make and return paths no command should accept as input or output (all under work)."""
    odd = work / 'odd'
    odd.mkdir(exist_ok=True)
    (odd / 'dir').mkdir(exist_ok=True)
    fifo = odd / 'fifo'
    if not fifo.exists():
        os.mkfifo(fifo)
    (odd / 'file').write_text('not a bag\n', encoding='utf-8')
    (odd / 'empty').write_bytes(b'')
    for name, target in (('dangling', 'nowhere'), ('loop', 'loop'), ('zero', '/dev/zero')):
        if not os.path.lexists(odd / name):
            os.symlink(target, odd / name)
    return [str(odd / n) for n in ('dir', 'fifo', 'file', 'empty', 'dangling', 'loop', 'zero')]


#: Output paths no command may write or remove (as root nothing under work is read-only).
UNWRITABLE = ('/proc/nope/x', '/proc/self/status', '/proc/x.yaml', '/sys/x', '')


def _input(rng: random.Random, dest: str, seeds: Path, odd: list[str]) -> str:
    valid = {'cylinder': ['hfc', 'lfc', str(seeds / 'cylinder.yaml')],
             'base': ['hfc', 'lfc'],
             'gains': [str(seeds / 'smc7.gains.yaml')],
             'table': [str(seeds / 'table.csv')],
             'bags': [str(seeds / n) for n in ('lfc_sq', 'hfc_mc', 'ex_sq')]}
    pool = valid.get(dest, valid['bags'])
    if rng.random() < 0.5:
        return rng.choice(pool)
    return rng.choice(odd + ['HFC', 'hfc.yaml', '../hfc', '/proc/self/status', '/dev/null',
                             '/', '.', 'x' * 300, 'a\nb', '/proc/self/fd/0', '-'])


def _output(rng: random.Random, odd: list[str], out: Path) -> str:
    return rng.choice(odd + list(UNWRITABLE) + [str(out / 'dir/'), str(out / 'file' / 'x'),
                                                str(out / ('y' * 300)), 'a\nb', '.', '..',
                                                str(out / 'fresh')])


def _name_value(rng: random.Random, dest: str) -> str:
    from pneumatic_servo.experiment import trajectories
    names = {'trajectory_param': sorted({f.name for kind in trajectories._KINDS.values()
                                         for f in dataclasses.fields(kind)}),
             'gain': ['omega', 'zeta', 'eps', 'lambda', 'k', 'node_budget', 'beam_width',
                      'refine_budget', 'time_budget', 'substeps', 'solver', 'alpha'],
             'set': ['hold', 'modes', 'amplitude', 'seed', 'push', 'x']}.get(dest, ['x'])
    name = rng.choice(names + ['', ' ', 'a=b'])
    value = rng.choice(list(NUMBERS) + ['[0.3, 0.4]', '[]', '[nan]', '{a: 1}', '*a', '&a 1',
                                        '!!python/object:os.system x', '[' * 40 + ']' * 40,
                                        'yes', 'null', '1' * 25])
    return f'{name}={value}' if rng.random() < 0.9 else rng.choice((name, f'{name}=={value}'))


def _value(rng: random.Random, action: Any, seeds: Path, odd: list[str], out: Path) -> list[str]:
    """Return the argument(s) of one action: boundaries for numbers, odd paths for paths."""
    dest = action.dest
    if action.choices:
        choices = [str(c) for c in action.choices]
        return [rng.choice(choices) if rng.random() < 0.7 else
                rng.choice(('', choices[0].upper(), choices[0] + ' ', 'x'))]
    if dest in ('bag', 'out', 'figures') and action.option_strings:
        return [_output(rng, odd, out)]
    if dest in ('cylinder', 'base', 'gains', 'table', 'bags'):
        return [_input(rng, dest, seeds, odd) for _ in range(1 if action.nargs is None
                                                             else rng.randint(1, 3))]
    if dest in ('trajectory_param', 'gain', 'set'):
        return [_name_value(rng, dest)]
    if dest == 'controller':
        return [rng.choice(('smc3', 'smc7', 'smci3', 'smci7', 'dvmpc', 'SMC3', '', 'pid'))]
    if dest == 'added_mass':
        return [rng.choice(NUMBERS), *([str(seeds / 'ex_sq')] if rng.random() < 0.7 else [])]
    if dest == 'name':
        return [rng.choice(('', 'x' * 300, 'a\nb', '../up', 'ok_name', '\u00e9'))]
    return [rng.choice(NUMBERS)]


def _sub_parser(command: str) -> Any:
    from pneumatic_servo.experiment import cli
    sub = next(a for a in cli.parser()._actions if a.choices and command in a.choices)
    return sub.choices[command]


def flag_case(rng: random.Random, seeds: Path, work: Path) -> tuple[list[str], list[Path]]:
    """Return a command built from the CLI's parser: required arguments, then odd options."""
    out = work / 'out'
    odd = _odd_paths(work)
    (out / 'file').write_text('x\n', encoding='utf-8')
    (out / 'dir').mkdir(exist_ok=True)
    command = rng.choice(COMMANDS)
    actions = [a for a in _sub_parser(command)._actions if a.dest != 'help']
    chosen = [a for a in actions if a.required or (not a.option_strings and a.nargs != '?')]
    optional = [a for a in actions if a not in chosen]
    chosen += rng.sample(optional, min(len(optional), rng.randint(1, 3)))
    argv = [command]
    fresh = out / 'fresh'
    for action in chosen:
        if action.nargs == 0:
            argv.append(action.option_strings[0])
            continue
        if not action.option_strings and action.dest == 'bags':
            values = [_input(rng, 'bags', seeds, odd)] if rng.random() < 0.3 else \
                [str(seeds / ('ex_sq' if command in ('identify', 'validate') else 'lfc_sq'))]
        elif action.required and action.dest in ('bag', 'out') and rng.random() < 0.6:
            values = [str(fresh)]
        elif action.required and action.dest == 'base' and rng.random() < 0.6:
            values = ['hfc']
        elif action.dest == 'cylinder' and not action.option_strings and rng.random() < 0.6:
            values = ['hfc']
        elif action.dest == 'mode' or (action.choices and not action.option_strings):
            values = [rng.choice([str(c) for c in action.choices])]
        else:
            values = _value(rng, action, seeds, odd, out)
        if action.option_strings and len(values) == 1 and values[0].startswith('-'):
            argv.append(f'{action.option_strings[0]}={values[0]}')  # not read as an option
        else:
            argv += ([action.option_strings[0]] if action.option_strings else []) + values
    if command == 'simulate':
        kind = argv[argv.index('--trajectory') + 1] if '--trajectory' in argv else 'multistep'
        argv += ['--trajectory-param', SHORT.get(kind, 'duration=0.2')]
    if command == 'excite' and '--duration-s' not in argv:
        argv += ['--duration-s', '0.5']
    return argv, [fresh]


# ---- Study tables --------------------------------------------------------------------------

CELLS = ('', 'nan', 'inf', '-inf', '1e308', '-1', 'x', '9' * 30, '{', '[', '[{"rmse_mm": "x"}]',
         '{"a": 1}', '[' * 5000 + ']' * 5000, '1e-400', 'smc99', 'ok', 'failed', '\u00e9',
         '5e-324', '0', '1.5', 'null', '[]', '{}', '"', 'a,b', 'a\nb')


def mutate_table(rng: random.Random, data: bytes) -> bytes:
    """Return a study table (CSV) with cells, rows, header or syntax edited."""
    text = data.decode('utf-8')
    rows = list(csv.reader(io.StringIO(text)))
    op = rng.choice(('cell', 'cell', 'cell', 'row', 'header', 'columns', 'syntax', 'size'))
    if op == 'cell' and len(rows) > 1:
        r = rng.randrange(1, len(rows))
        c = rng.randrange(len(rows[r]))
        rows[r][c] = rng.choice(CELLS)
    elif op == 'row':
        r = rng.randrange(1, len(rows))
        rows = rng.choice((rows[:1], rows + [rows[r]] * 3, rows + [rows[r][:-3]],
                           rows + [rows[r] + ['extra']], rows[:1] + rows[1:][::-1],
                           rows + [[]], rows[1:]))
    elif op == 'header':
        rows[0] = rng.choice((rows[0][::-1], rows[0][:-1], rows[0] + ['x'],
                              [rows[0][0].upper()] + rows[0][1:], ['\ufeff' + rows[0][0]]
                              + rows[0][1:]))
    elif op == 'columns':
        j = rng.randrange(len(rows[0]))
        rows = [row[:j] + row[j + 1:] for row in rows]
    buf = io.StringIO()
    csv.writer(buf, lineterminator='\n').writerows(rows)
    out = buf.getvalue().encode('utf-8')
    if op == 'syntax':
        at = rng.randrange(len(out))
        out = out[:at] + rng.choice((b'"', b'\x00', b'\r', b'\xff', b'\n', b',,,')) + out[at:]
    elif op == 'size':
        out += rng.choice((b'x' * 200_000, (rows[-1][0] + ',' * 40 + '\n').encode() * 20_000))
    return out


# ---- Cases ---------------------------------------------------------------------------------

#: Seed documents, parsed once.
_DOCS: dict[Path, Any] = {}


def _doc_case(rng: random.Random, source: Path, target: Path) -> Path:
    if source not in _DOCS:
        _DOCS[source] = yaml.load(source.read_text(encoding='utf-8'), Loader=_LOADER)
    target.write_text(dump(mutate_document(rng, _DOCS[source])), encoding='utf-8')
    return target


def _cylinder_command(rng: random.Random, cyl: Path, seeds: Path,
                      out: Path) -> tuple[list[str], list[Path]]:
    command = rng.choice(('simulate', 'simulate', 'excite', 'validate', 'identify'))
    bag = out / 'b'
    if command == 'simulate':
        controller = rng.choice(('smc3', 'smci7', 'smc7'))
        return (['simulate', '--cylinder', str(cyl), '--controller', controller,
                 '--trajectory', 'sine', '--trajectory-param', 'duration=0.2', '--bag', str(bag),
                 '--json'], [bag])
    if command == 'excite':
        mode = rng.choice(('random', 'push', 'endstop'))
        return (['excite', mode, '--cylinder', str(cyl), '--duration-s', '0.5', '--bag',
                 str(bag)], [bag])
    if command == 'validate':
        return ['validate', str(cyl), str(seeds / 'lfc_sq'), '--json'], []
    return (['identify', str(seeds / 'ex_sq'), '--base', str(cyl), '--out', str(out / 'c.yaml'),
             '--only', 'valves'], [out / 'c.yaml'])


def make_case(family: str, rng: random.Random, seeds: Path,
              work: Path) -> tuple[list[str], list[Path]]:
    """Write one mutated input of `family` under `work`; return its command and outputs."""
    out = work / 'out'
    out.mkdir()
    if family == 'cylinder doc':
        cyl = _doc_case(rng, seeds / 'cylinder.yaml', work / 'cyl.yaml')
        return _cylinder_command(rng, cyl, seeds, out)
    if family == 'gains doc':
        controller = rng.choice(('smc7', 'smci3', 'dvmpc'))
        gains = _doc_case(rng, seeds / f'{controller}.gains.yaml', work / 'gains.yaml')
        bag = out / 'b'
        zoh_ms = '5' if controller == 'dvmpc' else '0'   # the hold each seed was written for
        return (['simulate', '--controller', controller, '--gains', str(gains), '--zoh-ms',
                 zoh_ms, '--trajectory', 'sine', '--trajectory-param', 'duration=0.2', '--bag',
                 str(bag)], [bag])
    if family == 'spec doc':
        return ['load-spec', str(_doc_case(rng, seeds / 'spec.yaml', work / 'spec.yaml'))], []
    if family == 'yaml text':
        kind = rng.choice(('cylinder', 'gains', 'spec'))
        source = {'cylinder': 'cylinder.yaml', 'gains': 'smci3.gains.yaml',
                  'spec': 'spec.yaml'}[kind]
        target = work / source
        target.write_bytes(mutate_yaml_text(rng, (seeds / source).read_text(encoding='utf-8')))
        if kind == 'spec':
            return ['load-spec', str(target)], []
        if kind == 'gains':
            return (['simulate', '--controller', 'smci3', '--gains', str(target), '--trajectory',
                     'sine', '--trajectory-param', 'duration=0.2', '--bag', str(out / 'b')],
                    [out / 'b'])
        return _cylinder_command(rng, target, seeds, out)
    if family in ('bag messages', 'bag metadata'):
        bag = bag_case(rng, seeds, work, metadata=family == 'bag metadata')
        return bag_command(rng, bag, out)
    if family == 'flags':
        return flag_case(rng, seeds, work)
    table = work / 'table.csv'
    table.write_bytes(mutate_table(rng, (seeds / 'table.csv').read_bytes()))
    return ['report', str(table), '--out', str(out / 'r.md')], [out / 'r.md']
