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
Reading and writing runs as ROS 2 bags with rosbags, in the topics of `interface`.

Format: rosbag2 metadata version 8, with the sqlite3 storage (default) or mcap. rosbags 0.11
writes versions 8 and 9 only; version 8 is the oldest, and Humble's metadata reader (which has no
upper version check and reads the fields up to version 5) and Jazzy's both accept it; sqlite3 is
the default storage on Humble, mcap Jazzy's (on Humble it needs the rosbag2_storage_mcap plugin)
and opens in Foxglove and PlotJuggler without ROS. Message definitions are stored in the bag, so
PlotJuggler and AnyReader need no installed types.

Writing streams (`BagRecorder`): each sample's messages are written as they come, into a hidden
sibling directory that is renamed onto the destination only when the bag is complete, so an
interrupted or failed write leaves nothing behind. Reading for scores (`read_arrays`) streams
too: messages of the interface's fixed layout are decoded in numpy chunks, not one by one.
"""

from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path
import re
import shutil
import sqlite3
import stat
import struct
import tempfile
from types import TracebackType
from typing import Callable, Iterator, Mapping, Sequence

import apsw
try:   # the decompressor rosbags reads a zstd bag with (Python 3.14 has it, before a backport)
    from compression.zstd import ZstdError
except ImportError:
    from backports.zstd import ZstdError
import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import ReaderError, StoragePlugin, Writer
from rosbags.serde import SerdeError
from rosbags.typesys import get_types_from_msg, get_typestore, Stores

from pneumatic_servo.errors import ConfigError, InputError, one_line, shown
from pneumatic_servo.experiment.evaluation import StreamingScorer
from pneumatic_servo.model.params import CylinderParams, CYLINDERS, load_cylinder
from pneumatic_servo.record import check_finite, Run
from pneumatic_servo.resources import parse_yaml, read_regular
from pneumatic_servo.signals import Reference, Sample, Truth, ValveCommand
from pneumatic_servo.wire import interface as itf

BAG_VERSION = 8
#: The storages a bag can be written in (`--storage`); the first is the default.
STORAGES = {'sqlite3': StoragePlugin.SQLITE3, 'mcap': StoragePlugin.MCAP}
DEFAULT_STORAGE = 'sqlite3'

#: control_msgs is not in rosbags' built-in stores: its two definitions, as in control_msgs.
_CONTROL_MSGS = {
    'control_msgs/msg/InterfaceValue': 'string[] interface_names\nfloat64[] values\n',
    'control_msgs/msg/DynamicJointState': (
        'std_msgs/Header header\nstring[] joint_names\n'
        'control_msgs/InterfaceValue[] interface_values\n'),
}


class BagError(InputError):
    """A bag that cannot be read or written as a pneumatic_servo run; the message says why."""


#: Largest metadata.yaml read [bytes]: rosbag2 writes a few kB per topic.
MAX_METADATA_BYTES = 256 * 1024
#: What a corrupt storage file or message makes rosbags (and the CDR decoder) raise (an mcap
#: length beyond 2**63 read by rosbags: OverflowError; data that a metadata.yaml says is zstd
#: but is not: ZstdError).
_CORRUPT = (AnyReaderError, ReaderError, SerdeError, struct.error, IndexError, KeyError,
            ValueError, UnicodeError, OSError, EOFError, OverflowError, sqlite3.Error,
            apsw.Error, ZstdError)
#: ... and, since rosbags does not check the types of what it reads, inside rosbags' calls only.
_ROSBAGS_CORRUPT = (*_CORRUPT, AttributeError, TypeError)
#: The types of the metadata.yaml fields rosbags reads (a dict: a mapping of these; a list of
#: one: its items); checked before rosbags reads them, so that a wrong one is named.
_METADATA_TYPES = {
    'version': int, 'storage_identifier': str, 'relative_file_paths': [str],
    'duration': {'nanoseconds': int}, 'starting_time': {'nanoseconds_since_epoch': int},
    'message_count': int, 'compression_format': str, 'compression_mode': str,
    'ros_distro': str, 'files': [{'path': str, 'message_count': int,
                                  'duration': {'nanoseconds': int},
                                  'starting_time': {'nanoseconds_since_epoch': int}}],
    'topics_with_message_count': [{
        'message_count': int,
        'topic_metadata': {'name': str, 'type': str, 'serialization_format': str,
                           'offered_qos_profiles': (str, list), 'type_description_hash': str}}],
}

#: How far a recorded position may lie beyond the cylinder's end stops [m]: an encoder's
#: homing offset; farther is not a position of that cylinder.
STROKE_MARGIN = 0.01


@dataclass(frozen=True)
class Bounds:
    """
    The physically possible positions [m] and pressures [Pa] of a recorded sample.

    Positions within STROKE_MARGIN of the cylinder's end stops [y_a0, y_b0]; pressures (the
    chambers' and the supply's) in [0, 2 Ps]. Without a known cylinder, `WIDE`: the widest any
    cylinder file allows (strokes up to 10 m, supplies up to 2 MPa).
    """

    y_low: float
    y_high: float
    p_high: float
    what: str

    @classmethod
    def of(cls, cylinder: CylinderParams, margin: float = STROKE_MARGIN) -> 'Bounds':
        """Return the bounds of `cylinder`'s stroke (widened by `margin` [m]) and supply."""
        geo = cylinder.geometry
        return cls(geo.y_a0 - margin, geo.y_b0 + margin, 2.0 * cylinder.ps,
                   f'the {cylinder.name} cylinder')

    def check(self, path: Path, t_ns: np.ndarray, y: np.ndarray, p: np.ndarray,
              what: str = 'sample') -> None:
        """Raise BagError naming the first sample (by stamp) outside the bounds."""
        for name, values, low, high, unit in (
                ('position', y, self.y_low, self.y_high, 'm'),
                ('pressure', p, 0.0, self.p_high, 'Pa')):
            out = ~((values >= low) & (values <= high))
            bad = out.any(axis=1) if values.ndim > 1 else out
            if bad.any():
                k = int(np.argmax(bad))
                value = float(values[k] if values.ndim == 1 else values[k][np.argmax(out[k])])
                where = f'{path}: {what} at t = {t_ns[k] / 1e9:.9g} s: {name} {value:.6g}'
                if not np.isfinite(value):
                    raise BagError(f'{where} is not a finite number')
                raise BagError(f'{where} {unit} is outside [{low:.6g}, {high:.6g}] {unit}, '
                               f'possible for {self.what}')


