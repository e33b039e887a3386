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
The hosted rig graph (rig_sim): the loop in its own process, every sample answered, no trip.

What this checks is function (the loop runs in a process without rclpy, every period calls the
controller, a swap is acknowledged once it landed at a sample boundary, every period comes back
through the ring and is published by the publishing process, either process's death ends the
run), not timing: the rig's timing guards (the 20 ms command watchdog, the card's 50 ms
watchdog, the overrun count) are widened here so that a loaded CI machine's scheduling stall
does not decide the test. How the loop keeps its period is a wall-time figure that
benchmarks/realtime.py measures; the guards themselves are tested without ROS with injected
clocks (test/test_hardware_*.py), the real-time process's IPC in test/test_rt_process.py.
"""

import os
from pathlib import Path
import signal
import time

import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402

from pneumatic_servo.nodes.messages import MESSAGES  # noqa: E402
from pneumatic_servo.wire import interface as itf  # noqa: E402

import ros_harness  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.usefixtures('ros_context')]

#: A reader history longer than the run (samples)
HOLD_ALL = QoSProfile(depth=20000, reliability=ReliabilityPolicy.RELIABLE)


@pytest.fixture(scope='module')
def ros_context(tmp_path_factory):
    """Initialise rclpy with the daq node's rig set to rig_sim with wide timing guards."""
    rig = ros_harness.wide_guards_rig(tmp_path_factory.mktemp('rig'))
    rclpy.init(args=['--ros-args', '-p', f'daq:rig:={rig}'])
    yield
    rclpy.try_shutdown()


class RawRecorder(Node):
    """
    Keeps the serialised messages of the 1 kHz topics, decoded at the end.

    Its history holds the whole run: this test's executor takes one message a spin, slower
    than four topics at 1 kHz arrive, so it catches up after the run (the hosted graph has no
    1 kHz subscription; a bag recorder is another process).
    """

    TOPICS = (itf.TOPIC_SAMPLE, itf.TOPIC_VALVE_COMMAND, itf.TOPIC_REFERENCE,
              itf.TOPIC_CONTROLLER_STATE)

    def __init__(self):
        super().__init__('test_raw_recorder')
        self.raw: dict[str, list[bytes]] = {t: [] for t in self.TOPICS}
        self._counts: list[int] = []
        self._changed = time.monotonic()
        for topic in self.TOPICS:
            self.create_subscription(MESSAGES.DynamicJointState, topic, self.raw[topic].append,
                                     HOLD_ALL, raw=True)

    def caught_up(self, quiet: float = 0.5) -> bool:
        """Return True once no message arrived for `quiet` s (of spinning)."""
        counts = [len(v) for v in self.raw.values()]
        if counts != self._counts:
            self._counts, self._changed = counts, time.monotonic()
        return time.monotonic() - self._changed > quiet

    def decoded(self, topic: str, decode):
        """Return the messages received on topic, decoded."""
        return [decode(deserialize_message(b, MESSAGES.DynamicJointState))
                for b in self.raw[topic]]


def _values(fields: dict) -> dict:
    return dict(fields['values'])


