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
Helpers of the rclpy tests: the real nodes in one process, and a recorder of the topics.

Imported only by test modules that have already skipped themselves without rclpy.
"""

from __future__ import annotations

from pathlib import Path
import time
from typing import Any, Callable

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from pneumatic_servo.nodes.messages import MESSAGES, QOS_DATA, QOS_LATCHED
from pneumatic_servo.wire import interface as itf


#: rig_sim's timing guards widened so far that no scheduling stall of a loaded machine trips them
WIDE_GUARDS = {'watchdog_period': 0.5, 'hardware_watchdog_timeout': 1.0, 'max_overruns': 100000}


def wide_guards_rig(directory: Path) -> Path:
    """Write rig_sim with WIDE_GUARDS into `directory`; return the file's path."""
    import yaml

    from pneumatic_servo.hardware.config import load_rig
    from pneumatic_servo.resources import config_path
    doc = yaml.safe_load(config_path('rig_sim').read_text())
    for key, value in WIDE_GUARDS.items():
        doc['safety'][key]['value'] = value
    rig = Path(directory) / 'rig_sim_wide_guards.yaml'
    rig.write_text(yaml.safe_dump(doc))
    assert load_rig(rig).safety.watchdog_period == WIDE_GUARDS['watchdog_period']
    return rig


def overrides(**values: Any) -> list[Parameter]:
    """Parameter overrides for a node's constructor."""
    return [Parameter(k, value=v) for k, v in values.items()]


class Recorder(Node):
    """Subscribes to the interface topics and keeps what arrives, decoded."""

    def __init__(self):
        super().__init__('test_recorder')
        self.samples, self.commands, self.references, self.states = [], [], [], []
        self.metrics = []
        m = MESSAGES
        sub = self.create_subscription
        sub(m.DynamicJointState, itf.TOPIC_SAMPLE,
            lambda msg: self.samples.append(itf.decode_sample(msg)), QOS_DATA)
        sub(m.DynamicJointState, itf.TOPIC_VALVE_COMMAND,
            lambda msg: self.commands.append(itf.decode_command(msg)), QOS_DATA)
        sub(m.DynamicJointState, itf.TOPIC_REFERENCE,
            lambda msg: self.references.append(itf.decode_reference(msg)), QOS_DATA)
        sub(m.DynamicJointState, itf.TOPIC_CONTROLLER_STATE,
            lambda msg: self.states.append(itf.decode_controller_state(msg)), QOS_DATA)
        sub(m.DiagnosticArray, itf.TOPIC_METRICS, self.metrics.append, QOS_LATCHED)


def spin_until(executor: SingleThreadedExecutor, done: Callable[[], bool],
               timeout: float, every: Callable[[], None] | None = None) -> bool:
    """Spin until done() (True) or timeout s of wall time (False)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if done():
            return True
        executor.spin_once(timeout_sec=0.05)
        if every is not None:
            every()
    return done()


class Graph:
    """plant + trajectory + controller (+ metrics) + recorder in one executor."""

    def __init__(self, plant: dict, controller: dict, trajectory: dict | None = None,
                 metrics: bool = False):
        from pneumatic_servo.nodes.controller import ControllerNode
        from pneumatic_servo.nodes.metrics import MetricsNode
        from pneumatic_servo.nodes.plant import PlantNode
        from pneumatic_servo.nodes.trajectory import TrajectoryNode
        subscribers = 3 + (1 if metrics else 0)
        plant = {'expected_subscribers': subscribers, 'start_delay_ms': 300, **plant}
        self.recorder = Recorder()
        self.trajectory = TrajectoryNode(parameter_overrides=overrides(**(trajectory or {})))
        self.controller = ControllerNode(parameter_overrides=overrides(**controller))
        self.metrics = MetricsNode() if metrics else None
        self.plant = PlantNode(parameter_overrides=overrides(**plant))
        self.nodes = [n for n in (self.recorder, self.trajectory, self.controller, self.metrics,
                                  self.plant) if n is not None]
        self.executor = SingleThreadedExecutor()
        for n in self.nodes:
            self.executor.add_node(n)

    def run(self, timeout: float = 300.0, every: Callable[[], None] | None = None) -> bool:
        """Spin until the plant's run is over; True if it finished in time."""
        return spin_until(self.executor, lambda: self.plant.finished, timeout, every)

    def drain(self, seconds: float = 0.5) -> None:
        """Spin a little longer so the last messages reach the recorder."""
        spin_until(self.executor, lambda: False, seconds)

    def close(self) -> None:
        """Destroy every node."""
        self.plant.make_safe('test over')
        for n in self.nodes:
            self.executor.remove_node(n)
            n.destroy_node()


def build_hosted(host: Any, executor: SingleThreadedExecutor) -> list[Node]:
    """Build the hosted graph's nodes (`nodes.realtime._Host`) into executor; return them."""
    nodes = host.build()
    for n in nodes:
        executor.add_node(n)
    return nodes


def init() -> None:
    """rclpy.init for a test module (idempotent)."""
    if not rclpy.ok():
        rclpy.init()
