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
The one contract between the core, the bags and the ROS 2 node graph.

Topic names, message types, QoS and the mapping of `pneumatic_servo.signals` to standard
messages live here and nowhere else. Message classes are passed in (`MessageSet`) so that the
same code builds rosbags messages (headless runner, bag I/O) and rclpy messages (nodes) without
this module importing either. Every value is SI: m, m/s, m/s^2, Pa absolute, s.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

from pneumatic_servo.signals import Reference, Sample, Truth, ValveCommand

#: Namespace prefix of every data topic; relative, so a launch namespace can move the whole graph.
PREFIX = 'pneumatic_servo'

TOPIC_SAMPLE = f'{PREFIX}/sample'
TOPIC_VALVE_COMMAND = f'{PREFIX}/valve_command'
TOPIC_REFERENCE = f'{PREFIX}/reference'
TOPIC_CONTROLLER_STATE = f'{PREFIX}/controller_state'
TOPIC_TRUTH = f'{PREFIX}/truth'
TOPIC_METRICS = f'{PREFIX}/metrics'
TOPIC_TRAJECTORY = f'{PREFIX}/trajectory'
TOPIC_DIAGNOSTICS = '/diagnostics'
TOPIC_CLOCK = '/clock'

DYNAMIC_JOINT_STATE = 'control_msgs/msg/DynamicJointState'
DIAGNOSTIC_ARRAY = 'diagnostic_msgs/msg/DiagnosticArray'
CLOCK = 'rosgraph_msgs/msg/Clock'

#: Joint and interface names inside the DynamicJointState messages: the field layout.
SAMPLE_LAYOUT: tuple[tuple[str, tuple[str, ...]], ...] = (
    ('piston', ('position',)),
    ('chamber_a', ('pressure',)),
    ('chamber_b', ('pressure',)),
    ('supply', ('pressure',)),
)
VALVES = ('v1', 'v2', 'v3', 'v4')
COMMAND_LAYOUT = tuple((v, ('command',)) for v in VALVES)
REFERENCE_LAYOUT = (('piston', ('position', 'velocity', 'acceleration')),)
TRUTH_LAYOUT: tuple[tuple[str, tuple[str, ...]], ...] = (
    ('piston', ('position', 'velocity', 'acceleration')),
    ('chamber_a', ('pressure',)),
    ('chamber_b', ('pressure',)),
) + tuple((v, ('state',)) for v in VALVES)


@dataclass(frozen=True)
class QosSpec:
    """A QoS profile as plain data; the nodes turn it into `rclpy.qos.QoSProfile`."""

    depth: int
    reliable: bool
    transient_local: bool = False


#: Data at the 1 kHz sample rate: reliable so that lockstep and bag recording see every sample;
#: depth 100 buffers 0.1 s of a slow subscriber before the oldest is dropped.
#: Published streams: every sample reaches the recorder and the monitors (1 s of history
#: for a reader that falls behind).
QOS_DATA = QosSpec(depth=1000, reliable=True)
#: The distributed form's control path (a controller's samples, a hardware's commands): the
#: subscriber keeps only the newest, so a late one never answers an old sample.
QOS_LATEST = QosSpec(depth=1, reliable=True)
#: /clock: best effort, depth 1, as rclpy's TimeSource subscribes; lockstep never relies on it.
QOS_CLOCK = QosSpec(depth=1, reliable=False)
#: Metrics and diagnostics: reliable, latched so that a late subscriber gets the last report.
QOS_LATCHED = QosSpec(depth=10, reliable=True, transient_local=True)


@dataclass(frozen=True)
class TopicSpec:
    """A topic of the interface: name, type, nominal rate and QoS."""

    name: str
    msgtype: str
    rate: str
    qos: QosSpec
    fields: str


TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec(TOPIC_SAMPLE, DYNAMIC_JOINT_STATE, '1 kHz', QOS_DATA,
              'piston/position [m]; chamber_a, chamber_b, supply/pressure [Pa abs]'),
    TopicSpec(TOPIC_VALVE_COMMAND, DYNAMIC_JOINT_STATE, '1 kHz', QOS_DATA,
              'v1..v4/command [0 or 1]; stamp = the sample it answers'),
    TopicSpec(TOPIC_REFERENCE, DYNAMIC_JOINT_STATE, '1 kHz', QOS_DATA,
              'piston/position [m], velocity [m/s], acceleration [m/s^2]'),
    TopicSpec(TOPIC_CONTROLLER_STATE, DYNAMIC_JOINT_STATE, '1 kHz', QOS_DATA,
              '<controller>/<internal signal> (s, mode, ... ; SI)'),
    TopicSpec(TOPIC_TRUTH, DYNAMIC_JOINT_STATE, '1 kHz (simulation only)', QOS_DATA,
              'piston/position [m], velocity [m/s], acceleration [m/s^2]; '
              'chamber_a, chamber_b/pressure [Pa abs]; v1..v4/state [0..1]'),
    TopicSpec(TOPIC_TRAJECTORY, DIAGNOSTIC_ARRAY, 'on each (re)start and end', QOS_LATCHED,
              'state (waiting, running, ended); key/value: trajectory, params (YAML), '
              'generation, start_ns, duration_s, step_<i>_t_s, step_<i>_y_m'),
    TopicSpec(TOPIC_METRICS, DIAGNOSTIC_ARRAY, 'on each step, and at the end', QOS_LATCHED,
              'key/value: rmse_m, sps_hz, step_<i>_sse_m, step_<i>_ts_s, step_<i>_os_m'),
    TopicSpec(TOPIC_CLOCK, CLOCK, '1 kHz (lockstep only)', QOS_CLOCK, 'clock [s]'),
)