def test_the_hosted_rig_graph_runs_its_loop_in_a_process_without_rclpy():
    from pneumatic_servo.nodes.realtime import _Host
    recorder = RawRecorder()   # in this process: the topics cross processes
    host = _Host('daq', [])
    executor = SingleThreadedExecutor()
    executor.add_node(recorder)
    nodes = []
    try:
        nodes = ros_harness.build_hosted(host, executor)
        daq, _, controller, _ = nodes
        link = host.link
        assert Path(daq.params.config.rig).name == 'rig_sim_wide_guards.yaml'
        ros_harness.spin_until(executor, lambda: link.periods >= 1500, 120.0)
        status = _values(link.request('status')[1])
        assert status['rclpy_imported'] == 'false' and status['scheduling'] != 'not started'
        # refused in the host with the words of the distributed form: nothing reaches the loop
        refused = controller.set_parameters_atomically([Parameter('controller', value='dvmpc'),
                                                        Parameter('zoh_ms', value=7)])
        assert not refused.successful and 'no entry for a 7 ms hold' in refused.reason
        # accepted: successful only once the real-time process has swapped it in
        result = controller.set_parameters([Parameter('controller', value='smc7')])[0]
        assert result.successful, result.reason
        swap = host.swaps[-1]
        assert swap['controller'] == 'smc7' and not swap['pending']
        ros_harness.spin_until(executor, lambda: link.periods >= 3000, 120.0)
        assert not daq.done, 'the host ended the run (see its log)'
    finally:
        for n in nodes:
            n.make_safe('test over')
        host.stop_recording()
        time.sleep(0.2)
        ros_harness.spin_until(executor, lambda: False, 0.5)
        ros_harness.spin_until(executor, recorder.caught_up, 60.0)
        for n in (recorder, *nodes):
            executor.remove_node(n)
            n.destroy_node()
    final = link.ended[1]
    values = _values(final)
    # the rig ended in its safe state on the stop, not on a trip before it
    assert values['fault'] == 'shutdown' and link.exitcode == 0, final['message']
    # every period written to the ring was read (a period is recorded once a command is held:
    # from the first update, unless a loaded machine made that one late)
    k = int(values['loop_periods'])
    assert link.ring.head == link.periods >= 3000 and link.ring.dropped == 0
    # the switch landed at a sample boundary
    k_switch = round(swap['t'] * 1e3)
    assert k_switch * 1e-3 == pytest.approx(swap['t'], abs=1e-9) and 1.5 <= swap['t']
    # the publishing process published every period read from the ring: on each topic, from
    # the first period the recorder was matched for (discovery takes a moment), every period's
    # sample, command, controller state and reference, none missing, to the loop's last; the
    # state names the controller that answered, the swap at its sample
    assert host.forwarder.sent == link.periods and host.forwarder.lost == 0

    def periods(stamps, end=k):
        ks = [round(t * 1e3) for t in stamps]
        assert ks and ks[0] < k_switch and ks == list(range(ks[0], end))

    periods(s.t for s in recorder.decoded(itf.TOPIC_SAMPLE, itf.decode_sample))
    periods(t for t, _ in recorder.decoded(itf.TOPIC_VALVE_COMMAND, itf.decode_command))
    # a reference only for the play's periods: a slow machine runs the loop past its end
    periods((r.t for r in recorder.decoded(itf.TOPIC_REFERENCE, itf.decode_reference)),
            end=min(k, host.player.n_samples))
    states = recorder.decoded(itf.TOPIC_CONTROLLER_STATE, itf.decode_controller_state)
    periods(t for t, _, _ in states)
    names = [(round(t * 1e3), name) for t, name, _ in states]
    assert {n for k, n in names if k < k_switch} == {'smc3'}
    assert {n for k, n in names if k >= k_switch} == {'smc7'}


def _run_until_the_host_ends_it(fault) -> tuple:
    """Run the hosted rig, apply fault(host) after 500 periods, spin until the run ends."""
    from pneumatic_servo.nodes.realtime import _Host
    host = _Host('daq', [])
    executor = SingleThreadedExecutor()
    nodes = []
    try:
        nodes = ros_harness.build_hosted(host, executor)
        daq = nodes[0]
        assert ros_harness.spin_until(executor, lambda: host.link.periods >= 500, 120.0)
        assert not daq.done
        fault(host)
        ended = time.monotonic()
        assert ros_harness.spin_until(executor, lambda: daq.done, 30.0)
        ended = time.monotonic() - ended
    finally:
        for n in nodes:   # as runtime.run does once a node is done
            n.make_safe('test over')
        host.stop_recording()
        for n in nodes:
            executor.remove_node(n)
            n.destroy_node()
    return host, daq, ended


def test_a_killed_real_time_process_ends_the_run():
    host, daq, _ = _run_until_the_host_ends_it(lambda host: os.kill(host.link.pid,
                                                                    signal.SIGKILL))
    assert daq.exit_code == 1 and host.link.exitcode == -signal.SIGKILL


def test_a_dead_publishing_process_ends_the_run():
    host, daq, _ = _run_until_the_host_ends_it(
        lambda host: os.kill(host.publisher._process.pid, signal.SIGKILL))
    assert daq.exit_code == 1 and host.publisher.exitcode == -signal.SIGKILL
    fwd = host.forwarder
    assert fwd.lost > 0 and fwd.sent + fwd.lost == host.link.periods


def test_a_hung_publishing_process_is_killed_and_ends_the_run():
    from pneumatic_servo.nodes.realtime import STALL_LIMIT
    host, daq, ended = _run_until_the_host_ends_it(
        lambda host: os.kill(host.publisher._process.pid, signal.SIGSTOP))
    # the pipe fills, a send blocks for STALL_LIMIT, the host kills the process and ends
    assert daq.exit_code == 1 and host.publisher.exitcode == -signal.SIGKILL
    assert ended > STALL_LIMIT
    # every period is accounted for: handed to the pipe, lost after the kill, or lost from
    # the ring while the send was blocked; the loop itself ended in the safe state on the stop
    fwd, link = host.forwarder, host.link
    assert fwd.lost > 0 and fwd.sent + fwd.lost == link.periods
    assert link.ring.head == link.periods + link.ring.dropped
    assert _values(link.ended[1])['fault'] == 'shutdown'
