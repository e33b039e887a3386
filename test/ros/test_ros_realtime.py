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
    recorder = ros_harness.Recorder()
    nodes = host.build()
    daq, _, controller, _ = nodes
    executor = SingleThreadedExecutor()
    for n in [recorder, *nodes]:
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
        for n in [recorder, *nodes]:
            executor.remove_node(n)
            n.destroy_node()
    loop = daq.loop
    assert daq.rig.trip is not None and daq.rig.trip.fault.value == 'shutdown', \
        'the rig tripped before the end: ' + str(daq.rig.trip)
    # every period called the controller (the trajectory played from the first sample); how
    # many of those updates came late is a wall-time figure: benchmarks/realtime.py reports it
    assert loop.updates.count == loop.k >= 3000
    # the switch landed at a sample boundary; the commands on the topic answer their samples
    names = [name for _, name, _ in recorder.states]
    k = names.index('smc7')
    assert set(names[:k]) == {'smc3'} and set(names[k:]) == {'smc7'}
    stamps = [round(t * 1e9) for t, _ in recorder.commands]
    assert stamps == sorted(stamps)
    assert set(stamps) <= {round(s.t * 1e9) for s in recorder.samples}