def stamp_parts(t: float) -> tuple[int, int]:
    """Split a time in s into (sec, nanosec), rounding to the nearest nanosecond."""
    ns = int(round(t * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000


def stamp_seconds(stamp: Any) -> float:
    """
    Return a builtin_interfaces/Time (any implementation) as seconds.

    The division of the integer nanoseconds is correctly rounded, so a time that `canonical_time`
    produced comes back bit for bit.
    """
    return (stamp.sec * 1_000_000_000 + stamp.nanosec) / 1e9


def canonical_time(t: float) -> float:
    """Round a time in s to the nanosecond grid of message stamps (the time of sample k)."""
    return round(t * 1e9) / 1e9


def to_nanoseconds(t: float) -> int:
    """Return a time in s as integer nanoseconds (the bag's log time)."""
    return int(round(t * 1e9))


@dataclass(frozen=True)
class MessageSet:
    """The message classes of one implementation (rosbags typestore or rclpy)."""

    Time: Callable[..., Any]
    Header: Callable[..., Any]
    DynamicJointState: Callable[..., Any]
    InterfaceValue: Callable[..., Any]
    DiagnosticArray: Callable[..., Any]
    DiagnosticStatus: Callable[..., Any]
    KeyValue: Callable[..., Any]
    Clock: Callable[..., Any]
    float_array: Callable[[Sequence[float]], Any]
    #: A `byte` field's value (DiagnosticStatus.level): rclpy wants bytes, rosbags an int.
    byte: Callable[[int], Any]


def _header(m: MessageSet, t: float) -> Any:
    sec, nanosec = stamp_parts(t)
    return m.Header(stamp=m.Time(sec=sec, nanosec=nanosec), frame_id='')


def _djs(m: MessageSet, t: float, layout: Sequence[tuple[str, Sequence[str]]],
         values: Sequence[Sequence[float]]) -> Any:
    return m.DynamicJointState(
        header=_header(m, t),
        joint_names=[name for name, _ in layout],
        interface_values=[
            m.InterfaceValue(interface_names=list(ifaces), values=m.float_array(vals))
            for (_, ifaces), vals in zip(layout, values, strict=True)
        ],
    )


def read_djs(msg: Any) -> dict[str, dict[str, float]]:
    """Return a DynamicJointState as {joint: {interface: value}}."""
    return {
        joint: dict(zip(iv.interface_names, (float(x) for x in iv.values), strict=True))
        for joint, iv in zip(msg.joint_names, msg.interface_values, strict=True)
    }


def sample_values(s: Sample) -> tuple[tuple[float, ...], ...]:
    """Return the `sample` message's values in SAMPLE_LAYOUT's order."""
    return (s.y,), (s.pa,), (s.pb,), (s.ps,)


def encode_sample(m: MessageSet, s: Sample) -> Any:
    """Build the `sample` message."""
    return _djs(m, s.t, SAMPLE_LAYOUT, sample_values(s))


def decode_sample(msg: Any) -> Sample:
    """Read a `sample` message; raises KeyError naming a missing joint or interface."""
    d = read_djs(msg)
    return Sample(t=stamp_seconds(msg.header.stamp), y=d['piston']['position'],
                  pa=d['chamber_a']['pressure'], pb=d['chamber_b']['pressure'],
                  ps=d['supply']['pressure'])


def command_values(u: ValveCommand) -> tuple[tuple[float, ...], ...]:
    """Return the `valve_command` message's values in COMMAND_LAYOUT's order (1.0 = open)."""
    return tuple((1.0 if x else 0.0,) for x in u)


def encode_command(m: MessageSet, t: float, u: ValveCommand) -> Any:
    """Build the `valve_command` message answering the sample taken at t."""
    return _djs(m, t, COMMAND_LAYOUT, command_values(u))


def decode_command(msg: Any) -> tuple[float, ValveCommand]:
    """Read a `valve_command` message as (stamp in s, four booleans)."""
    d = read_djs(msg)
    u = tuple(d[v]['command'] >= 0.5 for v in VALVES)
    return stamp_seconds(msg.header.stamp), u  # type: ignore[return-value]


def reference_values(r: Reference) -> tuple[tuple[float, ...], ...]:
    """Return the `reference` message's values in REFERENCE_LAYOUT's order."""
    return ((r.y, r.v, r.a),)


def encode_reference(m: MessageSet, r: Reference) -> Any:
    """Build the `reference` message."""
    return _djs(m, r.t, REFERENCE_LAYOUT, reference_values(r))


def decode_reference(msg: Any) -> Reference:
    """Read a `reference` message."""
    p = read_djs(msg)['piston']
    return Reference(t=stamp_seconds(msg.header.stamp), y=p['position'],
                     v=p['velocity'], a=p['acceleration'])


def encode_controller_state(m: MessageSet, t: float, controller: str,
                            internals: Mapping[str, float]) -> Any:
    """Build the `controller_state` message: one joint named after the controller."""
    return _djs(m, t, ((controller, tuple(internals)),), (tuple(internals.values()),))


def decode_controller_state(msg: Any) -> tuple[float, str, dict[str, float]]:
    """Read a `controller_state` message as (stamp, controller name, internals)."""
    d = read_djs(msg)
    (name, internals), = d.items()
    return stamp_seconds(msg.header.stamp), name, internals


def truth_values(tr: Truth) -> tuple[tuple[float, ...], ...]:
    """Return the `truth` message's values in TRUTH_LAYOUT's order."""
    return ((tr.y, tr.v, tr.a), (tr.pa,), (tr.pb,)) + tuple((x,) for x in tr.valve_state)


def encode_truth(m: MessageSet, tr: Truth) -> Any:
    """Build the `truth` message (simulation only)."""
    return _djs(m, tr.t, TRUTH_LAYOUT, truth_values(tr))


def decode_truth(msg: Any) -> Truth:
    """Read a `truth` message."""
    d = read_djs(msg)
    p = d['piston']
    return Truth(t=stamp_seconds(msg.header.stamp), y=p['position'], v=p['velocity'],
                 a=p['acceleration'], pa=d['chamber_a']['pressure'],
                 pb=d['chamber_b']['pressure'],
                 valve_state=tuple(d[v]['state'] for v in VALVES))  # type: ignore[arg-type]


def encode_clock(m: MessageSet, t: float) -> Any:
    """Build a /clock message."""
    sec, nanosec = stamp_parts(t)
    return m.Clock(clock=m.Time(sec=sec, nanosec=nanosec))


def step_report(index: int, step: Any) -> dict[str, float | None]:
    """Return the `metrics` key/values of step `index` (a StepMetrics: SI, None = N/A)."""
    return {f'step_{index}_sse_m': step.sse, f'step_{index}_ts_s': step.ts,
            f'step_{index}_os_m': step.os}


def final_report(result: Any) -> dict[str, float | None]:
    """Return the `metrics` key/values of a finished run (a RunMetrics: SI, None = N/A)."""
    values = {'rmse_m': result.rmse, 'sps_hz': result.sps, 'sse_m': result.sse,
              'ts_s': result.ts, 'os_m': result.os}
    for i, step in enumerate(result.steps):
        values.update(step_report(i, step))
    return values


def encode_metrics(m: MessageSet, t: float, values: Mapping[str, float | None],
                   *, level_ok: bool = True, message: str = '') -> Any:
    """Build a `metrics` DiagnosticArray; None (N/A) values are written as 'nan'."""
    status = m.DiagnosticStatus(
        level=m.byte(0 if level_ok else 1), name=f'{PREFIX}/metrics', message=message,
        hardware_id='',
        values=[m.KeyValue(key=k, value='nan' if v is None else repr(float(v)))
                for k, v in values.items()])
    return m.DiagnosticArray(header=_header(m, t), status=[status])


# -- hardware diagnostics (DAQ helper; a separate block on purpose) ----------------------------

def diagnostic_value(value: Any) -> str:
    """Return a status value as its DiagnosticStatus text: floats exactly, bools in lower case."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    return str(value)


def encode_diagnostics(m: MessageSet, t: float, statuses: Sequence[Mapping[str, Any]]) -> Any:
    """
    Build a /diagnostics DiagnosticArray from plain status fields.

    Each status is {'level': 0 OK | 1 WARN | 2 ERROR, 'name', 'message', 'hardware_id',
    'values': [(key, value as str), ...]}, as `hardware.loop.hardware_status_to_fields` returns.
    """
    return m.DiagnosticArray(header=_header(m, t), status=[
        m.DiagnosticStatus(level=m.byte(int(s['level'])), name=s['name'], message=s['message'],
                           hardware_id=s['hardware_id'],
                           values=[m.KeyValue(key=k, value=v) for k, v in s['values']])
        for s in statuses])


#: Name of the DiagnosticStatus of the trajectory topic.
TRAJECTORY_STATUS = f'{PREFIX}/trajectory'


def encode_trajectory(m: MessageSet, t: float, status: Any) -> Any:
    """Build the `trajectory` message of a `loop.reference.Status` (message = its state)."""
    values = {'trajectory': status.trajectory, 'params': status.params,
              'generation': str(status.generation), 'start_ns': str(status.start_ns),
              'start_s': repr(status.start_ns * 1e-9), 'duration_s': repr(status.duration),
              'n_steps': str(len(status.steps))}
    for i, (ts, y) in enumerate(status.steps):
        values[f'step_{i}_t_s'] = repr(ts)
        values[f'step_{i}_y_m'] = repr(y)
    st = m.DiagnosticStatus(level=m.byte(0), name=TRAJECTORY_STATUS, message=status.state.value,
                            hardware_id='',
                            values=[m.KeyValue(key=k, value=v) for k, v in values.items()])
    return m.DiagnosticArray(header=_header(m, t), status=[st])


def decode_trajectory(msg: Any) -> dict[str, Any] | None:
    """
    Read a `trajectory` message as plain fields, or None if it holds no trajectory status.

    Returns {'state', 'trajectory', 'params', 'generation', 'start_ns', 'duration', 'steps'};
    `loop.reference.Status(**fields)` with State(fields['state']) rebuilds the status.
    """
    for st in msg.status:
        if st.name != TRAJECTORY_STATUS:
            continue
        v: Mapping[str, str] = {kv.key: kv.value for kv in st.values}
        n = int(v['n_steps'])
        steps = tuple((float(v[f'step_{i}_t_s']), float(v[f'step_{i}_y_m'])) for i in range(n))
        return {'state': st.message, 'trajectory': v['trajectory'], 'params': v['params'],
                'generation': int(v['generation']), 'start_ns': int(v['start_ns']),
                'duration': float(v['duration_s']), 'steps': steps}
    return None


class Templates:
    """
    One message per 1 kHz topic, refilled in place for each period (the recording thread).

    Building a DynamicJointState through rclpy's checked constructors costs tens of
    microseconds a message; a publisher serialises the message before `publish` returns, so
    one message per topic can be reused. The fields are those of the encode_* functions.
    """

    def __init__(self, m: MessageSet):
        self._m = m
        self.sample = _Template(m, SAMPLE_LAYOUT)
        self.command = _Template(m, COMMAND_LAYOUT)
        self.reference = _Template(m, REFERENCE_LAYOUT)
        self.truth = _Template(m, TRUTH_LAYOUT)
        self._state: tuple[tuple[str, tuple[str, ...]], _Template] | None = None

    def encode_sample(self, s: Sample) -> Any:
        """Return the `sample` message of s."""
        return self.sample.fill(s.t, ((s.y,), (s.pa,), (s.pb,), (s.ps,)))

    def encode_command(self, t: float, u: ValveCommand) -> Any:
        """Return the `valve_command` message answering the sample taken at t."""
        return self.command.fill(t, tuple((1.0 if x else 0.0,) for x in u))

    def encode_reference(self, r: Reference) -> Any:
        """Return the `reference` message of r."""
        return self.reference.fill(r.t, ((r.y, r.v, r.a),))

    def encode_truth(self, tr: Truth) -> Any:
        """Return the `truth` message of tr."""
        return self.truth.fill(tr.t, ((tr.y, tr.v, tr.a), (tr.pa,), (tr.pb,))
                               + tuple((x,) for x in tr.valve_state))

    def encode_controller_state(self, t: float, controller: str,
                                internals: Mapping[str, float]) -> Any:
        """Return the `controller_state` message (rebuilt when the controller changes)."""
        layout = ((controller, tuple(internals)),)
        if self._state is None or self._state[0] != layout[0]:
            self._state = (layout[0], _Template(self._m, layout))
        return self._state[1].fill(t, (tuple(internals.values()),))


class _Template:
    """A DynamicJointState of one layout whose stamp and values are overwritten in place."""

    def __init__(self, m: MessageSet, layout: Sequence[tuple[str, Sequence[str]]]):
        self.msg = _djs(m, 0.0, layout, [[0.0] * len(ifaces) for _, ifaces in layout])
        self._stamp = self.msg.header.stamp
        self._values = [iv.values for iv in self.msg.interface_values]

    def fill(self, t: float, values: Sequence[Sequence[float]]) -> Any:
        sec, nanosec = stamp_parts(t)
        self._stamp.sec = sec
        self._stamp.nanosec = nanosec
        for array, vals in zip(self._values, values, strict=True):
            for i, v in enumerate(vals):
                array[i] = v
        return self.msg
