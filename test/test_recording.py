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

"""Streaming recorders: bags written as the run goes, and nothing left by a failed write."""

from dataclasses import replace
import os
import sqlite3
import struct

import numpy as np
import pytest
from rosbags.rosbag2 import Writer

from pneumatic_servo.experiment import cli
from pneumatic_servo.experiment.evaluation import score_arrays, score_run, StreamingScorer
from pneumatic_servo.experiment.runner import RunConfig, simulate
from pneumatic_servo.record import Run
from pneumatic_servo.signals import Reference, Sample, Truth
from pneumatic_servo.wire import bag as wbag
from pneumatic_servo.wire import interface as itf
from pneumatic_servo.wire.bag import BagError, BagRecorder, MESSAGES, read_arrays, read_run

SHORT = RunConfig(controller='smc3', trajectory='multistep',
                  trajectory_params={'targets': (0.3, 0.25), 'hold': 1.0})


def _stream(path, config=SHORT, storage='sqlite3'):
    with BagRecorder(path, controller=config.controller, metadata=config.describe(),
                     storage=storage) as bag:
        result = simulate(config, recorders=[bag])
    return result


def _on_grid(signals):
    """Return the signals with their times on the stamps' nanosecond grid, as a bag holds them."""
    return [replace(x, t=itf.canonical_time(x.t)) for x in signals]


@pytest.fixture(scope='module')
def in_memory():
    return simulate(SHORT)


@pytest.mark.parametrize('storage', ['sqlite3', 'mcap'])
def test_a_streamed_bag_holds_the_in_memory_run_bit_for_bit(tmp_path, in_memory, storage):
    result = _stream(tmp_path / 'b', storage=storage)
    assert result.run is None and result.metrics == in_memory.metrics
    back = read_run(tmp_path / 'b')
    mem = in_memory.run
    assert back.samples == _on_grid(mem.samples) and back.commands == mem.commands
    assert back.references == _on_grid(mem.references)
    assert back.truths == _on_grid(mem.truths)
    assert back.internals == mem.internals and back.controller == 'smc3'
    # The numpy-chunked reader aligns and scores exactly as the object reader does.
    assert score_arrays(*read_arrays(tmp_path / 'b')) == score_run(back) == in_memory.metrics
    assert os.listdir(tmp_path) == ['b']


def test_the_streaming_scorer_equals_the_batch_score_on_a_hand_built_run():
    # At rest 2 mm short of a 0.3 m reference that steps to 0.2 m at 0.5 s; valve 1 toggles.
    run = Run(controller='x')
    scorer = StreamingScorer()
    for k in range(1000):
        t = k * 1e-3
        target = 0.3 if t < 0.5 else 0.2
        s = Sample(t, target - 2e-3, 2e5, 2e5, 6e5)
        r, u = Reference(t, target), (k % 2 == 0, False, False, False)
        run.record(s, r, u, {}, None)
        scorer.record(s, r, u, {}, None)
    m = scorer.metrics
    assert m == score_run(run)
    assert [s.t_step for s in m.steps] == [0.0, 0.5]
    assert m.rmse == pytest.approx(2e-3) and m.sps == pytest.approx(1000 * 999 / 1000 / 4)


def test_a_non_finite_position_is_recorded_but_not_scored():
    scorer = StreamingScorer()
    scorer.record(Sample(0.0, float('nan'), 0, 0, 0), Reference(0.0, 0.3), (False,) * 4, {},
                  None)
    with pytest.raises(ValueError, match='non-finite'):
        scorer.metrics


def test_packed_messages_are_the_type_stores_bytes():
    rng = np.random.default_rng(3)
    store = wbag.TYPESTORE
    for _ in range(20):
        t = float(rng.uniform(0, 3600))
        s = Sample(t, *rng.normal(size=4))
        tr = Truth(t, *rng.normal(size=5), tuple(rng.uniform(0, 1, 4)))
        cases = [(itf.encode_sample(MESSAGES, s), itf.sample_values(s),
                  itf.encode_sample(MESSAGES, Sample(0, 0, 0, 0, 0))),
                 (itf.encode_truth(MESSAGES, tr), itf.truth_values(tr),
                  itf.encode_truth(MESSAGES, Truth(0, 0, 0, 0, 0, 0, (0,) * 4)))]
        for msg, values, probe in cases:
            packed = wbag._Packer(probe).pack(t, values)
            assert bytes(packed) == bytes(store.serialize_cdr(msg, itf.DYNAMIC_JOINT_STATE))
        clock = wbag._Packer(itf.encode_clock(MESSAGES, 0.0), itf.CLOCK).pack(t)
        assert bytes(clock) == bytes(store.serialize_cdr(itf.encode_clock(MESSAGES, t),
                                                         itf.CLOCK))


