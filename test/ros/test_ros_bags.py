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

"""The bags this package writes (sqlite3 and mcap), read by ROS 2's own reader and CLI."""

import re
import subprocess

import pytest

from pneumatic_servo.experiment.runner import RunConfig, simulate
from pneumatic_servo.wire import interface as itf
from pneumatic_servo.wire.bag import bag_topic, write_run

pytestmark = pytest.mark.ros


@pytest.fixture(scope='module')
def run():
    """Return a short simulated SMC3 run with its truth and internals."""
    cfg = RunConfig(controller='smc3', trajectory='square',
                    trajectory_params={'duration': 0.2, 'period': 0.2})
    return simulate(cfg).run


@pytest.mark.parametrize('storage', ['sqlite3', 'mcap'])
def test_rosbag2_reads_every_message_the_package_wrote(tmp_path, run, storage):
    """rosbag2_py lists the interface's topics and types and returns each sample in order."""
    rosbag2_py = pytest.importorskip('rosbag2_py')
    from rclpy.serialization import deserialize_message
    from rosidl_runtime_py.utilities import get_message

    path = write_run(tmp_path / 'bag', run, storage)
    reader = rosbag2_py.SequentialReader()
    reader.open(rosbag2_py.StorageOptions(uri=str(path), storage_id=storage),
                rosbag2_py.ConverterOptions('cdr', 'cdr'))
    types = {t.name: t.type for t in reader.get_all_topics_and_types()}
    sample_topic = bag_topic(itf.TOPIC_SAMPLE)
    assert types[sample_topic] == itf.DYNAMIC_JOINT_STATE
    stamps = []
    while reader.has_next():
        topic, data, _ = reader.read_next()
        msg = deserialize_message(data, get_message(types[topic]))
        if topic == sample_topic:
            stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
    assert len(stamps) == len(run.samples)
    assert stamps == sorted(stamps)
    assert stamps[0] == itf.to_nanoseconds(run.samples[0].t)
    assert stamps[-1] == itf.to_nanoseconds(run.samples[-1].t)


@pytest.mark.parametrize('storage', ['sqlite3', 'mcap'])
def test_ros2_bag_info_counts_the_samples(tmp_path, run, storage):
    """`ros2 bag info` opens the bag and counts one sample message per period."""
    path = write_run(tmp_path / 'bag', run, storage)
    try:
        out = subprocess.run(['ros2', 'bag', 'info', str(path)], capture_output=True,
                             text=True, timeout=60, check=True).stdout
    except FileNotFoundError:
        pytest.skip('no ros2 command')
    assert f'Storage id:        {storage}' in out
    topic = re.escape(bag_topic(itf.TOPIC_SAMPLE))
    count = re.search(rf'Topic: {topic} \| Type: \S+ \| Count: (\d+)', out)
    assert count is not None, out
    assert int(count.group(1)) == len(run.samples)
