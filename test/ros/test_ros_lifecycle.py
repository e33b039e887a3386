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
The managed hardware nodes over the lifecycle services, as `ros2 lifecycle set` drives them.

Each transition is requested through `/<node>/change_state` (by label, as the CLI sends it) and
checked through `/<node>/get_state`, on rig_sim (distributed and hosted daq) and on the
real-time plant, with a test node that answers every sample with a non-safe command: the valve
lines are in the safe state in every state but active, and the loop runs only when active. A
configure that fails leaves the node unconfigured with the reason on /diagnostics. The timing
guards of rig_sim are widened (ros_harness.wide_guards_rig: function, not timing, is checked).
"""

import pytest

rclpy = pytest.importorskip('rclpy')

from lifecycle_msgs.srv import ChangeState, GetState  # noqa: E402, I100
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402

from pneumatic_servo.nodes.messages import MESSAGES, QOS_DATA, QOS_LATCHED  # noqa: E402
from pneumatic_servo.wire import interface as itf  # noqa: E402

import ros_harness  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.usefixtures('ros_context')]

#: What the test's controller answers every sample with (rig_sim's safe state is all closed).
DRIVE = (True, False, False, True)
SAFE = (False, False, False, False)


@pytest.fixture(scope='module')
def ros_context(tmp_path_factory):
    """Initialise rclpy: daq and plant unconfigured (autostart false), rig_sim wide guards."""
    rig = ros_harness.wide_guards_rig(tmp_path_factory.mktemp('rig'))
    rclpy.init(args=['--ros-args', '-p', f'daq:rig:={rig}', '-p', 'daq:autostart:=false',
                     '-p', 'plant:autostart:=false'])
    yield
    rclpy.try_shutdown()


class Operator(Node):
    """`ros2 lifecycle set` for one node, a controller answering DRIVE, and /diagnostics."""

    def __init__(self, target: str):
        super().__init__(f'test_operator_{target}')
        self.target = target
        self.change = self.create_client(ChangeState, f'/{target}/change_state')
        self.get = self.create_client(GetState, f'/{target}/get_state')
        self.samples = 0
        #: The stamp [s] of the newest sample received
        self.last_t = -1.0
        self.diagnostics = []
        m = MESSAGES
        self.pub = self.create_publisher(m.DynamicJointState, itf.TOPIC_VALVE_COMMAND, QOS_DATA)
        self.create_subscription(m.DynamicJointState, itf.TOPIC_SAMPLE, self._answer, QOS_DATA)
        self.create_subscription(m.DiagnosticArray, itf.TOPIC_DIAGNOSTICS,
                                 self.diagnostics.append, QOS_LATCHED)
        self._msgs = itf.Templates(m)

    def _answer(self, msg) -> None:
        self.samples += 1
        t = itf.decode_sample(msg).t
        self.last_t = max(self.last_t, t)
        self.pub.publish(itf.encode_command(MESSAGES, t, DRIVE))

    def call(self, executor, client, request):
        assert ros_harness.spin_until(executor, client.service_is_ready, 30.0), client.srv_name
        future = client.call_async(request)
        assert ros_harness.spin_until(executor, future.done, 120.0), 'no answer'
        return future.result()

    def transition(self, executor, transition: str) -> bool:
        """Request a transition by label, as `ros2 lifecycle set` does; return its success."""
        request = ChangeState.Request()
        request.transition.label = transition
        return self.call(executor, self.change, request).success

    def state(self, executor) -> str:
        return self.call(executor, self.get, GetState.Request()).current_state.label

    def status(self, name: str) -> dict:
        """Return the newest status of `name` on /diagnostics: message, level and values."""
        for array in reversed(self.diagnostics):
            for s in array.status:
                if s.name == name:
                    values = {kv.key: kv.value for kv in s.values}
                    return {'message': s.message, 'level': s.level[0], **values}
        return {}


def _executor(*nodes):
    executor = SingleThreadedExecutor()
    for n in nodes:
        executor.add_node(n)
    return executor


def _spin(executor, seconds):
    ros_harness.spin_until(executor, lambda: False, seconds)


#: The test's controller answers through this process's executor, which a loaded machine
#: delays by more than the 2 ms default: a late command would be dropped as stale, and the
#: card never driven. The states, not staleness, are under test here.
PATIENT = {'loop_priority': 0, 'max_command_age_ms': 1000}


def test_the_distributed_daq_drives_the_card_only_when_active():
    from pneumatic_servo.nodes.daq import DaqNode
    daq = DaqNode(parameter_overrides=ros_harness.overrides(**PATIENT))
    op = Operator('daq')
    executor = _executor(daq, op)
    try:
        assert op.state(executor) == 'unconfigured' and daq.rig is None
        _spin(executor, 0.3)
        assert op.samples == 0
        assert not op.transition(executor, 'activate')          # not from unconfigured
        assert op.transition(executor, 'configure') and op.state(executor) == 'inactive'
        card = daq.rig.backend.card
        assert card.lines == SAFE and daq.rig.status().values['state'] == 'configured'
        _spin(executor, 0.3)
        assert op.samples == 0 and daq.loop.k == 0 and card.lines == SAFE
        assert op.transition(executor, 'activate') and op.state(executor) == 'active'
        assert ros_harness.spin_until(executor, lambda: card.lines == DRIVE, 30.0)
        assert op.samples > 0 and daq.loop.k > 0
        loop = daq.loop
        assert op.transition(executor, 'deactivate') and op.state(executor) == 'inactive'
        k = loop.k
        _spin(executor, 0.3)
        assert card.lines == SAFE and loop.k == k        # stopped in the safe state
        # what arrived after (a loaded machine delivers late) was sampled before the stop
        assert op.last_t < k * loop.dt + 1e-9
        card = daq.rig.backend.card                      # configured afresh: a new card
        assert card.lines == SAFE and daq.loop is not loop and daq.loop.k == 0
        assert op.transition(executor, 'activate')
        assert ros_harness.spin_until(executor, lambda: card.lines == DRIVE, 30.0)
        assert op.transition(executor, 'shutdown') and op.state(executor) == 'finalized'
        assert card.lines == SAFE and daq.done and daq.exit_code == 0
        _spin(executor, 0.3)
        assert op.status('pneumatic_servo/daq')['lifecycle'] == 'finalized'
    finally:
        daq.make_safe('test over')
        for n in (op, daq):
            executor.remove_node(n)
            n.destroy_node()


def test_a_failed_configure_stays_unconfigured_safe_and_says_why(monkeypatch):
    from pneumatic_servo.hardware.sim import SimBackend
    from pneumatic_servo.nodes.daq import DaqNode

    tried = []

    def broken(self):
        tried.append(self)
        raise OSError('DAQ read timed out')

    monkeypatch.setattr(SimBackend, 'read', broken)
    monkeypatch.setattr(SimBackend, 'check_read', broken)   # the configure step's reading
    daq = DaqNode(parameter_overrides=ros_harness.overrides(**PATIENT))
    op = Operator('daq')
    executor = _executor(daq, op)
    try:
        assert not op.transition(executor, 'configure')
        assert op.state(executor) == 'unconfigured'
        assert daq.rig is None and tried and tried[0].card.lines == SAFE
        assert ros_harness.spin_until(
            executor, lambda: 'configure failed' in op.status('pneumatic_servo/daq').get(
                'message', ''), 10.0)
        status = op.status('pneumatic_servo/daq')
        assert status['level'] == 2 and 'OSError: DAQ read timed out' in status['message']
        assert status['lifecycle'] == 'unconfigured'
        monkeypatch.undo()                                # the card answers again
        assert op.transition(executor, 'configure') and op.state(executor) == 'inactive'
        assert 'lifecycle_error' not in op.status('pneumatic_servo/daq') or \
            ros_harness.spin_until(executor, lambda: 'lifecycle_error' not in op.status(
                'pneumatic_servo/daq'), 10.0)
    finally:
        daq.make_safe('test over')
        for n in (op, daq):
            executor.remove_node(n)
            n.destroy_node()


def test_the_real_time_plant_follows_the_same_states():
    from pneumatic_servo.nodes.plant import PlantNode
    plant = PlantNode(parameter_overrides=ros_harness.overrides(
        lockstep=False, expected_subscribers=1, start_delay_ms=0, **PATIENT))
    op = Operator('plant')
    executor = _executor(plant, op)
    try:
        assert op.state(executor) == 'unconfigured' and plant.hardware is None
        assert op.transition(executor, 'configure') and op.state(executor) == 'inactive'
        hardware = plant.hardware
        _spin(executor, 0.3)
        assert op.samples == 0 and plant.loop.k == 0 and hardware.lines == SAFE
        assert op.transition(executor, 'activate') and op.state(executor) == 'active'
        assert ros_harness.spin_until(executor, lambda: hardware.lines == DRIVE, 30.0)
        loop = plant.loop
        assert op.transition(executor, 'deactivate') and op.state(executor) == 'inactive'
        k = loop.k
        _spin(executor, 0.3)
        assert hardware.lines == SAFE and loop.k == k
        assert plant.hardware is not hardware and plant.hardware.lines == SAFE
        assert op.transition(executor, 'cleanup') and op.state(executor) == 'unconfigured'
        assert op.transition(executor, 'shutdown') and op.state(executor) == 'finalized'
        assert plant.done
    finally:
        plant.make_safe('test over')
        for n in (op, plant):
            executor.remove_node(n)
            n.destroy_node()


def _rt_status(link) -> dict:
    ok, fields = link.request('status')
    assert ok, fields
    return dict(fields['values'])


def test_the_hosted_daq_configures_activates_and_deactivates_its_real_time_process():
    from pneumatic_servo.nodes.realtime import _Host
    host = _Host('daq', [])
    op = Operator('daq')
    executor = _executor(op)
    nodes = []
    try:
        nodes = ros_harness.build_hosted(host, executor)
        daq = nodes[0]
        assert op.state(executor) == 'unconfigured' and host.link is None
        assert op.transition(executor, 'configure') and op.state(executor) == 'inactive'
        first = host.link
        values = _rt_status(first)
        assert values['state'] == 'configured' and values['outputs'] == '0000'
        _spin(executor, 0.3)
        assert first.periods == 0
        assert op.transition(executor, 'activate') and op.state(executor) == 'active'
        assert ros_harness.spin_until(executor, lambda: first.periods >= 500, 60.0)
        assert _rt_status(first)['state'] == 'running'
        assert op.transition(executor, 'deactivate') and op.state(executor) == 'inactive'
        assert first.exitcode == 0
        final = dict(first.ended[1]['values'])
        assert final['outputs'] == '0000' and final['fault'] == 'shutdown'
        second = host.link
        assert second is not first and second.exitcode is None
        assert _rt_status(second)['state'] == 'configured'
        assert op.transition(executor, 'activate')
        assert ros_harness.spin_until(executor, lambda: second.periods >= 200, 60.0)
        assert op.transition(executor, 'shutdown') and op.state(executor) == 'finalized'
        assert second.exitcode == 0 and dict(second.ended[1]['values'])['outputs'] == '0000'
        assert daq.done and daq.exit_code == 0
    finally:
        for n in nodes:
            n.make_safe('test over')
        host.stop_recording()
        for n in (op, *nodes):
            executor.remove_node(n)
            n.destroy_node()