WIDE = Bounds(-10.0, 20.0, 4e6, 'any cylinder file')


def make_typestore():
    """Return Humble's type store with control_msgs' DynamicJointState registered."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    for name, text in _CONTROL_MSGS.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


TYPESTORE = make_typestore()

_T = TYPESTORE.types
MESSAGES = itf.MessageSet(
    Time=_T['builtin_interfaces/msg/Time'],
    Header=_T['std_msgs/msg/Header'],
    DynamicJointState=_T['control_msgs/msg/DynamicJointState'],
    InterfaceValue=_T['control_msgs/msg/InterfaceValue'],
    DiagnosticArray=_T['diagnostic_msgs/msg/DiagnosticArray'],
    DiagnosticStatus=_T['diagnostic_msgs/msg/DiagnosticStatus'],
    KeyValue=_T['diagnostic_msgs/msg/KeyValue'],
    Clock=_T['rosgraph_msgs/msg/Clock'],
    float_array=lambda values: np.asarray(values, dtype=np.float64),
    byte=int,
)

#: Zero durations mean 'default' (infinite) to rmw, as a Humble recording stores them.
_DEFAULT_TIME = QosTime(0, 0)


def _qos(spec: itf.QosSpec) -> Qos:
    return Qos(
        history=QosHistory.KEEP_LAST, depth=spec.depth,
        reliability=QosReliability.RELIABLE if spec.reliable else QosReliability.BEST_EFFORT,
        durability=(QosDurability.TRANSIENT_LOCAL if spec.transient_local
                    else QosDurability.VOLATILE),
        deadline=_DEFAULT_TIME, lifespan=_DEFAULT_TIME, liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=_DEFAULT_TIME, avoid_ros_namespace_conventions=False)


def bag_topic(name: str) -> str:
    """Return the fully qualified topic name a root-namespace graph records."""
    return name if name.startswith('/') else '/' + name


def check_destination(path: Path | str) -> Path:
    """Return `path` as a Path if a new bag can go there; else raise BagError saying why."""
    path = Path(path)
    if os.path.lexists(path):
        what = 'is a dangling symlink' if path.is_symlink() and not path.exists() else 'exists'
        raise BagError(f'{path}: output path {what}; choose a new one (nothing was written)')
    parent = path.parent
    if not parent.is_dir():
        raise BagError(f'{parent}: directory does not exist (nothing was written)')
    check_writable(parent, path)
    return path


def check_writable(directory: Path, path: Path | None = None) -> None:
    """
    Raise BagError (naming `path`, else `directory`) unless `directory` takes a new file.

    Probed by creating and removing a directory there: permissions alone do not tell (/proc
    is 0555 yet root may not create there, a read-only mount ignores them), so a command that
    writes checks with this before its work.
    """
    try:
        os.rmdir(tempfile.mkdtemp(prefix='.probe.', dir=directory))
    except OSError as exc:
        raise BagError(f'{path or directory}: cannot write here ({exc.strerror}; nothing was '
                       f'written)') from None


class BagRecorder:
    """
    A `Recorder` writing each sample's messages as they come, in the topics of `interface`.

    The sample k, its reference, the controller's state, the command answering it and the
    plant's truth (simulation only) are all stamped and logged at the sample time t_k; `close`
    adds the `metrics` topic's final report (scored on the way, by its own scorer or by
    `scorer`, which its owner feeds) and renames the finished bag onto `path`. Use it as a
    context manager: leaving the block by an exception (a full disk, Ctrl-C), or without
    `close`, removes everything written. The destination is checked and
    the bag opened at construction, so a bad path fails before a run starts.
    """

    def __init__(self, path: Path | str, *, controller: str,
                 metadata: Mapping[str, str] | None = None,
                 storage: str = DEFAULT_STORAGE, scorer: StreamingScorer | None = None) -> None:
        if storage not in STORAGES:
            raise BagError(f'storage = {storage!r} is unknown; choose one of '
                           f'{", ".join(STORAGES)}')
        self.path = check_destination(path)
        self._controller = controller
        self._metadata = dict(metadata or {})
        self._feeds_scorer = scorer is None
        self._scorer = StreamingScorer() if scorer is None else scorer
        self._last_t: float | None = None
        self._count = 0
        try:
            self._tmp = Path(tempfile.mkdtemp(prefix=f'.{self.path.name}.', suffix='.partial',
                                              dir=self.path.parent))
        except OSError as exc:
            raise BagError(f'{self.path}: cannot write here ({exc.strerror}; nothing was '
                           f'written)') from None
        self._writer: Writer | None = None
        try:
            self._writer = Writer(self._tmp / self.path.name, version=BAG_VERSION,
                                  storage_plugin=STORAGES[storage])
            self._writer.open()
        except Exception as exc:  # noqa: BLE001 - rosbags wraps OSError in its own types
            self.discard()
            raise BagError(f'{self.path}: cannot write a bag here ({exc}; nothing was '
                           f'written)') from None
        try:
            self._prepare()
        except BaseException:
            self.discard()
            raise
        self._closed = False

    def _prepare(self) -> None:
        """Build the message encoder and add the connections every run has."""
        self._cdr = CdrEncoder()
        self._conn: dict[str, object] = {}
        for name, msgtype, qos in ((itf.TOPIC_SAMPLE, itf.DYNAMIC_JOINT_STATE, itf.QOS_DATA),
                                   (itf.TOPIC_VALVE_COMMAND, itf.DYNAMIC_JOINT_STATE,
                                    itf.QOS_DATA),
                                   (itf.TOPIC_REFERENCE, itf.DYNAMIC_JOINT_STATE, itf.QOS_DATA),
                                   (itf.TOPIC_CONTROLLER_STATE, itf.DYNAMIC_JOINT_STATE,
                                    itf.QOS_DATA),
                                   (itf.TOPIC_CLOCK, itf.CLOCK, itf.QOS_CLOCK)):
            self._connect(name, msgtype, qos)

    def _connect(self, name: str, msgtype: str, qos: itf.QosSpec) -> None:
        assert self._writer is not None
        self._conn[name] = self._writer.add_connection(
            bag_topic(name), msgtype, typestore=TYPESTORE, offered_qos_profiles=[_qos(qos)])

    def _write(self, topic: str, ns: int, raw: bytes | bytearray) -> None:
        assert self._writer is not None
        self._writer.write(self._conn[topic], ns, raw)

    def record(self, sample: Sample, reference: Reference | None, command: ValveCommand | None,
               internals: Mapping[str, float], truth: Truth | None) -> None:
        """
        Write sample k's messages (a `Recorder`).

        A reference or command of None, or empty internals, is not written (a recording that
        lost that message), and the sample is then not scored.
        """
        cdr, t = self._cdr, sample.t
        ns = itf.to_nanoseconds(t)
        self._write(itf.TOPIC_CLOCK, ns, cdr.clock(t))
        self._write(itf.TOPIC_SAMPLE, ns, cdr.sample(sample))
        if reference is not None:
            self._write(itf.TOPIC_REFERENCE, ns, cdr.reference(t, reference))
        if internals:
            self._write(itf.TOPIC_CONTROLLER_STATE, ns,
                        cdr.controller_state(t, self._controller, internals))
        if command is not None:
            self._write(itf.TOPIC_VALVE_COMMAND, ns, cdr.command(t, command))
        if truth is not None:
            if itf.TOPIC_TRUTH not in self._conn:
                self._connect(itf.TOPIC_TRUTH, itf.DYNAMIC_JOINT_STATE, itf.QOS_DATA)
            self._write(itf.TOPIC_TRUTH, ns, cdr.truth(truth))
        if self._feeds_scorer and reference is not None and command is not None:
            self._scorer.record(sample, reference, command, internals, truth)
        self._last_t = t
        self._count += 1

    def close(self) -> None:
        """Finish the bag (final metrics report, metadata) and move it onto the destination."""
        if self._closed:
            return
        assert self._writer is not None
        try:
            metrics = self._scorer.metrics
        except ValueError:
            metrics = None  # a run that cannot be scored is still recorded, without a report
        if metrics is not None and self._last_t is not None:
            self._connect(itf.TOPIC_METRICS, itf.DIAGNOSTIC_ARRAY, itf.QOS_LATCHED)
            msg = itf.encode_metrics(MESSAGES, self._last_t, itf.final_report(metrics),
                                     message=f'final ({self._count} samples)')
            self._write(itf.TOPIC_METRICS, itf.to_nanoseconds(self._last_t),
                        TYPESTORE.serialize_cdr(msg, itf.DIAGNOSTIC_ARRAY))
        if self._metadata:
            self._writer.set_custom_data('pneumatic_servo', ' '.join(
                f'{k}={v}' for k, v in sorted(self._metadata.items())))
        self._writer.close()
        self._writer = None
        if os.path.lexists(self.path):
            self._closed = True
            raise BagError(f'{self.path}: appeared while recording; the complete bag is kept '
                           f'at {self._tmp / self.path.name}')
        os.rename(self._tmp / self.path.name, self.path)
        os.rmdir(self._tmp)
        self._closed = True

    def discard(self) -> None:
        """Remove everything written so far (the run was interrupted or failed)."""
        writer, self._writer = self._writer, None
        if writer is not None:
            try:
                writer.close()
            except Exception:  # noqa: BLE001,S110 - the bag is removed anyway
                pass
        shutil.rmtree(self._tmp, ignore_errors=True)
        self._closed = True

    def __enter__(self) -> 'BagRecorder':
        """Return the recorder; the block's end discards an unfinished bag."""
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        """Discard the bag unless `close` finished it."""
        if not self._closed:
            self.discard()


