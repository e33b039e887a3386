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
Where the package's data files live, and the one bounded reader of every YAML file it reads.

`read_yaml` is what the cylinder, gains, study, tuning and rig loaders and the bag reader's
metadata.yaml use: it reads only regular files, at most `MAX_YAML_BYTES`, as UTF-8; it refuses
documents whose aliases expand beyond `MAX_YAML_NODES` (a few lines of anchors can expand to
gigabytes), nesting deeper than `MAX_YAML_DEPTH`,
keys that are not strings, duplicate keys and integers beyond 64 bits; every refusal is one
ConfigError naming the file, and the line and column where there is one.
"""

from __future__ import annotations

import copy
import functools
import os
from pathlib import Path
import re
import stat
import sys
from typing import Any

import yaml

from pneumatic_servo.errors import ConfigError, one_line, yaml_error_line

PACKAGE = 'pneumatic_servo'


def share_dir() -> Path:
    """
    Return the directory holding `config/` and `launch/`.

    Tries, in order: the source tree beside this module (a checkout or editable install), the
    ament index (a colcon install), then `<prefix>/share/pneumatic_servo` (a pip install).
    """
    source = Path(__file__).resolve().parent.parent
    if (source / 'config').is_dir() and (source / 'package.xml').is_file():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory(PACKAGE))
    except Exception:  # noqa: BLE001 - ament is optional; any failure means "not a colcon install"
        pass
    for prefix in (sys.prefix, os.environ.get('VIRTUAL_ENV', ''), '/usr/local', '/usr'):
        candidate = Path(prefix) / 'share' / PACKAGE
        if (candidate / 'config').is_dir():
            return candidate
    raise FileNotFoundError(
        f'cannot find the {PACKAGE} data files (config/): not a source tree, no ament index '
        f'entry and no {sys.prefix}/share/{PACKAGE}; reinstall the package')


def config_path(name: str) -> Path:
    """Return the path of `config/<name>` (name may omit the `.yaml` suffix)."""
    if not name.endswith('.yaml'):
        name += '.yaml'
    return share_dir() / 'config' / name


#: Largest YAML document read [bytes]: the package's files are under 20 kB, a bag's
#: metadata.yaml a few kB per topic; a larger one is refused before it is parsed.
MAX_YAML_BYTES = 1 << 20
#: Deepest nesting of mappings and sequences accepted (the package's files nest 4 levels).
MAX_YAML_DEPTH = 32
#: Most nodes a document may expand to, aliases expanded (the package's files hold a few thousand).
MAX_YAML_NODES = 100_000
#: Longest integer literal accepted [digits]: 2^63 has 19; longer is refused, not rounded.
_MAX_INT_DIGITS = 19


def read_regular(path: str | Path, limit: int) -> bytes:
    """
    Return the bytes of the regular file `path`, refused (ConfigError) above `limit` bytes.

    Opened without blocking and checked after opening: a FIFO or a device is refused, never
    read (reading a FIFO would wait forever for a writer).
    """
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, 'O_NONBLOCK', 0))
    except OSError as exc:
        raise ConfigError(f'{path}: cannot read ({exc.strerror})') from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise ConfigError(f'{path}: not a regular file (a FIFO, device or directory); '
                              f'refused')
        if info.st_size > limit:
            raise ConfigError(f'{path}: {info.st_size} bytes, more than the {limit} accepted')
        chunks, size = [], 0
        while chunk := os.read(fd, 1 << 16):
            chunks.append(chunk)
            size += len(chunk)
            if size > limit:
                raise ConfigError(f'{path}: more than the {limit} bytes accepted')
    except OSError as exc:
        raise ConfigError(f'{path}: cannot read ({exc.strerror})') from None
    finally:
        os.close(fd)
    return b''.join(chunks)


def _problem(node: yaml.Node, text: str) -> yaml.constructor.ConstructorError:
    return yaml.constructor.ConstructorError(None, None, text, node.start_mark)


class _StrictLoader(getattr(yaml, 'CSafeLoader', yaml.SafeLoader)):  # type: ignore[misc]
    """
    A safe loader: string keys once each, bounded integers, and `1e3`, `1.0e3` as numbers.

    YAML 1.1 (PyYAML) resolves a float only with a dot and a signed exponent, so `1.0e3` would
    be the string '1.0e3'; YAML 1.2 and every user mean the number. It parses with libyaml
    where PyYAML has it (a study loads a cylinder file per run: 8 ms each in pure Python).
    """

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        if not isinstance(node, yaml.MappingNode):
            raise _problem(node, f'expected a mapping, found a {node.id}')
        seen: dict[Any, Any] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            if not isinstance(key, str):
                raise _problem(key_node, f'a key must be a string, found a '
                                         f'{type(key).__name__}')
            if key in seen:
                raise _problem(key_node, f'duplicate key {key[:40]!r} (first at line '
                                         f'{seen[key].start_mark.line + 1}); each key may '
                                         f'appear once')
            seen[key] = key_node
        return super().construct_mapping(node, deep=deep)

    def construct_yaml_int(self, node: yaml.ScalarNode) -> int:
        digits = sum(c.isdigit() for c in str(node.value))
        if digits > _MAX_INT_DIGITS:
            raise _problem(node, f'an integer of {digits} digits; at most {_MAX_INT_DIGITS} '
                                 f'are accepted')
        return super().construct_yaml_int(node)

    # an explicit tag on a scalar that is not of its kind: PyYAML's own constructors raise
    # KeyError (`!!bool x`) or AttributeError (`!!timestamp x`) there
    def construct_yaml_bool(self, node: yaml.ScalarNode) -> bool:
        value = self.construct_scalar(node)
        if value.lower() not in self.bool_values:
            raise _problem(node, f'{value[:40]!r} is not a boolean')
        return super().construct_yaml_bool(node)

    def construct_yaml_timestamp(self, node: yaml.ScalarNode) -> Any:
        value = self.construct_scalar(node)
        if self.timestamp_regexp.match(value) is None:
            raise _problem(node, f'{value[:40]!r} is not a timestamp')
        return super().construct_yaml_timestamp(node)


_StrictLoader.add_constructor('tag:yaml.org,2002:int', _StrictLoader.construct_yaml_int)
_StrictLoader.add_constructor('tag:yaml.org,2002:bool', _StrictLoader.construct_yaml_bool)
_StrictLoader.add_constructor('tag:yaml.org,2002:timestamp',
                              _StrictLoader.construct_yaml_timestamp)
_StrictLoader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$'),
    list('-+0123456789.'))


def _check_events(text: str) -> None:
    """
    Refuse deep nesting, and aliases that expand beyond MAX_YAML_NODES, before a node is built.

    An alias is a reference (the loader shares the object), but whoever walks the document
    walks its expansion: nine anchors of nine make 43 million nodes out of 200 bytes. Each
    anchor's expanded size is counted as its node ends; an alias adds it to the total.
    """
    depth, total = 0, 0
    sizes: dict[str, int] = {}
    frames: list[list] = []  # [anchor, expanded size so far] of each open collection

    def grow(n: int, event: yaml.Event) -> None:
        nonlocal total
        total += n
        for frame in frames:
            frame[1] += n
        if total > MAX_YAML_NODES:
            raise yaml.composer.ComposerError(
                None, None,
                f'holds or expands to more than {MAX_YAML_NODES} nodes (an alias bomb?)',
                event.start_mark)

    for event in yaml.parse(text, Loader=_StrictLoader):
        if isinstance(event, yaml.AliasEvent):
            if event.anchor not in sizes:
                raise yaml.composer.ComposerError(
                    None, None, f'alias *{str(event.anchor)[:40]} refers to no complete anchor',
                    event.start_mark)
            grow(sizes[event.anchor], event)
        elif isinstance(event, yaml.ScalarEvent):
            grow(1, event)
            if event.anchor is not None:
                sizes[event.anchor] = 1
        elif isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > MAX_YAML_DEPTH:
                raise yaml.composer.ComposerError(
                    None, None, f'nested deeper than {MAX_YAML_DEPTH} levels', event.start_mark)
            grow(1, event)
            frames.append([event.anchor, 1])
        elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
            depth -= 1
            anchor, size = frames.pop()
            if anchor is not None:
                sizes[anchor] = size


#: Documents up to this size are parsed once per content (`_load_cached`, 32 of them): the
#: node's parameter checks read the same gains files at every `ros2 param set`, and parsing
#: them is most of a swap's validation (about 3 ms a file in pure-Python YAML).
MAX_CACHED_BYTES = 256 * 1024


def _load(text: str) -> Any:
    _check_events(text)
    return yaml.load(text, Loader=_StrictLoader)  # noqa: S506 - a SafeLoader subclass


#: Keyed by the text itself, so an edited file is parsed again; an error is never cached.
_load_cached = functools.lru_cache(maxsize=32)(_load)


def parse_yaml(data: bytes, file: object) -> Any:
    """Return the one YAML document in `data` (read from `file`); ConfigError naming file."""
    if len(data) > MAX_YAML_BYTES:
        raise ConfigError(f'{file}: {len(data)} bytes, more than the {MAX_YAML_BYTES} accepted')
    try:
        text = data.decode('utf-8')
    except UnicodeDecodeError as exc:
        line = data.count(b'\n', 0, exc.start) + 1
        column = exc.start - (data.rfind(b'\n', 0, exc.start) + 1) + 1
        raise ConfigError(f'{file}: not UTF-8 text (byte 0x{data[exc.start]:02x} at line '
                          f'{line}, column {column})') from None
    try:
        if len(data) > MAX_CACHED_BYTES:
            return _load(text)
        return copy.deepcopy(_load_cached(text))   # callers may edit what they get
    except yaml.YAMLError as exc:
        raise ConfigError(yaml_error_line(file, exc)) from None
    except (ValueError, OverflowError) as exc:  # a constructor's, e.g. a date 2026-13-45
        raise ConfigError(f'{file}: invalid YAML ({one_line(exc)[:200]})') from None


def read_yaml(path: str | Path, limit: int = MAX_YAML_BYTES) -> Any:
    """Return the YAML document of the file `path`, read by `read_regular` and `parse_yaml`."""
    return parse_yaml(read_regular(path, limit), path)