def test_the_publishing_encoder_gives_the_serialized_messages_bytes():
    # what the publishing process hands rclpy as bytes must be what rclpy would serialize
    rng = np.random.default_rng(4)
    store, djs = wbag.TYPESTORE, itf.DYNAMIC_JOINT_STATE
    cdr = wbag.CdrEncoder()
    for k in range(30):
        t = float(rng.uniform(0, 3600))
        s = Sample(t, *rng.normal(size=4))
        ref = Reference(t, *rng.normal(size=3))
        u = tuple(bool(b) for b in rng.integers(0, 2, 4))
        # a swap: another controller, other internal names, then back
        controller, names = [('smc7', ('s', 'mode')), ('dvmpc', ('cost', 'nodes', 'held')),
                             ('smc7', ('s', 'mode'))][k % 3]
        internals = dict(zip(names, rng.normal(size=len(names))))
        want = [(cdr.sample(s), itf.encode_sample(MESSAGES, s)),
                (cdr.reference(t, ref), itf.encode_reference(MESSAGES, ref)),
                (cdr.command(t, u), itf.encode_command(MESSAGES, t, u)),
                (cdr.controller_state(t, controller, internals),
                 itf.encode_controller_state(MESSAGES, t, controller, internals))]
        for got, msg in want:
            assert isinstance(got, bytes)
            assert got == bytes(store.serialize_cdr(msg, djs))
        assert itf.decode_controller_state(store.deserialize_cdr(
            cdr.controller_state(t, controller, internals), djs))[1] == controller


def test_messages_of_another_layout_are_still_read(tmp_path):
    # Another writer's sample messages carry a frame_id: the template does not match them, so
    # they take the type store's path, and the run reads the same.
    store, djs = wbag.TYPESTORE, itf.DYNAMIC_JOINT_STATE
    with Writer(tmp_path / 'b', version=8) as w:
        conns = {name: w.add_connection('/' + name, djs, typestore=store) for name in
                 (itf.TOPIC_SAMPLE, itf.TOPIC_REFERENCE, itf.TOPIC_VALVE_COMMAND)}
        for k in range(50):
            t = k * 1e-3
            sample = itf.encode_sample(MESSAGES, Sample(t, 0.2 + 1e-4 * k, 0, 0, 0))
            if k % 2:
                sample.header.frame_id = 'rig'
            ns = itf.to_nanoseconds(t)
            w.write(conns[itf.TOPIC_SAMPLE], ns, store.serialize_cdr(sample, djs))
            w.write(conns[itf.TOPIC_REFERENCE], ns,
                    store.serialize_cdr(itf.encode_reference(MESSAGES, Reference(t, 0.3)), djs))
            w.write(conns[itf.TOPIC_VALVE_COMMAND], ns, store.serialize_cdr(
                itf.encode_command(MESSAGES, t, (k % 3 == 0, False, True, False)), djs))
    t, y, y_ref, u = read_arrays(tmp_path / 'b')
    assert np.array_equal(y, 0.2 + 1e-4 * np.arange(50))
    assert np.array_equal(t, np.array([itf.canonical_time(k * 1e-3) for k in range(50)]))
    assert u[:, 0].tolist() == [k % 3 == 0 for k in range(50)] and u[:, 2].all()
    assert score_arrays(t, y, y_ref, u) == score_run(read_run(tmp_path / 'b'))


def test_a_failed_write_leaves_nothing(tmp_path, monkeypatch, capsys):
    # Fault injection: the disk fills up after 1000 messages.
    real = Writer.write
    calls = {'n': 0}

    def full(self, *args):
        calls['n'] += 1
        if calls['n'] > 1000:
            raise sqlite3.OperationalError('database or disk is full')
        return real(self, *args)

    monkeypatch.setattr(Writer, 'write', full)
    assert cli.main(['simulate', '--controller', 'smc3', '--bag', str(tmp_path / 'b')]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f'pneumatic-servo: error: {tmp_path / "b"}: writing failed (database or '
                   f'disk is full); nothing was written')
    assert os.listdir(tmp_path) == []


