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

"""The one-process rig graph (rig_sim): every sample answered in its loop, no trip."""

import time

import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

import ros_harness  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.usefixtures('ros_context')]


def test_the_hosted_rig_graph_answers_every_sample_in_its_own_thread():
    from pneumatic_servo.nodes.realtime import _Host
    host = _Host('daq')
    nodes = host.build()
    daq, _, controller, _ = nodes
    executor = SingleThreadedExecutor()
    for n in nodes:
        executor.add_node(n)
    try:
        ros_harness.spin_until(executor, lambda: daq.loop.k >= 1500, 120.0)
        result = controller.set_parameters([Parameter('controller', value='smc7')])[0]
        assert result.successful, result.reason
        ros_harness.spin_until(executor, lambda: daq.loop.k >= 3000, 120.0)
    finally:
        for n in nodes:
            n.make_safe('test over')
        host.stop_recording()
        time.sleep(0.2)
        ros_harness.spin_until(executor, lambda: False, 0.5)
        for n in nodes:
            executor.remove_node(n)
            n.destroy_node()
    loop = daq.loop
    assert daq.rig.trip is not None and daq.rig.trip.fault.value == 'shutdown', \
        'the rig tripped before the end: ' + str(daq.rig.trip)
    # every period called the controller (the trajectory played from the first sample); how
    # many of those updates came late is a wall-time figure: benchmarks/realtime.py reports it
    assert loop.updates.count == loop.k >= 3000
    # the switch landed at a sample boundary, after the request
    switch = controller.core.switches[-1]
    assert (switch.old.controller, switch.new.controller) == ('smc3', 'smc7')
    assert round(switch.t * 1e3) * 1e-3 == pytest.approx(switch.t, abs=1e-9)
    assert 1.5 <= switch.t
    # every period reached the recording thread and none was dropped
    queue = host.drain.queue
    assert queue.recorded == loop.k and queue.dropped == 0