#: The bag metadata key of the position frame it was recorded in: the cylinder file's y_a0 [m]
#: (the reading at the chamber-A end stop), so that a file with another frame can shift it.
FRAME_KEY = 'y_a0_m'


def write_run(path: Path | str, run: Run, storage: str = DEFAULT_STORAGE, *,
              frame: float | None = None) -> Path:
    """
    Write a run in memory as a bag at `path` (a new directory); refuses an existing path.

    `frame` (the y_a0 [m] of the cylinder file the readings are in) goes into the metadata
    under FRAME_KEY, beside the run's own metadata.
    """
    def at(items: list, k: int):
        return items[k] if k < len(items) else None

    metadata = dict(run.metadata)
    if frame is not None:
        metadata[FRAME_KEY] = repr(float(frame))
    with BagRecorder(path, controller=run.controller, metadata=metadata,
                     storage=storage) as bag:
        for k, sample in enumerate(run.samples):
            bag.record(sample, at(run.references, k), at(run.commands, k),
                       at(run.internals, k) or {}, at(run.truths, k))
        bag.close()
    return bag.path


def _find(connections: Sequence, suffix: str):
    matches = [c for c in connections if c.topic.endswith('/' + suffix) or c.topic == suffix]
    return matches[0] if matches else None


def _metadata(path: Path) -> dict:
    """Return a bag's information from its metadata.yaml; BagError if it is not a bag."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise BagError(f'{path}: no such bag') from None
    except OSError as exc:   # a name too long, a directory not searchable, a link loop
        raise BagError(f'{path}: cannot be read ({exc.strerror})') from None
    if not stat.S_ISDIR(mode):
        raise BagError(f'{path}: not a bag (a bag is a directory with metadata.yaml)')
    metadata = path / 'metadata.yaml'
    if not os.path.lexists(metadata):
        raise BagError(f'{path}: not a bag (no metadata.yaml)')
    try:
        info = parse_yaml(read_regular(metadata, MAX_METADATA_BYTES), metadata)
    except ConfigError as exc:
        raise BagError(f'{exc}; not a readable ROS 2 bag') from None
    bag = info.get('rosbag2_bagfile_information') if isinstance(info, dict) else None
    if not isinstance(bag, dict):
        raise BagError(f'{metadata}: no rosbag2_bagfile_information mapping; not a readable '
                       f'ROS 2 bag')
    _check_types(metadata, bag, _METADATA_TYPES, 'rosbag2_bagfile_information')
    custom = bag.get('custom_data')
    if custom is not None and not (isinstance(custom, dict) and
                                   all(isinstance(v, str) for v in custom.values())):
        raise BagError(f'{metadata}: custom_data must map names to strings; not a readable '
                       f'ROS 2 bag')
    _storage_files(path, bag)
    return bag


def _check_types(file: Path, node: dict, types: dict, where: str) -> None:
    """Raise BagError naming the first field of `node` whose type is not that of `types`."""
    for key, kind in types.items():
        if key not in node:
            continue
        value, field = node[key], f'{where}.{key}'
        if isinstance(kind, dict):
            if not isinstance(value, dict):
                raise BagError(f'{file}: {field} must be a mapping; not a readable ROS 2 bag')
            _check_types(file, value, kind, field)
        elif isinstance(kind, list):
            if not isinstance(value, list):
                raise BagError(f'{file}: {field} must be a list; not a readable ROS 2 bag')
            for k, item in enumerate(value):
                if isinstance(kind[0], dict):
                    if not isinstance(item, dict):
                        raise BagError(f'{file}: {field}[{k}] must be a mapping; not a '
                                       f'readable ROS 2 bag')
                    _check_types(file, item, kind[0], f'{field}[{k}]')
                elif not isinstance(item, kind[0]):
                    raise BagError(f'{file}: {field}[{k}] must be a {kind[0].__name__}; not a '
                                   f'readable ROS 2 bag')
        elif isinstance(value, bool) or not isinstance(value, kind):
            names = '/'.join(t.__name__ for t in (kind if isinstance(kind, tuple) else (kind,)))
            raise BagError(f'{file}: {field} = {shown(value)} must be a {names}; not a '
                           f'readable ROS 2 bag')


def _storage_files(path: Path, info: dict) -> list[Path]:
    """
    Return the storage files metadata.yaml lists, each checked to be a regular file.

    Refused before any reader opens them: a FIFO would block the reader forever.
    """
    files = info.get('relative_file_paths')
    if not isinstance(files, list) or not files or not all(isinstance(f, str) for f in files):
        raise BagError(f'{path}: metadata.yaml relative_file_paths lists no storage files')
    out = []
    for name in files:
        file = path / name
        try:
            mode = os.stat(file).st_mode
        except (OSError, ValueError) as exc:
            raise BagError(f'{path}: storage file {name[:80]!r} cannot be read '
                           f'({getattr(exc, "strerror", None) or one_line(exc)})') from None
        if not stat.S_ISREG(mode):
            raise BagError(f'{path}: storage file {name[:80]!r} is not a regular file (a FIFO, '
                           f'device or directory); refused')
        out.append(file)
    return out


def bounds_of_bag(path: Path | str) -> Bounds:
    """
    Return the bounds of the cylinder a bag's metadata names, when it names a preset.

    The runner records `cylinder=<preset or file>` in the bag's custom data; a cylinder file
    is not opened from a path a bag holds, so any other bag gets `WIDE`.
    """
    return _bounds_of(_metadata(Path(path)))


def _bounds_of(info: dict) -> Bounds:
    custom = info.get('custom_data')
    text = custom.get('pneumatic_servo') if isinstance(custom, dict) else None
    match = re.search(r'(?:^| )cylinder=(\S+)', text) if isinstance(text, str) else None
    if match and match.group(1) in CYLINDERS:
        return Bounds.of(load_cylinder(match.group(1)))
    return WIDE


def _open(path: Path, info: dict | None = None) -> AnyReader:
    """Open a bag with rosbags (`info`: its metadata, if already checked); BagError if not."""
    if info is None:
        _metadata(path)
    try:
        reader = AnyReader([path], default_typestore=TYPESTORE)
        reader.open()
    except _ROSBAGS_CORRUPT as exc:
        raise BagError(f'{path}: not a readable ROS 2 bag ({_reason(exc)})') from None
    return reader


def _reason(exc: BaseException) -> str:
    """Return an exception's text on one line, or its type when it has none."""
    if isinstance(exc, OverflowError):  # rosbags read a declared length as a size
        return f'a declared length beyond 2**63 bytes: {one_line(exc)}'[:200]
    return one_line(exc)[:200] or type(exc).__name__


