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

"""The interface's message mapping and the bag round trip."""

import pytest

from pneumatic_servo.record import Run
from pneumatic_servo.signals import Reference, Sample, Truth
from pneumatic_servo.wire import interface as itf
from pneumatic_servo.wire.bag import BagError, MESSAGES, read_run, TYPESTORE, write_run


def test_stamp_split_is_exact_to_the_nanosecond():
    assert itf.stamp_parts(0.0) == (0, 0)
    assert itf.stamp_parts(1.999) == (1, 999_000_000)
    assert itf.stamp_parts(3.000000001) == (3, 1)
    assert itf.to_nanoseconds(0.001) == 1_000_000


def test_messages_round_trip_through_cdr():
    s = Sample(t=1.234, y=0.3221, pa=2.5e5, pb=3.1e5, ps=6.0e5)
    r = Reference(t=1.234, y=0.422, v=0.1, a=-2.0)
    tr = Truth(t=1.234, y=0.3222, v=0.05, a=1.5, pa=2.5e5, pb=3.1e5,
               valve_state=(1.0, 0.0, 0.5, 0.25))
    djs = itf.DYNAMIC_JOINT_STATE

    def cycle(msg):
        return TYPESTORE.deserialize_cdr(TYPESTORE.serialize_cdr(msg, djs), djs)

    assert itf.decode_sample(cycle(itf.encode_sample(MESSAGES, s))) == s
    assert itf.decode_reference(cycle(itf.encode_reference(MESSAGES, r))) == r
    assert itf.decode_truth(cycle(itf.encode_truth(MESSAGES, tr))) == tr
    t, u = itf.decode_command(cycle(itf.encode_command(MESSAGES, 1.234,
                                                       (True, False, False, True))))
    assert (t, u) == (1.234, (True, False, False, True))
    t, name, values = itf.decode_controller_state(
        cycle(itf.encode_controller_state(MESSAGES, 1.234, 'smc7', {'s': -1e-3, 'mode': 6.0})))
    assert (name, values) == ('smc7', {'s': -1e-3, 'mode': 6.0})


def test_sample_fields_carry_only_their_own_quantity():
    msg = itf.encode_sample(MESSAGES, Sample(0.0, 0.2, 1e5, 2e5, 6e5))
    pairs = zip(msg.joint_names, msg.interface_values, strict=True)
    layout = {j: list(iv.interface_names) for j, iv in pairs}
    assert layout == {'piston': ['position'], 'chamber_a': ['pressure'],
                      'chamber_b': ['pressure'], 'supply': ['pressure']}


def _run(n=20):
    times = [itf.canonical_time(k * 1e-3) for k in range(n)]
    return Run(samples=[Sample(t, 0.2 + k * 1e-5, 2e5, 3e5, 6e5) for k, t in enumerate(times)],
               commands=[(k % 2 == 0, False, False, k % 3 == 0) for k in range(n)],
               references=[Reference(t, 0.4) for t in times], controller='smc3',
               internals=[{'s': float(k), 'mode': 1.0} for k in range(n)])


def test_bag_round_trip_keeps_every_sample(tmp_path):
    run = _run()
    write_run(tmp_path / 'b', run)
    back = read_run(tmp_path / 'b')
    assert back.samples == run.samples
    assert back.commands == run.commands
    assert back.references == run.references
    assert back.internals == run.internals and back.controller == 'smc3'


def test_bag_writer_refuses_an_existing_path(tmp_path):
    (tmp_path / 'b').mkdir()
    with pytest.raises(BagError, match='exists'):
        write_run(tmp_path / 'b', _run())
    assert list((tmp_path / 'b').iterdir()) == []


def test_missing_command_takes_the_previous_one_as_the_plant_holds_it(tmp_path):
    run = _run(5)
    run.commands = run.commands[:3]
    write_run(tmp_path / 'b', run)
    back = read_run(tmp_path / 'b')
    assert back.commands[3:] == [run.commands[2]] * 2


def test_bag_without_interface_topics_is_refused_by_name(tmp_path):
    from rosbags.rosbag2 import Writer
    with Writer(tmp_path / 'other', version=8) as w:
        c = w.add_connection('/chatter', 'std_msgs/msg/String', typestore=TYPESTORE)
        msg = TYPESTORE.types['std_msgs/msg/String'](data='hi')
        w.write(c, 1, TYPESTORE.serialize_cdr(msg, 'std_msgs/msg/String'))
    with pytest.raises(BagError, match='missing topic.*sample.*chatter'):
        read_run(tmp_path / 'other')


def test_corrupt_and_missing_bags_are_named(tmp_path):
    with pytest.raises(BagError, match='no such bag'):
        read_run(tmp_path / 'nope')
    (tmp_path / 'junk').mkdir()
    (tmp_path / 'junk' / 'metadata.yaml').write_text('not: [a bag')
    with pytest.raises(BagError, match='junk'):
        read_run(tmp_path / 'junk')


def test_metrics_report_serialises_with_na_as_nan():
    msg = itf.encode_metrics(MESSAGES, 2.0, {'rmse_m': 0.0125, 'ts_s': None}, level_ok=False)
    back = TYPESTORE.deserialize_cdr(TYPESTORE.serialize_cdr(msg, itf.DIAGNOSTIC_ARRAY),
                                     itf.DIAGNOSTIC_ARRAY)
    (status,) = back.status
    assert status.level == 1
    assert [(kv.key, float(kv.value)) for kv in status.values][0] == ('rmse_m', 0.0125)
    assert status.values[1].value == 'nan'


def test_messages_refilled_in_place_serialise_as_freshly_built_ones():
    from pneumatic_servo.signals import Reference, Sample, Truth
    tpl = itf.Templates(MESSAGES)
    ser = TYPESTORE.serialize_cdr
    for k in range(2):   # the second fill overwrites every value of the first
        s = Sample(0.5 + k, 0.3 + k, 3e5, 2e5 + k, 6e5)
        r = Reference(s.t, 0.4 - k, 0.1 * k, -k)
        tr = Truth(s.t, 0.3, 0.1 * k, 2.0, 3e5, 2e5, (0.0, 1.0, 0.5 * k, 1.0))
        u = (True, False, k == 1, True)
        pairs = [(tpl.encode_sample(s), itf.encode_sample(MESSAGES, s)),
                 (tpl.encode_reference(r), itf.encode_reference(MESSAGES, r)),
                 (tpl.encode_truth(tr), itf.encode_truth(MESSAGES, tr)),
                 (tpl.encode_command(s.t, u), itf.encode_command(MESSAGES, s.t, u)),
                 (tpl.encode_controller_state(s.t, 'smc3' if k else 'smc7', {'s': k, 'e': 1.0}),
                  itf.encode_controller_state(MESSAGES, s.t, 'smc3' if k else 'smc7',
                                              {'s': k, 'e': 1.0}))]
        for got, want in pairs:
            assert ser(got, itf.DYNAMIC_JOINT_STATE) == ser(want, itf.DYNAMIC_JOINT_STATE)
