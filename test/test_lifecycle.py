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
The managed hardware node's lifecycle without ROS: the transition table, the steps, failures.

`graph.lifecycle.Lifecycle` is the logic the rclpy shell (`nodes.managed`) maps onto
`rclpy.lifecycle.LifecycleNode`; here it drives a recording fake and the rig itself
(`RigHardware` over the sim backend's card), and the outputs are asserted safe in every state
but active with the loop running. The same transitions over the lifecycle services are in
test/ros/test_ros_lifecycle.py.
"""

import math

import pytest

from pneumatic_servo.graph.lifecycle import allowed, Lifecycle, State, TRANSITIONS
from pneumatic_servo.graph.lockstep import StartGate
from pneumatic_servo.hardware.base import HardwareUnavailable
from pneumatic_servo.hardware.config import load_rig
from pneumatic_servo.hardware.rig import RigHardware
from pneumatic_servo.hardware.sim import SimBackend

U, I, A, F = State.UNCONFIGURED, State.INACTIVE, State.ACTIVE, State.FINALIZED
#: The ROS 2 managed-node design's primary transitions (design.ros2.org, "Managed nodes").
ROS2_TRANSITIONS = {('configure', U, I), ('cleanup', I, U), ('activate', I, A),
                    ('deactivate', A, I), ('shutdown', U, F), ('shutdown', I, F),
                    ('shutdown', A, F)}
CONNECTED = (3, 1, 10.0)
ALONE = (0, 0, 10.0)


class FakeHardware:
    """Records each step; `fail` names the steps that raise; outputs 'safe' or 'driven'."""

    def __init__(self, fail=()):
        self.fail = set(fail)
        self.calls = []
        self.outputs = 'safe'
        self.opened = False

    def _step(self, name):
        self.calls.append(name)
        if name in self.fail:
            raise HardwareUnavailable(f'{name}: the card said no')

    def configure(self):
        self._step('configure')
        self.opened = True
        return 'card open, outputs safe'

    def start(self):
        self._step('start')
        self.outputs = 'driven'
        return 'the loop runs'

    def release(self, why):
        self.calls.append('release')
        self.outputs, self.opened = 'safe', False


def lifecycle(fail=(), subscribers=3):
    hw = FakeHardware(fail)
    return hw, Lifecycle(hw, StartGate(subscribers, 0.0))


def test_the_transition_table_is_the_ros2_managed_node_one():
    got = {(t, a, b) for t, table in TRANSITIONS.items() for a, b in table.items()}
    assert got == ROS2_TRANSITIONS


@pytest.mark.parametrize('state', [U, I, A, F])
@pytest.mark.parametrize('transition', sorted(TRANSITIONS) + ['reset'])
def test_a_request_not_in_the_table_is_refused_and_touches_nothing(state, transition):
    hw, lc = lifecycle()
    lc.state = state
    if allowed(transition, state):
        assert (transition, state) in {(t, a) for t, a, _ in ROS2_TRANSITIONS}
        return
    outcome = lc.request(transition, CONNECTED)
    assert not outcome.ok and outcome.state is state and lc.state is state
    assert f'{transition} is not allowed in the {state.value} state' == outcome.reason
    assert hw.calls == []


def test_every_state_but_active_with_the_loop_running_keeps_the_outputs_safe():
    hw, lc = lifecycle()
    seen = []

    def step(transition, graph=None):
        outcome = lc.request(transition, graph)
        assert outcome.ok and outcome.result == 'success', outcome.reason
        seen.append((lc.state, hw.outputs, lc.outputs_live))

    step('configure')
    assert hw.opened and hw.calls == ['configure']
    step('activate', ALONE)        # the graph is not connected: active, the loop waits
    assert lc.describe() == ('active, the loop starts with 3 sample subscriber(s) and 1 '
                             'command publisher(s)')
    assert lc.poll(*ALONE) is None and hw.outputs == 'safe'
    started = lc.poll(*CONNECTED)
    assert started.ok and started.reason == 'the loop runs' and lc.describe() == 'active, running'
    seen.append((lc.state, hw.outputs, lc.outputs_live))
    step('deactivate')             # stopped safe and configured afresh
    assert hw.calls[-2:] == ['release', 'configure'] and hw.opened
    step('activate', CONNECTED)    # the gate closed again, then opens at once
    step('deactivate')
    step('cleanup')
    assert not hw.opened
    step('configure')
    step('shutdown')
    assert not hw.opened and lc.state is F
    assert seen == [(I, 'safe', False), (A, 'safe', False), (A, 'driven', True),
                    (I, 'safe', False), (A, 'driven', True), (I, 'safe', False),
                    (U, 'safe', False), (I, 'safe', False), (F, 'safe', False)]


def test_a_failed_configure_stays_unconfigured_with_the_reason_and_may_be_retried():
    hw, lc = lifecycle(fail={'configure'})
    outcome = lc.request('configure')
    assert (outcome.ok, outcome.state, outcome.result) == (False, U, 'failure')
    assert outcome.reason == lc.error == 'configure failed: configure: the card said no'
    assert hw.calls == ['configure', 'release'] and hw.outputs == 'safe'
    hw.fail.clear()
    assert lc.request('configure').ok and lc.state is I and lc.error == ''


@pytest.mark.parametrize('graph', [CONNECTED, ALONE])
def test_a_start_that_fails_ends_safe_with_the_reason(graph):
    hw, lc = lifecycle(fail={'start'})
    assert lc.request('configure').ok
    outcome = lc.request('activate', graph)
    if graph is CONNECTED:   # within the transition: an error, rcl then goes unconfigured
        assert (outcome.ok, outcome.state, outcome.result) == (False, U, 'error')
        assert lc.state is U and lc.error == 'activate failed: start: the card said no'
    else:                    # deferred to the gate: the shell deactivates or ends the node
        assert outcome.ok and lc.state is A
        failed = lc.poll(*CONNECTED)
        assert not failed.ok and failed.reason == 'the loop did not start: start: the card said no'
        assert lc.failed and lc.describe() == 'active, start failed'
        assert lc.poll(*CONNECTED) is None            # no retry by itself
        assert lc.request('deactivate').ok and lc.state is I and not lc.failed
    assert hw.outputs == 'safe' and 'release' in hw.calls and not lc.outputs_live


def test_a_deactivate_whose_new_configure_fails_ends_unconfigured():
    hw, lc = lifecycle()
    assert lc.request('configure').ok and lc.request('activate', CONNECTED).ok
    hw.fail.add('configure')
    outcome = lc.request('deactivate')
    assert (outcome.ok, outcome.state, outcome.result) == (False, U, 'error')
    assert hw.outputs == 'safe' and not hw.opened


def test_start_gate_reset_closes_it_and_a_daq_gate_needs_no_command_publisher():
    gate = StartGate(subscribers=1, delay=0.0, publishers=0)
    assert gate.update(1, 0, now=0.0)
    gate.reset()
    assert not gate.update(0, 0, now=1.0) and gate.update(1, 0, now=1.0)
    assert gate.describe() == '1 sample subscriber(s)'
    with pytest.raises(ValueError, match='publishers = -1'):
        StartGate(1, 0.0, publishers=-1)


# -- the rig: RigHardware.configure over the sim backend's card ------------------------------

@pytest.fixture
def rig():
    config = load_rig('rig_sim')
    backend = SimBackend(config)
    return config, backend, RigHardware(config, backend)


def test_configure_opens_the_card_in_the_safe_state_checks_a_reading_and_arms_nothing(rig):
    config, backend, hw = rig
    note = hw.configure()
    safe = config.safety.safe_state
    assert backend.card.lines == safe and hw.outputs == safe
    assert hw.status().values['hardware_watchdog'] == 'off' and backend.card.feeds == 0
    assert 'y = 222.0 mm' in note and 'supply 6.00 bar abs' in note and 'homing' in note
    assert hw.status().values['state'] == 'configured' and hw.status().level == 0
    # no command reaches the valves before the loop runs, nor a service
    assert hw.apply((True, False, False, True)) == safe and backend.card.lines == safe
    assert hw.home() == (False, 'the loop is configured')
    hw.start()                     # activate: the card's watchdog is armed only now
    values = hw.status().values
    assert values['hardware_watchdog'] == 'fed' and values['state'] == 'running'
    hw.shutdown()                  # release: safe state, card closed
    assert backend.card.lines == safe
    with pytest.raises(RuntimeError, match='sim backend read before connect'):
        backend.read()


def test_the_configure_check_leaves_the_simulated_runs_first_sample_at_its_start(rig):
    # the check reads the card's current state: the sim's plant does not step for it, so the
    # loop's first sample is still t = 0 (the headless runner's run, period for period)
    config, backend, hw = rig
    hw.configure()
    hw.start()
    try:
        assert backend.read().t == 0.0 and backend.read().t == pytest.approx(config.dt)
    finally:
        hw.shutdown()


@pytest.mark.parametrize('inject, fault', [
    (lambda b: b.inject_supply_drop(1.0e5), 'supply_low'),
    (lambda b: b.inject_volts('chamber_a', math.nan), 'sensor_nan'),
    (lambda b: b.inject_volts('supply', 11.0), 'sensor_range'),
    (lambda b: b.inject_encoder_nan(), 'sensor_nan'),
    (lambda b: b.inject_read_error(OSError('DAQ read timed out')), 'OSError'),
])
def test_an_implausible_reading_fails_configure_safe_with_the_reason(rig, inject, fault):
    config, backend, hw = rig
    inject(backend)
    with pytest.raises(HardwareUnavailable) as err:
        hw.configure()
    text = str(err.value)
    assert 'the configure check failed' in text and fault in text
    assert 'card released' in text and '\n' not in text
    assert backend.card.lines == config.safety.safe_state
    assert hw.status().values['hardware_watchdog'] == 'off'
    with pytest.raises(RuntimeError, match='before connect'):
        backend.read()             # the card was released


def test_the_lifecycle_drives_the_rig_card_safe_in_every_state_but_active():
    config = load_rig('rig_sim')
    safe = config.safety.safe_state
    drive = (True, False, False, True)
    card = None

    class Rig:
        """The daq's steps on the rig alone (the loop is one period per `period()`)."""

        def configure(self):
            nonlocal card
            backend = SimBackend(config, card=card)
            card = backend.card
            self.hw = RigHardware(config, backend)
            return self.hw.configure()

        def start(self):
            self.hw.start()
            return 'running'

        def release(self, why):
            self.hw.shutdown()

        def period(self):
            self.hw.read()
            self.hw.write(drive)

    rig = Rig()
    lc = Lifecycle(rig, StartGate(0, 0.0, publishers=0))
    lines = {}
    for transition in ('configure', 'activate', 'deactivate', 'cleanup', 'configure',
                       'shutdown'):
        assert lc.request(transition, ALONE).ok
        if lc.outputs_live:
            for _ in range(3):
                rig.period()
        else:
            rig.hw.apply(drive)    # refused: not running
        lines[f'{transition} -> {lc.state.value}'] = card.lines
    assert lines == {'configure -> inactive': safe, 'activate -> active': drive,
                     'deactivate -> inactive': safe, 'cleanup -> unconfigured': safe,
                     'shutdown -> finalized': safe}