def _interface_connections(path: Path, conns: Sequence) -> dict[str, object]:
    """Return the interface's connections by topic; BagError if a needed one is missing."""
    needed = {t: _find(conns, t.split('/')[-1]) for t in
              (itf.TOPIC_SAMPLE, itf.TOPIC_REFERENCE, itf.TOPIC_VALVE_COMMAND)}
    missing = [t for t, c in needed.items() if c is None]
    if missing:
        have = ', '.join(sorted(c.topic for c in conns)) or 'none'
        raise BagError(f'{path}: missing topic(s) {", ".join(missing)} (has: {have})')
    for c in needed.values():
        if c.msgtype != itf.DYNAMIC_JOINT_STATE:
            raise BagError(f'{path}: topic {c.topic} is {c.msgtype}, expected '
                           f'{itf.DYNAMIC_JOINT_STATE}')
    for t in (itf.TOPIC_CONTROLLER_STATE, itf.TOPIC_TRUTH):
        c = _find(conns, t.split('/')[-1])
        if c is not None and c.msgtype == itf.DYNAMIC_JOINT_STATE:
            needed[t] = c
    return needed


def _messages(path: Path, reader: AnyReader, conns: Sequence) -> Iterator[tuple]:
    """Yield (connection, raw) of the given connections; BagError for a corrupt storage file."""
    try:
        for conn, _, raw in reader.messages(connections=conns):
            yield conn, raw
    except BagError:
        raise
    except _ROSBAGS_CORRUPT as exc:
        raise BagError(f'{path}: corrupt bag ({_reason(exc)})') from None


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def align(sample_ns: np.ndarray, ref_ns: np.ndarray,
          cmd_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Pair every sample with the reference and command stamped at its time (stamps in ns).

    Returns indices (samples, references, commands) of the kept samples in time order. A sample
    without a command (the last one of a recorded run, or a dropped message) takes the
    previous kept sample's command, as the plant holds it; a sample without a reference is
    dropped, as is one before any command. Of messages with equal stamps, the last counts.
    """
    order = np.argsort(sample_ns, kind='stable')
    ns = sample_ns[order]

    def lookup(stamps: np.ndarray) -> np.ndarray:
        if not stamps.size:
            return np.full(ns.size, -1)
        srt = np.argsort(stamps, kind='stable')
        pos = np.searchsorted(stamps[srt], ns, side='right') - 1
        hit = (pos >= 0) & (stamps[srt][np.maximum(pos, 0)] == ns)
        return np.where(hit, srt[np.maximum(pos, 0)], -1)

    ref = lookup(ref_ns)
    keep = ref >= 0
    order, ns, ref = order[keep], ns[keep], ref[keep]
    cmd = lookup(cmd_ns)
    last = np.maximum.accumulate(np.where(cmd >= 0, np.arange(cmd.size), -1))
    held = last >= 0
    cmd = cmd[np.maximum(last, 0)]
    return order[held], ref[held], cmd[held]


def _check_samples(path: Path, ns: np.ndarray, values: np.ndarray, bounds: Bounds) -> None:
    """
    Refuse a time base that is not strictly increasing, and values outside `bounds`.

    `ns` are the sample stamps in the order the bag stores them, `values` their (y, pa, pb, ps)
    rows. A duplicated or out-of-order stamp is named: the metrics' integrals need a time base.
    """
    step = np.diff(ns)
    bad = np.flatnonzero(step <= 0)
    if bad.size:
        k = int(bad[0])
        if step[k] == 0:
            raise BagError(f'{path}: sample stamp t = {ns[k] / 1e9:.9g} s appears twice; the '
                           f'stamps must be strictly increasing')
        raise BagError(f'{path}: sample stamp t = {ns[k + 1] / 1e9:.9g} s comes after '
                       f't = {ns[k] / 1e9:.9g} s: out of order; the stamps must be strictly '
                       f'increasing')
    bounds.check(path, ns, values[:, 0], values[:, 1:4])


def _enough(path: Path, kept: int) -> None:
    if kept < 2:
        raise BagError(f'{path}: {kept} sample(s) with a matching reference and valve command; '
                       f'a run needs at least 2')


def read_run(path: Path | str, bounds: Bounds | None = None) -> Run:
    """
    Read a bag of the interface (written by the runner or by `ros2 bag record`) into memory.

    Raises BagError naming the bag and what is wrong: missing, not a bag, unreadable, corrupt,
    without the sample, reference or valve_command topics, fewer than 2 usable samples, sample
    stamps not strictly increasing, or a sample outside `bounds` (default: those of the
    cylinder the bag names, see `bounds_of_bag`). For scores of long runs use `read_arrays`,
    which keeps no per-message objects.
    """
    path = Path(path)
    info = _metadata(path)
    bounds = bounds or _bounds_of(info)
    reader = _open(path, info)
    custom = info.get('custom_data')
    custom = custom.get('pneumatic_servo') if isinstance(custom, dict) else None
    try:
        conns = _interface_connections(path, reader.connections)
        by_conn = {id(c): t for t, c in conns.items()}
        got: dict[str, list] = {t: [] for t in conns}
        controller = ''
        for conn, raw in _messages(path, reader, list(conns.values())):
            topic = by_conn[id(conn)]
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except _ROSBAGS_CORRUPT as exc:
                raise BagError(f'{path}: corrupt message on {conn.topic} '
                               f'({_reason(exc)})') from None
            try:
                ns = _stamp_ns(msg)
                if topic == itf.TOPIC_SAMPLE:
                    got[topic].append((ns, itf.decode_sample(msg)))
                elif topic == itf.TOPIC_REFERENCE:
                    got[topic].append((ns, itf.decode_reference(msg)))
                elif topic == itf.TOPIC_VALVE_COMMAND:
                    got[topic].append((ns, itf.decode_command(msg)[1]))
                elif topic == itf.TOPIC_CONTROLLER_STATE:
                    _, controller, values = itf.decode_controller_state(msg)
                    got[topic].append((ns, values))
                else:
                    got[topic].append((ns, itf.decode_truth(msg)))
            except (KeyError, ValueError) as exc:
                raise BagError(f'{path}: a message does not follow the interface '
                               f'({_reason(exc)})') from None
    finally:
        reader.close()

    def stamps(topic: str) -> np.ndarray:
        return np.array([ns for ns, _ in got[topic]], dtype=np.int64)

    samples, refs, cmds = (got[t] for t in (itf.TOPIC_SAMPLE, itf.TOPIC_REFERENCE,
                                            itf.TOPIC_VALVE_COMMAND))
    _check_samples(path, stamps(itf.TOPIC_SAMPLE),
                   np.array([(s.y, s.pa, s.pb, s.ps) for _, s in samples]).reshape(-1, 4),
                   bounds)
    bounds.check(path, stamps(itf.TOPIC_REFERENCE), np.array([r.y for _, r in refs]),
                 np.zeros((len(refs), 0)), 'reference')
    i_s, i_r, i_c = align(stamps(itf.TOPIC_SAMPLE), stamps(itf.TOPIC_REFERENCE),
                          stamps(itf.TOPIC_VALVE_COMMAND))
    _enough(path, i_s.size)
    states = dict(got.get(itf.TOPIC_CONTROLLER_STATE, []))
    truths = dict(got.get(itf.TOPIC_TRUTH, []))
    run = Run(controller=controller, metadata=_custom_metadata(custom))
    for k_s, k_r, k_c in zip(i_s.tolist(), i_r.tolist(), i_c.tolist()):
        ns, sample = samples[k_s]
        run.samples.append(sample)
        run.references.append(refs[k_r][1])
        run.commands.append(cmds[k_c][1])
        if ns in states:
            run.internals.append(states[ns])
        if ns in truths:
            run.truths.append(truths[ns])
    return run


def _custom_metadata(text: object) -> dict[str, str]:
    """Return the `key=value ...` metadata BagRecorder wrote (values may hold spaces)."""
    if not isinstance(text, str):
        return {}
    pairs = (item.partition('=') for item in re.split(r' (?=[A-Za-z_]\w*=)', text.strip()))
    return {k: v for k, sep, v in pairs if sep and k}


class _CorruptMessage(Exception):
    """A message whose bytes the type store cannot deserialize; read_arrays names the bag."""


@dataclass(frozen=True)
class _Layout:
    """Where a fixed-layout message keeps its stamp and values, found from a probe message."""

    size: int
    template: np.ndarray  # the probe's bytes
    fixed: np.ndarray  # True where every message of the layout has the probe's byte
    offsets: tuple[int, ...]  # byte offset of each value (float64, little endian)


def _layout(msg, msgtype: str = itf.DYNAMIC_JOINT_STATE) -> _Layout:
    """
    Serialize a probe message with distinct marker values; locate its stamp and values.

    The stamp (header.stamp, or a Clock's clock) follows the 4-byte CDR header in both types.
    """
    count = 0
    for iv in getattr(msg, 'interface_values', ()):
        iv.values = 1.0 + 2.0 ** -20 * (count + 1 + np.arange(len(iv.values)))
        count += len(iv.values)
    markers = [float(x) for iv in getattr(msg, 'interface_values', ()) for x in iv.values]
    raw = bytes(TYPESTORE.serialize_cdr(msg, msgtype))
    offsets = tuple(raw.index(struct.pack('<d', v)) for v in markers)
    fixed = np.ones(len(raw), dtype=bool)
    fixed[4:12] = False  # sec (int32), nanosec (uint32)
    for off in offsets:
        fixed[off:off + 8] = False
    return _Layout(len(raw), np.frombuffer(raw, dtype=np.uint8), fixed, offsets)


_STAMP = struct.Struct('<iI')
_F64 = struct.Struct('<d')


class _Packer:
    """
    Serialize messages of one fixed layout by patching a probe's bytes: stamp and values.

    The same bytes as the type store's serializer (a test checks it), several times faster
    than building and serializing each message: what lets a bag keep the simulation's pace.
    """

    def __init__(self, probe, msgtype: str = itf.DYNAMIC_JOINT_STATE) -> None:
        layout = _layout(probe, msgtype)
        self._template = layout.template.tobytes()
        self._offsets = layout.offsets

    def pack(self, t: float, values: Sequence[Sequence[float]] = ()) -> bytearray:
        """Return the message stamped t with `values` (grouped as the encoder groups them)."""
        buf = bytearray(self._template)
        _STAMP.pack_into(buf, 4, *itf.stamp_parts(t))
        offsets = iter(self._offsets)
        for group in values:
            for v in group:
                _F64.pack_into(buf, next(offsets), v)
        return buf


class CdrEncoder:
    """
    The interface's 1 kHz messages as CDR bytes, each by patching its layout's probe (`_Packer`).

    What `rclpy`'s `Publisher.publish(bytes)` sends as it is and a bag stores: the same bytes
    as building each message and serializing it (a test checks it), a few times cheaper, which
    is what lets one process publish every topic of a 1 kHz loop. A controller's state has a
    layout per controller name and internal names (a swap brings new ones).
    """

    def __init__(self) -> None:
        m = MESSAGES
        self._clock = _Packer(itf.encode_clock(m, 0.0), itf.CLOCK)
        self._sample = _Packer(itf.encode_sample(m, Sample(0.0, 0.0, 0.0, 0.0, 0.0)))
        self._reference = _Packer(itf.encode_reference(m, Reference(0.0, 0.0)))
        self._command = _Packer(itf.encode_command(m, 0.0, (False,) * 4))
        self._truth = _Packer(itf.encode_truth(m, Truth(0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                                        (0.0,) * 4)))
        self._states: dict[tuple[str, tuple[str, ...]], _Packer] = {}

    def clock(self, t: float) -> bytes:
        """Return the /clock message at t."""
        return bytes(self._clock.pack(t))

    def sample(self, s: Sample) -> bytes:
        """Return the `sample` message of s."""
        return bytes(self._sample.pack(s.t, itf.sample_values(s)))

    def reference(self, t: float, r: Reference) -> bytes:
        """Return the `reference` message of r, stamped t (the sample it belongs to)."""
        return bytes(self._reference.pack(t, itf.reference_values(r)))

    def command(self, t: float, u: ValveCommand) -> bytes:
        """Return the `valve_command` message answering the sample taken at t."""
        return bytes(self._command.pack(t, itf.command_values(u)))

    def truth(self, tr: Truth) -> bytes:
        """Return the `truth` message of tr."""
        return bytes(self._truth.pack(tr.t, itf.truth_values(tr)))

    def controller_state(self, t: float, controller: str,
                         internals: Mapping[str, float]) -> bytes:
        """Return the `controller_state` message of `controller`'s internals at t."""
        key = (controller, tuple(internals))
        packer = self._states.get(key)
        if packer is None:
            probe = itf.encode_controller_state(MESSAGES, 0.0, controller,
                                                dict.fromkeys(key[1], 0.0))
            packer = self._states[key] = _Packer(probe)
        return bytes(packer.pack(t, (tuple(internals.values()),)))


class _Column:
    """
    One topic's (stamp, values) read in numpy chunks: flat memory and no per-message objects.

    A message of the interface's layout is decoded from its bytes at fixed offsets; any other
    (another writer's encoding) goes through the type store and the interface's decoder. The
    messages come out in the order they were taken (the bag's), whichever way each was decoded.
    """

    CHUNK = 16384

    def __init__(self, layout: _Layout, values: Sequence[int],
                 decode: Callable[[object], tuple[float, ...]]) -> None:
        self._layout, self._values, self._decode = layout, list(values), decode
        self._pending: list[bytes] = []
        self._taken = 0
        self._seq: list[np.ndarray] = []
        self._ns: list[np.ndarray] = []
        self._vals: list[np.ndarray] = []

    def add(self, raw: bytes | memoryview) -> None:
        """Take one serialized message."""
        self._pending.append(bytes(raw))
        if len(self._pending) >= self.CHUNK:
            self.add_many(self._pending)
            self._pending = []

    def add_many(self, raws: list[bytes]) -> None:
        """Take serialized messages at once (a storage's chunk)."""
        size, first = self._layout.size, self._taken
        self._taken += len(raws)
        good = [k for k, r in enumerate(raws) if len(r) == size]
        if len(good) != len(raws):
            for k, raw in enumerate(raws):
                if len(raw) != size:
                    self._slow(raw, first + k)
        if good:
            rows = np.frombuffer(b''.join(raws[k] for k in good), dtype=np.uint8)
            self._decode_rows(rows.reshape(-1, size), first + np.array(good))

    def _slow(self, raw: bytes, seq: int) -> None:
        try:
            msg = TYPESTORE.deserialize_cdr(raw, itf.DYNAMIC_JOINT_STATE)
        except _CORRUPT as exc:
            raise _CorruptMessage(_reason(exc)) from None
        self._seq.append(np.array([seq], dtype=np.int64))
        self._ns.append(np.array([_stamp_ns(msg)], dtype=np.int64))
        self._vals.append(np.array([self._decode(msg)], dtype=float))

    def _decode_rows(self, rows: np.ndarray, seq: np.ndarray) -> None:
        lay = self._layout
        ok = (rows[:, lay.fixed] == lay.template[lay.fixed]).all(axis=1)
        for raw, k in zip(rows[~ok], seq[~ok].tolist()):
            self._slow(raw.tobytes(), k)
        good = rows[ok]
        sec = np.ascontiguousarray(good[:, 4:8]).view('<i4').ravel().astype(np.int64)
        nanosec = np.ascontiguousarray(good[:, 8:12]).view('<u4').ravel().astype(np.int64)
        self._seq.append(seq[ok])
        self._ns.append(sec * 1_000_000_000 + nanosec)
        off = [lay.offsets[i] for i in self._values]
        self._vals.append(np.column_stack([
            np.ascontiguousarray(good[:, o:o + 8]).view('<f8').ravel() for o in off]))

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """Return (stamps in ns, values n x k) of every message taken, in the order taken."""
        if self._pending:
            self.add_many(self._pending)
            self._pending = []
        if not self._ns:
            return np.zeros(0, np.int64), np.zeros((0, len(self._values)))
        order = np.argsort(np.concatenate(self._seq), kind='stable')
        ns, vals = np.concatenate(self._ns)[order], np.concatenate(self._vals)[order]
        self._seq, self._ns, self._vals = [], [], []
        return ns, vals


def _columns() -> dict[str, _Column]:
    """Return fresh columns of the three topics a score needs: samples, references, commands."""
    zero = Sample(0.0, 0.0, 0.0, 0.0, 0.0)

    def sample(msg) -> tuple[float, ...]:
        s = itf.decode_sample(msg)
        return s.y, s.pa, s.pb, s.ps

    return {
        itf.TOPIC_SAMPLE: _Column(_layout(itf.encode_sample(MESSAGES, zero)), range(4),
                                  sample),
        itf.TOPIC_REFERENCE: _Column(_layout(itf.encode_reference(MESSAGES, Reference(0.0, 0.0))),
                                     [0], lambda msg: (itf.decode_reference(msg).y,)),
        itf.TOPIC_VALVE_COMMAND: _Column(
            _layout(itf.encode_command(MESSAGES, 0.0, (False,) * 4)), range(4),
            lambda msg: tuple(float(x) for x in itf.decode_command(msg)[1])),
    }


@dataclass(frozen=True)
class _Topic:
    """A topic as a sqlite3 bag's topics table lists it."""

    topic: str
    msgtype: str


def _sqlite_files(path: Path, info: dict) -> list[Path] | None:
    """Return the storage files of an uncompressed sqlite3 bag, None for any other bag."""
    if info.get('storage_identifier') != 'sqlite3' or info.get('compression_mode'):
        return None
    return _storage_files(path, info)


def _sqlite(path: Path, file: Path) -> sqlite3.Connection:
    try:
        return sqlite3.connect(f'file:{file}?mode=ro&immutable=1', uri=True)
    except sqlite3.Error as exc:
        raise BagError(f'{path}: corrupt bag ({file.name}: {_reason(exc)})') from None


def _sqlite_topics(path: Path, files: list[Path]) -> list[_Topic]:
    topics: dict[str, _Topic] = {}
    for file in files:
        db = _sqlite(path, file)
        try:
            for name, msgtype in db.execute('SELECT name, type FROM topics'):
                topics[name] = _Topic(name, msgtype)
        except sqlite3.Error as exc:
            raise BagError(f'{path}: corrupt bag ({file.name}: {_reason(exc)})') from None
        finally:
            db.close()
    return list(topics.values())


def _sqlite_read(path: Path, files: list[Path], columns: Mapping[str, _Column]) -> None:
    """
    Feed the named topics' messages to their columns, in chunks and in no particular order.

    One plain query per file, without the time order rosbags asks for: the table has no index
    on time, so SQLite would first sort every message, data included (and rosbags' open counts
    them all twice); `align` orders by stamp anyway.
    """
    for file in files:
        db = _sqlite(path, file)
        try:
            ids = {i: name for i, name in db.execute('SELECT id, name FROM topics')
                   if name in columns}
            marks = ','.join('?' * len(ids))
            cursor = db.execute(
                f'SELECT topic_id, data FROM messages WHERE topic_id IN ({marks})', tuple(ids))
            while rows := cursor.fetchmany(_Column.CHUNK):
                for topic_id, name in ids.items():
                    columns[name].add_many([raw for tid, raw in rows if tid == topic_id])
        except sqlite3.Error as exc:
            raise BagError(f'{path}: corrupt bag ({file.name}: {_reason(exc)})') from None
        finally:
            db.close()


_MCAP_MAGIC = b'\x89MCAP0\r\n'
_RECORD = struct.Struct('<BQ')  # MCAP record: opcode, body length
_CHUNK_HEAD = struct.Struct('<QQQII')  # start, end, uncompressed size, crc, compression length
_OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_DATA_END = 0x04, 0x05, 0x06, 0x0F


class _McapUnsupported(Exception):
    """An MCAP file this reader does not handle: rosbags reads it instead."""


class _McapCorrupt(Exception):
    """An MCAP file whose declared lengths overrun it: refused, named, not left to rosbags."""


def _mcap_records(data: bytes | memoryview, channels: dict[int, str],
                  columns: Mapping[str, _Column]) -> None:
    """Feed the messages of a chunk's records to their topics' columns; learn channels."""
    pos, end = 0, len(data)
    unpack, u16 = _RECORD.unpack_from, struct.Struct('<H').unpack_from
    while pos < end:
        op, length = unpack(data, pos)
        body = pos + 9
        if length > end - body:
            raise _McapCorrupt(f'a record in a chunk declares {length} bytes, beyond the '
                               f"chunk's end")
        if op == _OP_MESSAGE:
            topic = channels.get(u16(data, body)[0])
            if topic is not None:
                columns[topic].add(bytes(data[body + 22:body + length]))
        elif op == _OP_CHANNEL:
            (channel,) = u16(data, body)
            (size,) = struct.unpack_from('<I', data, body + 4)
            topic = bytes(data[body + 8:body + 8 + size]).decode()
            if topic in columns:
                channels[channel] = topic
        pos = body + length
    if pos != end:
        raise _McapUnsupported('records overrun their chunk')


def _mcap_read(file: Path, columns: Mapping[str, _Column]) -> None:
    """
    Feed an MCAP file's messages of the given topics to their columns, a chunk at a time.

    rosbags' reader builds a record object per message and sorts each chunk by time; this one
    only slices the bytes of the wanted channels of uncompressed chunks (as rosbags writes them).
    Anything else raises _McapUnsupported.
    """
    channels: dict[int, str] = {}
    with open(file, 'rb') as f:
        file_size = os.fstat(f.fileno()).st_size
        if f.read(8) != _MCAP_MAGIC:
            raise _McapUnsupported('no MCAP magic')
        while head := f.read(9):
            if len(head) < 9:
                raise _McapUnsupported('truncated record')
            op, length = _RECORD.unpack(head)
            if op == _OP_DATA_END:
                return
            if length > file_size - f.tell():
                raise _McapCorrupt(f'{file.name}: the record at byte {f.tell() - 9} declares '
                                   f'{length} bytes, beyond the end of the file '
                                   f'({file_size} bytes)')
            if op not in (_OP_CHUNK, _OP_CHANNEL, _OP_MESSAGE):
                f.seek(length, os.SEEK_CUR)
                continue
            body = f.read(length)
            if len(body) < length:
                raise _McapUnsupported('truncated record')
            if op != _OP_CHUNK:
                _mcap_records(head + body, channels, columns)
                continue
            _, _, size, _, name_length = _CHUNK_HEAD.unpack_from(body, 0)
            if name_length:  # compressed chunks (ros2 bag record's presets): rosbags reads them
                raise _McapUnsupported('compressed chunk')
            records = memoryview(body)[32 + 8:]
            if len(records) != size:
                raise _McapUnsupported('chunk size mismatch')
            _mcap_records(records, channels, columns)
    raise _McapUnsupported('no data end record')


def _mcap_files(path: Path, info: dict) -> list[Path] | None:
    """Return the storage files of an mcap bag, None for any other bag."""
    if info.get('storage_identifier') != 'mcap' or info.get('compression_mode'):
        return None
    return _storage_files(path, info)


def _read_mcap_fast(path: Path, info: dict, columns: Mapping[str, _Column]) -> bool:
    """Read an mcap bag with `_mcap_read`; False (columns spoilt) if rosbags must read it."""
    files = _mcap_files(path, info)
    if files is None:
        return False
    try:
        for file in files:
            _mcap_read(file, columns)
    except _McapCorrupt as exc:
        raise BagError(f'{path}: corrupt bag ({exc})') from None
    except (_McapUnsupported, OSError, struct.error, UnicodeError, ValueError, _CorruptMessage):
        return False
    return True


def read_arrays(path: Path | str, bounds: Bounds | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """
    Return (t, y, y_ref, valve commands n x 4) of a bag, aligned as `read_run` aligns them.

    Streams: no per-message objects are kept, so a 1 000 s run reads in seconds. Raises
    BagError as `read_run` does, and RunError for non-finite positions.
    """
    path = Path(path)
    info = _metadata(path)
    bounds = bounds or _bounds_of(info)
    files = _sqlite_files(path, info)
    reader = None if files is not None else _open(path)
    try:
        conns = _interface_connections(
            path, _sqlite_topics(path, files) if files is not None else reader.connections)
        columns = _columns()
        by_topic = {conns[t].topic: col for t, col in columns.items()}
        try:
            if files is not None:
                _sqlite_read(path, files, by_topic)
            elif not _read_mcap_fast(path, info, by_topic):
                columns = _columns()
                by_topic = {conns[t].topic: col for t, col in columns.items()}
                for conn, raw in _messages(path, reader, [conns[t] for t in columns]):
                    by_topic[conn.topic].add(raw)
            (s_ns, s_v), (r_ns, r_v), (c_ns, c_v) = (columns[t].arrays() for t in columns)
        except _CorruptMessage as exc:
            raise BagError(f'{path}: corrupt message ({exc})') from None
        except BagError:
            raise
        except (KeyError, ValueError) as exc:
            raise BagError(f'{path}: a message does not follow the interface '
                           f'({_reason(exc)})') from None
    finally:
        if reader is not None:
            reader.close()
    _check_samples(path, s_ns, s_v, bounds)
    bounds.check(path, r_ns, r_v[:, 0], np.zeros((r_ns.size, 0)), 'reference')
    i_s, i_r, i_c = align(s_ns, r_ns, c_ns)
    _enough(path, i_s.size)
    t = s_ns[i_s] / 1e9
    y, y_ref = s_v[i_s, 0], r_v[i_r, 0]
    check_finite(y, y_ref)
    return t, y, y_ref, c_v[i_c] >= 0.5
