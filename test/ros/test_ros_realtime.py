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
The one-process rig graph (rig_sim): every sample answered in its loop, no trip.

What this checks is function (every period calls the controller, a swap lands at a sample
boundary, every period is recorded), not timing: the rig's timing guards (the 20 ms command
watchdog, the card's 50 ms watchdog, the overrun count) are widened here so that a loaded CI
machine's scheduling stall does not decide the test. How the loop keeps its period is a wall-time
figure that benchmarks/realtime.py measures; the guards themselves are tested without ROS with
injected clocks (test/test_hardware_*.py).
"""

from pathlib import Path
import time

import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

import ros_harness  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.usefixtures('ros_context')]

#: rig_sim with timing guards no scheduling stall of a loaded machine reaches
WIDE_GUARDS = {'watchdog_period': 0.5, 'hardware_watchdog_timeout': 1.0, 'max_overruns': 100000}


@pytest.fixture(scope='module')
def ros_context(tmp_path_factory):
    """Initialise rclpy with the daq node's rig set to rig_sim with wide timing guards."""
    import yaml

    from pneumatic_servo.hardware.config import load_rig
    from pneumatic_servo.resources import config_path
    doc = yaml.safe_load(config_path('rig_sim').read_text())
    for key, value in WIDE_GUARDS.items():
        doc['safety'][key]['value'] = value
    rig = Path(tmp_path_factory.mktemp('rig')) / 'rig_sim_wide_guards.yaml'
    rig.write_text(yaml.safe_dump(doc))
    assert load_rig(rig).safety.watchdog_period == WIDE_GUARDS['watchdog_period']
    rclpy.init(args=['--ros-args', '-p', f'daq:rig:={rig}'])
    yield
    rclpy.try_shutdown()


def test_the_hosted_rig_graph_answers_every_sample_in_its_own_thread():
    from pneumatic_servo.nodes.realtime import _Host
    host = _Host('daq')
    nodes = host.build()
    daq, _, controller, _ = nodes
    assert Path(daq.params.config.rig).name == 'rig_sim_wide_guards.yaml'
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
