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

Format: rosbag2 metadata version 8 with the sqlite3 storage. rosbags 0.11 writes versions 8 and
9 only; version 8 is the oldest, and Humble's metadata reader (which has no upper version check
and reads the fields up to version 5) and Jazzy's both accept it; sqlite3 is the default storage
on both distributions, where mcap needs an extra plugin on Humble. Message definitions are
stored in the bag (version 8 does), so PlotJuggler and AnyReader need no installed types.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_types_from_msg, get_typestore, Stores

from pneumatic_servo.record import Run
from pneumatic_servo.signals import Reference, Sample, Truth, ValveCommand
from pneumatic_servo.wire import interface as itf

BAG_VERSION = 8
STORAGE = StoragePlugin.SQLITE3

#: control_msgs is not in rosbags' built-in stores: its two definitions, as in control_msgs.
_CONTROL_MSGS = {
    'control_msgs/msg/InterfaceValue': 'string[] interface_names\nfloat64[] values\n',
    'control_msgs/msg/DynamicJointState': (
        'std_msgs/Header header\nstring[] joint_names\n'
        'control_msgs/InterfaceValue[] interface_values\n'),
}


class BagError(ValueError):
    """A bag that cannot be read or written as a pneumatic_servo run; the message says why."""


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


def write_run(path: Path | str, run: Run) -> Path:
    """
    Write a run as a bag at `path` (a new directory); refuses an existing path.

    The sample k, its reference, the controller's state and the command answering it are all
    stamped and logged at the sample time t_k.
    """
    path = Path(path)
    if path.exists():
        raise BagError(f'{path}: output path exists; choose a new one (nothing was written)')
    if not path.parent.is_dir():
        raise BagError(f'{path.parent}: directory does not exist (nothing was written)')
    m = MESSAGES
    ser = TYPESTORE.serialize_cdr
    with Writer(path, version=BAG_VERSION, storage_plugin=STORAGE) as writer:
        def conn(name: str, msgtype: str, qos: itf.QosSpec):
            return writer.add_connection(bag_topic(name), msgtype, typestore=TYPESTORE,
                                         offered_qos_profiles=[_qos(qos)])
        c_sample = conn(itf.TOPIC_SAMPLE, itf.DYNAMIC_JOINT_STATE, itf.QOS_DATA)
        c_cmd = conn(itf.TOPIC_VALVE_COMMAND, itf.DYNAMIC_JOINT_STATE, itf.QOS_DATA)
        c_ref = conn(itf.TOPIC_REFERENCE, itf.DYNAMIC_JOINT_STATE, itf.QOS_DATA)
        c_state = conn(itf.TOPIC_CONTROLLER_STATE, itf.DYNAMIC_JOINT_STATE, itf.QOS_DATA)
        c_truth = (conn(itf.TOPIC_TRUTH, itf.DYNAMIC_JOINT_STATE, itf.QOS_DATA)
                   if run.truths else None)
        c_clock = conn(itf.TOPIC_CLOCK, itf.CLOCK, itf.QOS_CLOCK)
        djs = itf.DYNAMIC_JOINT_STATE
        for k, s in enumerate(run.samples):
            ns = itf.to_nanoseconds(s.t)
            writer.write(c_clock, ns, ser(itf.encode_clock(m, s.t), itf.CLOCK))
            writer.write(c_sample, ns, ser(itf.encode_sample(m, s), djs))
            if k < len(run.references):
                writer.write(c_ref, ns, ser(itf.encode_reference(m, run.references[k]), djs))
            if k < len(run.internals):
                msg = itf.encode_controller_state(m, s.t, run.controller, run.internals[k])
                writer.write(c_state, ns, ser(msg, djs))
            if k < len(run.commands):
                writer.write(c_cmd, ns, ser(itf.encode_command(m, s.t, run.commands[k]), djs))
            if c_truth is not None and k < len(run.truths):
                writer.write(c_truth, ns, ser(itf.encode_truth(m, run.truths[k]), djs))
        if run.metrics is not None and run.samples:
            c_metrics = conn(itf.TOPIC_METRICS, itf.DIAGNOSTIC_ARRAY, itf.QOS_LATCHED)
            t_end = run.samples[-1].t
            msg = itf.encode_metrics(m, t_end, itf.final_report(run.metrics),
                                     message=f'final ({len(run.samples)} samples)')
            writer.write(c_metrics, itf.to_nanoseconds(t_end), ser(msg, itf.DIAGNOSTIC_ARRAY))
        if run.metadata:
            writer.set_custom_data('pneumatic_servo', ' '.join(
                f'{k}={v}' for k, v in sorted(run.metadata.items())))
    return path


