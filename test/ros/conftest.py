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
Shared fixtures of the rclpy tests: one rclpy context per module, the test thread's priority.

A node's loop puts the thread that starts it (here, the test's) just below the loop's SCHED_FIFO
priority, as it should in a node's process; in a test process it would stay there for every
later test (linters included), so each test gets its thread's scheduling back.
"""

import os

import pytest


@pytest.fixture(scope='module')
def ros_context():
    """Initialise rclpy for the module's tests (skipped without rclpy), shut it down after."""
    rclpy = pytest.importorskip('rclpy')
    import ros_harness
    ros_harness.init()
    yield
    rclpy.try_shutdown()


@pytest.fixture(autouse=True)
def normal_priority_after():
    """Restore the test thread's scheduling policy and priority after the test."""
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    yield
    os.sched_setscheduler(0, policy, param)
