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
The interface's `MessageSet` of rclpy message classes, and its QoS as rclpy profiles.

The only place the nodes touch message classes directly: everything else goes through the
encode/decode functions of `pneumatic_servo.wire.interface`, the same ones the headless runner uses
with rosbags types, so a graph and a runner cannot disagree about a field.
"""

from __future__ import annotations

from array import array
from typing import Any, Sequence

from builtin_interfaces.msg import Time
from control_msgs.msg import DynamicJointState, InterfaceValue
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header

from pneumatic_servo.wire import interface as itf


def _float_array(values: Sequence[float]) -> array:
    """Return float64[] data as array('d'), which rclpy takes without a per-item check."""
    return array('d', values)


MESSAGES = itf.MessageSet(
    Time=Time,
    Header=Header,
    DynamicJointState=DynamicJointState,
    InterfaceValue=InterfaceValue,
    DiagnosticArray=DiagnosticArray,
    DiagnosticStatus=DiagnosticStatus,
    KeyValue=KeyValue,
    Clock=Clock,
    float_array=_float_array,
    byte=lambda value: bytes([value]),
)


def qos_profile(spec: itf.QosSpec) -> QoSProfile:
    """Return the rclpy profile of an interface QoS spec (keep-last history of spec.depth)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=spec.depth,
        reliability=(ReliabilityPolicy.RELIABLE if spec.reliable
                     else ReliabilityPolicy.BEST_EFFORT),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local
                    else DurabilityPolicy.VOLATILE),
    )


QOS_DATA = qos_profile(itf.QOS_DATA)
QOS_LATEST = qos_profile(itf.QOS_LATEST)
QOS_CLOCK = qos_profile(itf.QOS_CLOCK)
QOS_LATCHED = qos_profile(itf.QOS_LATCHED)


def stamp_ns(msg: Any) -> int:
    """Return the header stamp of a message as integer nanoseconds (exact, for matching)."""
    stamp = msg.header.stamp
    return stamp.sec * 1_000_000_000 + stamp.nanosec