def _find(connections: Sequence, suffix: str):
    matches = [c for c in connections if c.topic.endswith('/' + suffix) or c.topic == suffix]
    return matches[0] if matches else None


def read_run(path: Path | str) -> Run:
    """
    Read a bag of the interface (written by the runner or by `ros2 bag record`).

    Raises BagError naming the bag and what is wrong: missing, unreadable, or without the
    sample, reference or valve_command topics.
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such bag')
    try:
        reader = AnyReader([path], default_typestore=TYPESTORE)
        reader.open()
    except Exception as exc:  # noqa: BLE001 - rosbags raises several types for a corrupt bag
        raise BagError(f'{path}: not a readable ROS 2 bag ({exc})') from None
    try:
        return _read_open(path, reader)
    finally:
        reader.close()


def _read_open(path: Path, reader: AnyReader) -> Run:
    conns = reader.connections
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
    c_state = _find(conns, itf.TOPIC_CONTROLLER_STATE.split('/')[-1])
    c_truth = _find(conns, itf.TOPIC_TRUTH.split('/')[-1])
    wanted = [c for c in (*needed.values(), c_state, c_truth) if c is not None]
    samples: list[Sample] = []
    refs: dict[float, Reference] = {}
    cmds: dict[float, ValveCommand] = {}
    states: dict[float, dict[str, float]] = {}
    truths: dict[float, Truth] = {}
    controller = ''
    try:
        for conn, _, raw in reader.messages(connections=wanted):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn is needed[itf.TOPIC_SAMPLE]:
                samples.append(itf.decode_sample(msg))
            elif conn is needed[itf.TOPIC_REFERENCE]:
                r = itf.decode_reference(msg)
                refs[r.t] = r
            elif conn is needed[itf.TOPIC_VALVE_COMMAND]:
                t, u = itf.decode_command(msg)
                cmds[t] = u
            elif conn is c_state:
                t, controller, values = itf.decode_controller_state(msg)
                states[t] = values
            else:
                tr = itf.decode_truth(msg)
                truths[tr.t] = tr
    except (KeyError, ValueError) as exc:
        raise BagError(f'{path}: a message does not follow the interface ({exc})') from None
    except Exception as exc:  # noqa: BLE001 - a truncated or corrupt storage file
        raise BagError(f'{path}: corrupt bag ({exc})') from None
    samples.sort(key=lambda s: s.t)
    return _align(path, samples, refs, cmds, states, truths, controller)


def _align(path: Path, samples: list[Sample], refs: dict, cmds: dict, states: dict,
           truths: dict, controller: str) -> Run:
    """
    Pair every sample with the reference and command stamped at its time.

    A sample without a command (the last one of a recorded run, or a dropped message) takes
    the previous command, as the plant holds it; a sample without a reference is dropped.
    """
    run = Run(controller=controller)
    last: ValveCommand | None = None
    for s in samples:
        r = refs.get(s.t)
        if r is None:
            continue
        u = cmds.get(s.t, last)
        if u is None:
            continue
        last = u
        run.samples.append(s)
        run.references.append(r)
        run.commands.append(u)
        if s.t in states:
            run.internals.append(states[s.t])
        if s.t in truths:
            run.truths.append(truths[s.t])
    if not run.samples:
        raise BagError(f'{path}: no sample has a matching reference and valve command')
    return run