def test_an_interrupted_recording_leaves_nothing(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with BagRecorder(tmp_path / 'b', controller='smc3') as bag:
            for k in range(10):
                bag.record(Sample(k * 1e-3, 0.2, 0, 0, 0), Reference(k * 1e-3, 0.3),
                           (False,) * 4, {'s': 0.0}, None)
            raise KeyboardInterrupt
    assert os.listdir(tmp_path) == []


def test_ctrl_c_during_compare_leaves_nothing(tmp_path, monkeypatch, capsys):
    done = []

    def interrupted(config, *args, **kwargs):
        if done:
            raise KeyboardInterrupt
        done.append(config)
        return simulate(SHORT)

    monkeypatch.setattr(cli, 'simulate', interrupted)
    monkeypatch.chdir(tmp_path)
    assert cli.main(['compare', '--controllers', 'smc3,smc7']) == 130
    assert 'interrupted' in capsys.readouterr().err
    assert os.listdir(tmp_path) == []


def test_concurrent_compares_get_different_directories(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    first, second, third = (tmp_path / f'.t{i}' for i in range(3))
    for d in (first, second, third):
        d.mkdir()
        (d / 'compare.png').write_bytes(b'x')
    assert cli._move_into_place(first, None, 'x') == wbag.Path('compare_x')
    # A competitor takes compare_x_1 between our check and our rename: the rename fails on
    # its non-empty directory and the next name is taken; nothing of either is lost.
    monkeypatch.setattr(cli.os.path, 'lexists',
                        lambda p: str(p) == 'compare_x')
    (tmp_path / 'compare_x_1').mkdir()
    (tmp_path / 'compare_x_1' / 'theirs').write_text('kept')
    assert cli._move_into_place(second, None, 'x') == wbag.Path('compare_x_2')
    assert (tmp_path / 'compare_x_1' / 'theirs').read_text() == 'kept'
    assert (tmp_path / 'compare_x_2' / 'compare.png').exists()


@pytest.mark.parametrize('where, words', [
    ('dangling', ['dangling symlink']),
    ('/proc/pneumatic_servo_bag', ['/proc/pneumatic_servo_bag', 'cannot write here']),
    ('file/bag', ['directory does not exist']),
])
def test_an_unwritable_destination_is_refused_before_simulating(tmp_path, monkeypatch, capsys,
                                                                where, words):
    (tmp_path / 'dangling').symlink_to(tmp_path / 'nowhere')
    (tmp_path / 'file').write_text('')
    monkeypatch.setattr(cli, 'simulate', lambda *a, **k: pytest.fail('simulated'))
    path = where if where.startswith('/') else str(tmp_path / where)
    for command in (['simulate', '--controller', 'smc3', '--bag', path],
                    ['compare', '--controllers', 'smc3', '--out', path]):
        assert cli.main(command) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and all(w in err for w in words), err
    assert sorted(os.listdir(tmp_path)) == ['dangling', 'file']


@pytest.mark.skipif(os.geteuid() == 0, reason='root writes into any directory')
def test_a_directory_without_write_permission_is_refused(tmp_path, capsys):
    locked = tmp_path / 'locked'
    locked.mkdir(mode=0o555)
    assert cli.main(['simulate', '--controller', 'smc3', '--bag', str(locked / 'b')]) == 2
    assert 'cannot write here' in capsys.readouterr().err


def test_evaluate_scores_every_good_bag_and_names_each_bad_one(tmp_path, capsys, in_memory):
    good = tmp_path / 'good'
    wbag.write_run(good, in_memory.run)
    nan_run = Run(controller='smc3', samples=[Sample(k * 1e-3, float('nan'), 0, 0, 0)
                                              for k in range(3)],
                  references=[Reference(k * 1e-3, 0.3) for k in range(3)],
                  commands=[(False,) * 4] * 3)
    wbag.write_run(tmp_path / 'nan', nan_run)
    (tmp_path / 'compare.png').write_bytes(b'\x89PNG')
    (tmp_path / 'emptydir').mkdir()
    bags = [good, tmp_path / 'nan', tmp_path / 'compare.png', tmp_path / 'emptydir', good]
    assert cli.main(['evaluate', *map(str, bags)]) == 2
    out, err = capsys.readouterr()
    rows = [line for line in out.splitlines() if line.startswith(str(good))]
    assert len(rows) == 2
    assert err.splitlines() == [
        f'pneumatic-servo: error: {tmp_path / "nan"}: sample at t = 0 s: position nan is not a '
        f'finite number',
        f'pneumatic-servo: error: {tmp_path / "compare.png"}: not a bag (a bag is a directory '
        f'with metadata.yaml)',
        f'pneumatic-servo: error: {tmp_path / "emptydir"}: not a bag (no metadata.yaml)']


def test_evaluate_says_which_step_a_cut_off_run_could_not_score(tmp_path, capsys, in_memory):
    run = in_memory.run
    n = 1500  # 0.5 s into the second 1 s step
    cut = Run(controller='smc3', samples=run.samples[:n], references=run.references[:n],
              commands=run.commands[:n])
    wbag.write_run(tmp_path / 'cut', cut)
    assert cli.main(['evaluate', str(tmp_path / 'cut')]) == 0
    out = capsys.readouterr().out
    assert (f'{tmp_path / "cut"}: step 2 incomplete, its values N/A: the run ends 0.500 s into '
            f'this step; scoring it needs 1 s') in out


def test_a_garbled_metadata_file_is_one_line_with_its_position(tmp_path, capsys, in_memory):
    wbag.write_run(tmp_path / 'b', in_memory.run)
    (tmp_path / 'b' / 'metadata.yaml').write_text('rosbag2_bagfile_information:\n'
                                                  '  version: [8\n  storage: x\n')
    assert cli.main(['evaluate', str(tmp_path / 'b')]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert f'{tmp_path / "b" / "metadata.yaml"}: invalid YAML at line 3, column 10' in err


def test_a_bad_storage_name_is_refused(tmp_path):
    with pytest.raises(BagError, match="storage = 'rosbag1' is unknown; choose one of sqlite3, "
                                       'mcap'):
        BagRecorder(tmp_path / 'b', controller='smc3', storage='rosbag1')
    assert os.listdir(tmp_path) == []


def test_an_mcap_bag_reads_with_the_mcap_libraries_alone(tmp_path, in_memory):
    # An independent reader (the mcap project's, as Foxglove's tools use), not rosbags.
    mcap_reader = pytest.importorskip('mcap.reader')
    ros2 = pytest.importorskip('mcap_ros2.decoder')
    _stream(tmp_path / 'b', storage='mcap')
    (file,) = (tmp_path / 'b').glob('*.mcap')
    with open(file, 'rb') as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[ros2.DecoderFactory()])
        summary = reader.get_summary()
        topics = {c.topic: summary.schemas[c.schema_id].name
                  for c in summary.channels.values()}
        counts = {summary.channels[i].topic: n
                  for i, n in summary.statistics.channel_message_counts.items()}
        positions = [(m.header.stamp.sec, m.header.stamp.nanosec, m.interface_values[0].values[0])
                     for _, channel, _, m in reader.iter_decoded_messages(
                         topics=['/pneumatic_servo/sample'])]
    n = len(in_memory.run.samples)
    djs = 'control_msgs/msg/DynamicJointState'
    assert topics == {'/pneumatic_servo/sample': djs, '/pneumatic_servo/valve_command': djs,
                      '/pneumatic_servo/reference': djs, '/pneumatic_servo/truth': djs,
                      '/pneumatic_servo/controller_state': djs,
                      '/pneumatic_servo/metrics': 'diagnostic_msgs/msg/DiagnosticArray',
                      '/clock': 'rosgraph_msgs/msg/Clock'}
    assert counts == {**{t: n for t in topics if t != '/pneumatic_servo/metrics'},
                      '/pneumatic_servo/metrics': 1}
    assert positions == [(*itf.stamp_parts(s.t), s.y) for s in in_memory.run.samples]


def test_the_mcap_chunk_reader_agrees_with_rosbags(tmp_path, monkeypatch, in_memory):
    wbag.write_run(tmp_path / 'b', in_memory.run, storage='mcap')
    fast = read_arrays(tmp_path / 'b')
    calls = []

    def refuse(*args):
        calls.append(args)
        return False

    monkeypatch.setattr(wbag, '_read_mcap_fast', refuse)
    slow = read_arrays(tmp_path / 'b')
    assert calls and all(np.array_equal(a, b) for a, b in zip(fast, slow, strict=True))
    # A damaged chunk is left to rosbags, which names the bag.
    monkeypatch.undo()
    (file,) = (tmp_path / 'b').glob('*.mcap')
    raw = bytearray(file.read_bytes())
    _, header = struct.unpack_from('<BQ', raw, 8)  # the header record, then the first chunk
    chunk = 8 + 9 + header
    assert raw[chunk] == 0x06
    struct.pack_into('<Q', raw, chunk + 9 + 16, 1 << 40)  # its uncompressed size
    file.write_bytes(bytes(raw))
    columns = dict(zip(('/pneumatic_servo/sample', '/pneumatic_servo/reference',
                        '/pneumatic_servo/valve_command'), wbag._columns().values(), strict=True))
    assert not wbag._read_mcap_fast(tmp_path / 'b', wbag._metadata(tmp_path / 'b'), columns)
