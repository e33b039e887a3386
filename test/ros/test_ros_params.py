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

"""Parameters of the real nodes: rejections with reasons, atomic sets, start-time errors."""

import pytest

rclpy = pytest.importorskip('rclpy')

from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.exceptions import InvalidParameterValueException  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

import ros_harness  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.usefixtures('ros_context')]


@pytest.fixture
def controller():
    from pneumatic_servo.nodes.controller import ControllerNode
    node = ControllerNode()
    yield node
    node.destroy_node()


def _set(node, **values):
    return node.set_parameters([Parameter(k, value=v) for k, v in values.items()])[0]


def test_descriptor_checks_run_first(controller):
    r = _set(controller, zoh_ms=2000)
    assert not r.successful and 'out of range' in r.reason
    r = _set(controller, **{'smc3.omega': 40})          # an integer for a double
    assert not r.successful and 'Wrong parameter type' in r.reason
    r = _set(controller, cylinder='lfc')
    assert not r.successful and 'read-only' in r.reason


def test_core_rejection_reason_and_the_running_config_stays(controller):
    r = _set(controller, **{'smc7.beta': 0.0001})
    assert not r.successful
    assert 'smc7.beta = 0.0001 m must exceed smc7.eps' in r.reason
    assert controller.get_parameter('smc7.beta').value == 0.002
    r = _set(controller, controller='pid')
    assert not r.successful and "controller = 'pid' is not allowed" in r.reason


def test_atomic_set_applies_all_or_nothing(controller):
    r = controller.set_parameters_atomically([Parameter('controller', value='smc7'),
                                              Parameter('smc7.tau', value=-1.0)])
    assert not r.successful and 'tau' in r.reason
    assert controller.get_parameter('controller').value == 'smc3'
    assert controller.core.pending is None
    r = controller.set_parameters_atomically([Parameter('controller', value='smc7'),
                                              Parameter('zoh_ms', value=10)])
    assert r.successful
    assert (controller.core.pending.controller, controller.core.pending.zoh_ms) == ('smc7', 10)
    assert controller.core.controller.name == 'smc3'   # until the next sample


def test_set_parameters_service_reports_the_reason(controller):
    client_node = rclpy.create_node('test_param_client')
    executor = SingleThreadedExecutor()
    executor.add_node(controller)
    executor.add_node(client_node)
    try:
        client = client_node.create_client(SetParameters, '/controller/set_parameters')
        assert client.wait_for_service(timeout_sec=10.0)
        req = SetParameters.Request()
        req.parameters = [Parameter('zoh_ms', value=7).to_parameter_msg(),
                          Parameter('smc3.eps', value=-0.001).to_parameter_msg()]
        future = client.call_async(req)
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        ok, bad = future.result().results
        assert ok.successful and not bad.successful
        # the descriptor's range, from SMC3's gain table, answers first, naming the value
        assert 'smc3.eps out of range' in bad.reason and '-0.001' in bad.reason
        assert controller.get_parameter('zoh_ms').value == 7
        assert controller.get_parameter('smc3.eps').value == 0.0005
    finally:
        client_node.destroy_node()


def test_a_bad_start_value_stops_the_node_with_its_reason():
    from pneumatic_servo.nodes.plant import PlantNode
    with pytest.raises(InvalidParameterValueException):
        PlantNode(parameter_overrides=ros_harness.overrides(mass_kg=-1.0))
    from pneumatic_servo.nodes.trajectory import TrajectoryNode
    with pytest.raises(ValueError, match='leaves the stroke limits'):
        TrajectoryNode(parameter_overrides=ros_harness.overrides(
            trajectory='sine', trajectory_params='{amplitude: 0.9}'))


def test_a_sample_that_came_before_its_play_is_answered_when_the_play_arrives(controller):
    # a loaded start: the lockstep plant's first sample reaches the controller before the
    # latched play does; unanswered, the plant would wait for that command in vain
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from pneumatic_servo.experiment.trajectories import make_trajectory
    from pneumatic_servo.loop.reference import TrajectoryPlayer
    from pneumatic_servo.nodes.messages import MESSAGES, QOS_DATA, QOS_LATCHED, QOS_LATEST
    from pneumatic_servo.signals import Sample
    from pneumatic_servo.wire import interface as itf
    import ros_harness

    peer = Node('test_peer')
    commands = []
    pub_sample = peer.create_publisher(MESSAGES.DynamicJointState, itf.TOPIC_SAMPLE, QOS_LATEST)
    pub_play = peer.create_publisher(MESSAGES.DiagnosticArray, itf.TOPIC_TRAJECTORY, QOS_LATCHED)
    peer.create_subscription(MESSAGES.DynamicJointState, itf.TOPIC_VALVE_COMMAND,
                             lambda msg: commands.append(itf.decode_command(msg)), QOS_DATA)
    executor = SingleThreadedExecutor()
    for n in (peer, controller):
        executor.add_node(n)
    try:
        assert ros_harness.spin_until(
            executor, lambda: peer.count_subscribers(itf.TOPIC_SAMPLE) > 0
            and peer.count_publishers(itf.TOPIC_VALVE_COMMAND) > 0, 10.0)
        pub_sample.publish(itf.encode_sample(MESSAGES, Sample(t=0.0, y=0.222, pa=3e5, pb=3e5,
                                                              ps=6e5)))
        assert ros_harness.spin_until(executor, lambda: controller.unplayed == 1, 10.0)
        assert commands == []
        player = TrajectoryPlayer(controller.cylinder.dt)
        player.schedule(make_trajectory('multistep', controller.cylinder), 0)
        pub_play.publish(itf.encode_trajectory(MESSAGES, 0.0, player.status()))
        assert ros_harness.spin_until(executor, lambda: len(commands) == 1, 10.0)
        assert commands[0][0] == 0.0               # the waiting sample's stamp
        assert controller.unplayed == 0            # it waited, and was answered after all
    finally:
        for n in (peer, controller):
            executor.remove_node(n)
        peer.destroy_node()
