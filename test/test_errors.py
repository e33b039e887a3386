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
The fuzzer's findings (issue 18), each through the real CLI: one line, exit 2, nothing written.

Each case runs `pneumatic-servo` in a forked child with a timeout and a memory bound
(bad_inputs.outcome), so that a regression shows as the defect it is (a hang, a traceback),
not as a stuck test run.
"""

import os
from pathlib import Path
import struct

import pytest

from bad_inputs import alias_bomb, cylinder_doc, outcome, seed_bag, sqlite_exec, \
    storage_file, write_doc

from pneumatic_servo.errors import ConfigError
from pneumatic_servo.resources import config_path, MAX_YAML_DEPTH, parse_yaml


@pytest.fixture(scope='module')
def seeds(tmp_path_factory):
    """Return a directory holding a good sqlite3 bag and a good mcap bag."""
    d = tmp_path_factory.mktemp('seeds')
    seed_bag(d, 'bag')
    seed_bag(d, 'mbag', storage='mcap')
    return d


def _copy(seeds, tmp_path, name='bag', to=None):
    import shutil
    return Path(shutil.copytree(seeds / name, tmp_path / (to or name)))


def refused(argv, cwd, *fragments, outputs=()):
    """Assert the call is refused in one line holding every fragment; return the line."""
    got = outcome([str(a) for a in argv], cwd, outputs)
    assert (got.kind, got.code) == ('ok', 2), got
    for fragment in fragments:
        assert str(fragment) in got.error, got.error
    return got.error


def _metadata(bag: Path, text: str) -> None:
    (bag / 'metadata.yaml').write_text(text, encoding='utf-8')


# -- bags ------------------------------------------------------------------------------------

def _rows(bag, n_keep=None, dup=False):
    """Rewrite a sqlite bag's sample messages: keep the first n, or duplicate the second."""
    topic = '(SELECT id FROM topics WHERE name = "/pneumatic_servo/sample")'
    if n_keep is not None:
        sqlite_exec(bag, f'DELETE FROM messages WHERE topic_id = {topic} AND id NOT IN '
                         f'(SELECT id FROM messages WHERE topic_id = {topic} ORDER BY id '
                         f'LIMIT {n_keep})')
    if dup:
        sqlite_exec(bag, f'INSERT INTO messages (topic_id, timestamp, data) SELECT topic_id, '
                         f'timestamp, data FROM messages WHERE topic_id = {topic} ORDER BY id '
                         f'LIMIT 1')


def test_1_one_sample_or_a_duplicated_stamp_is_named_and_the_good_bags_still_score(
        seeds, tmp_path):
    one = _copy(seeds, tmp_path)
    _rows(one, n_keep=1)
    refused(['evaluate', one], tmp_path, one, 'at least 2')
    dup = _copy(seeds, tmp_path, to='dup')
    _rows(dup, dup=True)
    good = _copy(seeds, tmp_path, 'mbag')
    got = outcome(['evaluate', str(dup), str(good), '--json'], tmp_path)
    assert (got.kind, got.code) == ('ok', 2), got   # one line: the bad bag's
    assert str(dup) in got.error and 'out of order' in got.error, got
    twice, _ = _run_with(tmp_path, 'twice', 4, t=0.003)
    refused(['evaluate', twice], tmp_path, twice, 'sample stamp t = 0.003 s appears twice')


def test_1_the_good_bags_after_a_bad_one_are_scored(seeds, tmp_path, capsys):
    from pneumatic_servo.experiment import cli
    bad = _copy(seeds, tmp_path)
    _rows(bad, n_keep=1)
    assert cli.main(['evaluate', str(bad), str(seeds / 'mbag'), '--json']) == 2
    out, err = capsys.readouterr()
    assert len(out.splitlines()) == 1 and str(seeds / 'mbag') in out
    assert len(err.splitlines()) == 1 and str(bad) in err


def test_2_a_topic_listed_without_messages(seeds, tmp_path):
    bag = _copy(seeds, tmp_path)
    sqlite_exec(bag, 'DELETE FROM messages WHERE topic_id = (SELECT id FROM topics WHERE '
                     'name = "/pneumatic_servo/reference")')
    refused(['evaluate', bag], tmp_path, bag, '0 sample(s)')
    refused(['validate', 'hfc', bag], tmp_path, bag)


def test_3_deeply_nested_metadata(seeds, tmp_path):
    bag = _copy(seeds, tmp_path)
    _metadata(bag, 'rosbag2_bagfile_information: ' + '[' * 2000 + ']' * 2000 + '\n')
    refused(['evaluate', bag], tmp_path, 'metadata.yaml', 'nest', 'line 1')


def test_4_an_alias_bomb_in_metadata(seeds, tmp_path):
    bag = _copy(seeds, tmp_path)
    text = (bag / 'metadata.yaml').read_text(encoding='utf-8')
    _metadata(bag, alias_bomb() + text.replace('relative_file_paths:\n  - bag.db3',
                                               'relative_file_paths: *a8'))
    refused(['evaluate', bag], tmp_path, 'metadata.yaml', 'expands to more than')


def _run_with(tmp_path, name, k, **values):
    """Write a short simulated run whose sample k has `values` (y, pa, ...) as a bag."""
    from dataclasses import replace
    from pneumatic_servo.experiment.runner import RunConfig, simulate
    from pneumatic_servo.wire.bag import write_run
    run = simulate(RunConfig(controller='smc3', trajectory='sine',
                             trajectory_params={'duration': 0.1})).run
    run.samples[k] = replace(run.samples[k], **values)
    return write_run(tmp_path / name, run), run.samples[k].t


def test_5_a_position_far_beyond_the_stroke_is_refused_with_its_stamp(tmp_path):
    bag, t = _run_with(tmp_path, 'y', 5, y=1e300)
    line = refused(['evaluate', bag, '--json'], tmp_path, bag, 'position 1e+300 m',
                   f't = {t:.9g} s', 'the hfc cylinder')
    assert 'Infinity' not in line
    near, _ = _run_with(tmp_path, 'near', 5, y=0.0204 + 0.6 + 0.02)   # 20 mm beyond y_b0
    refused(['validate', 'hfc', near], tmp_path, near, 'position 0.6404 m', '0.630372] m')


def test_a_recorded_frame_outside_the_cylinders_positions_is_refused(tmp_path):
    """A bag's y_a0_m must lie where its cylinder can read: else validate would shift by it."""
    from pneumatic_servo.experiment.runner import RunConfig, simulate
    from pneumatic_servo.wire.bag import write_run
    run = simulate(RunConfig(controller='smc3', trajectory='sine',
                             trajectory_params={'duration': 0.1})).run
    bag = write_run(tmp_path / 'far', run, frame=5.0)
    refused(['validate', 'hfc', bag], tmp_path, bag, 'y_a0_m = 5 m', 'outside')
    ok = write_run(tmp_path / 'ok', run, frame=0.0204)
    assert outcome(['validate', 'hfc', str(ok)], tmp_path, ()).code == 0


def test_5_a_pressure_outside_twice_the_supply(tmp_path):
    bag, _ = _run_with(tmp_path, 'p', 3, pa=5e6)
    refused(['evaluate', bag], tmp_path, 'pressure 5e+06 Pa', '[0, 1.2e+06] Pa')


def test_6_a_corrupt_sqlite_schema_is_one_line(seeds, tmp_path):
    bag = _copy(seeds, tmp_path)
    sqlite_exec(bag, 'PRAGMA writable_schema = ON',
                "UPDATE sqlite_master SET sql = 'CREATE TABLE topics(\nid INTEGER,\n bad bad "
                "bad(' WHERE name = 'topics'")
    for command in (['evaluate', bag], ['validate', 'hfc', bag]):
        refused(command, tmp_path, bag)


def test_7_a_truncated_message_in_validate_and_identify(seeds, tmp_path):
    bag = _copy(seeds, tmp_path)
    sqlite_exec(bag, 'UPDATE messages SET data = substr(data, 1, 30) WHERE id = (SELECT id '
                     'FROM messages WHERE topic_id = (SELECT id FROM topics WHERE name = '
                     '"/pneumatic_servo/sample") LIMIT 1 OFFSET 3)')
    refused(['evaluate', bag], tmp_path, bag, 'corrupt')
    refused(['validate', 'hfc', bag], tmp_path, bag, 'corrupt')
    out = tmp_path / 'id.yaml'
    refused(['identify', bag, '--base', 'hfc', '--out', out], tmp_path, bag, 'corrupt',
            outputs=[out])


def test_8_a_fifo_storage_file_is_refused_not_read(seeds, tmp_path):
    bag = _copy(seeds, tmp_path)
    file = storage_file(bag)
    file.unlink()
    os.mkfifo(file)
    for command in (['evaluate', bag], ['validate', 'hfc', bag]):
        refused(command, tmp_path, bag, 'not a regular file')
    meta = _copy(seeds, tmp_path, 'mbag')
    (meta / 'metadata.yaml').unlink()
    os.mkfifo(meta / 'metadata.yaml')
    refused(['evaluate', meta], tmp_path, 'metadata.yaml', 'not a regular file')


@pytest.mark.parametrize('name', ['bag', 'mbag'])
@pytest.mark.parametrize('mode', ['message', 'file'])
def test_a_bag_said_compressed_that_is_not_is_refused_in_one_line(seeds, tmp_path, name, mode):
    # found by benchmarks/fuzz.py --mutations independent --seed 11 (case 445): metadata
    # edited to say zstd made rosbags' decompressor raise ZstdError through evaluate/identify
    bag = _copy(seeds, tmp_path, name)
    text = (bag / 'metadata.yaml').read_text(encoding='utf-8')
    _metadata(bag, text.replace("compression_format: ''", 'compression_format: zstd').replace(
        "compression_mode: ''", f'compression_mode: {mode.upper()}'))
    for command in (['evaluate', bag], ['validate', 'hfc', bag],
                    ['identify', bag, '--base', 'hfc', '--out', tmp_path / 'id.yaml']):
        refused(command, tmp_path, bag, 'Zstandard', outputs=[tmp_path / 'id.yaml'])


@pytest.mark.parametrize('length', [2 ** 40, 2 ** 63 - 1])
def test_9_an_mcap_length_beyond_the_file_names_its_reason(seeds, tmp_path, length):
    bag = _copy(seeds, tmp_path, 'mbag')
    file = storage_file(bag)
    raw = bytearray(file.read_bytes())
    _, header = struct.unpack_from('<BQ', raw, 8)
    struct.pack_into('<Q', raw, 8 + 9 + header + 1, length)  # the first chunk's length
    file.write_bytes(bytes(raw))
    line = refused(['evaluate', bag], tmp_path, bag, 'corrupt bag', f'declares {length} bytes')
    assert line.count(str(bag)) == 1 and '()' not in line


@pytest.mark.parametrize('length', [2 ** 63 + 1, 2 ** 64 - 1])
def test_an_mcap_record_length_beyond_2_63_inside_a_chunk_is_corrupt(seeds, tmp_path, length):
    # found by benchmarks/fuzz.py --cases 10000 --seed 1, case 1507: rosbags' reader (validate,
    # identify) raised OverflowError reading the first record of a chunk
    bag = _copy(seeds, tmp_path, 'mbag')
    file = storage_file(bag)
    raw = bytearray(file.read_bytes())
    _, header = struct.unpack_from('<BQ', raw, 8)
    chunk = 8 + 9 + header
    assert raw[chunk] == 0x06  # the first record after the header is a chunk
    (compression,) = struct.unpack_from('<I', raw, chunk + 9 + 28)
    first = chunk + 9 + 28 + 4 + compression + 8  # the chunk's first record: opcode, length
    struct.pack_into('<Q', raw, first + 1, length)
    file.write_bytes(bytes(raw))
    for argv, outputs in ((['validate', 'hfc', bag], []),
                          (['identify', bag, '--base', 'hfc', '--out', tmp_path / 'i.yaml',
                            '--only', 'valves'], [tmp_path / 'i.yaml'])):
        refused(argv, tmp_path, bag, 'corrupt bag', 'beyond 2**63', outputs=outputs)


def test_9_a_corrupt_message_is_named_once(seeds, tmp_path):
    import sqlite3
    bag = _copy(seeds, tmp_path)
    con = sqlite3.connect(storage_file(bag))
    for rid, data in con.execute('SELECT id, data FROM messages').fetchall():
        con.execute('UPDATE messages SET data = ? WHERE id = ?',
                    (data[:12] + b'\xff' * 8 + data[20:40], rid))
    con.commit()
    con.close()
    line = refused(['evaluate', bag], tmp_path, bag, 'corrupt message')
    assert line.count(str(bag)) == 1 and 'does not follow' not in line


# -- cylinder files and flags ----------------------------------------------------------------

def _cylinder(tmp_path, edit=None, text=None, name='c.yaml'):
    path = tmp_path / name
    if text is not None:
        path.write_bytes(text if isinstance(text, bytes) else text.encode())
        return path
    doc = cylinder_doc()
    edit(doc)
    return write_doc(path, doc)


def _commands(cyl, seeds, tmp_path):
    """Every command that reads a cylinder file, with the outputs it would write."""
    return [(['simulate', '--controller', 'smc3', '--cylinder', cyl, '--bag', tmp_path / 'o'],
             [tmp_path / 'o']),
            (['excite', 'push', '--cylinder', cyl, '--bag', tmp_path / 'x'], [tmp_path / 'x']),
            (['validate', cyl, seeds / 'bag'], []),
            (['identify', seeds / 'bag', '--base', cyl, '--out', tmp_path / 'i.yaml'],
             [tmp_path / 'i.yaml'])]


def test_10_a_400_digit_integer(seeds, tmp_path):
    cyl = _cylinder(tmp_path, lambda d: d['cylinder']['mass'].update(value=10 ** 400))
    for argv, outputs in _commands(cyl, seeds, tmp_path):
        refused(argv, tmp_path, cyl, 'line', 'digits', outputs=outputs)
    refused(['simulate', '--controller', 'smc3', '--trajectory-param', f'hold={10 ** 400}',
             '--bag', tmp_path / 'o'], tmp_path, '--trajectory-param', outputs=[tmp_path / 'o'])


def test_11_a_key_that_is_a_list(seeds, tmp_path):
    cyl = _cylinder(tmp_path, text=cylinder_doc.__module__ and
                    (Path(__file__).parent.parent / 'config/hfc.yaml').read_text()
                    + '? [a, b]\n: 1\n')
    for argv, outputs in _commands(cyl, seeds, tmp_path):
        refused(argv, tmp_path, cyl, 'a key must be a string', outputs=outputs)


def test_12_invalid_utf8_names_the_file_line_and_column(seeds, tmp_path):
    cyl = _cylinder(tmp_path, text=b'name: hfc\ndescription: caf\xe9\n')
    for argv, outputs in _commands(cyl, seeds, tmp_path):
        refused(argv, tmp_path, cyl, 'not UTF-8', 'line 2, column 17', outputs=outputs)


def test_13_an_alias_bomb_in_a_cylinder_file(seeds, tmp_path):
    cyl = _cylinder(tmp_path, text=alias_bomb() + 'name: *a8\n')
    for argv, outputs in _commands(cyl, seeds, tmp_path):
        refused(argv, tmp_path, cyl, 'expands to more than', outputs=outputs)


@pytest.mark.parametrize('field', ['gas.R', 'sensors.encoder_resolution'])
def test_14_values_that_cannot_run_are_out_of_range(tmp_path, field):
    group, key = field.split('.')
    cyl = _cylinder(tmp_path, lambda d: d[group][key].update(value=5e-324))
    refused(['simulate', '--controller', 'smc3', '--cylinder', cyl, '--bag', tmp_path / 'o'],
            tmp_path, cyl, field, 'out of range', outputs=[tmp_path / 'o'])


def test_a_gain_whose_surface_cannot_be_computed_is_out_of_range(tmp_path):
    # found by benchmarks/fuzz.py --cases 10000 --seed 1, case 1311: omega = 2.4e-235 in a
    # gains file passed (0, 1e4], then SMCI's 1/omega**3 divided by zero
    import yaml
    doc = yaml.safe_load(config_path('tuned/smci7_hfc_zoh0_tuned').read_text(encoding='utf-8'))
    doc['gains']['omega']['value'] = 2.420721539930557e-235
    gains = write_doc(tmp_path / 'g.yaml', doc)
    for source in (['--gains', gains], ['--gain', 'omega=1e-200']):
        refused(['simulate', '--controller', 'smci7', *source, '--bag', tmp_path / 'o'],
                tmp_path, 'omega', 'out of range [0.1, 10000]', outputs=[tmp_path / 'o'])


@pytest.mark.parametrize('flag', ['--mass-kg=nan', '--model-mass-kg=inf', '--gain=eps=nan',
                                  '--mass-kg=5e-324'])
def test_non_finite_flags_are_refused(tmp_path, flag):
    refused(['simulate', '--controller', 'smc3', flag, '--bag', tmp_path / 'o'], tmp_path,
            'finite' if 'e-324' not in flag else 'out of range', outputs=[tmp_path / 'o'])


# -- output paths: checked before the work ---------------------------------------------------

@pytest.mark.skipif(os.geteuid() != 0 and not os.path.isdir('/proc'), reason='needs /proc')
def test_output_paths_are_checked_before_the_work(seeds, tmp_path):
    bag = seeds / 'bag'
    for argv in (['excite', 'push', '--bag', '/proc/x'],
                 ['validate', 'hfc', bag, '--figures', '/proc/x'],
                 ['identify', bag, '--base', 'hfc', '--out', '/proc/x.yaml'],
                 ['report', tmp_path / 'no.csv']):
        refused(argv, tmp_path, '/proc' if 'report' not in argv else 'does not exist')


def test_report_on_a_directory_says_so(tmp_path):
    (tmp_path / 'd').mkdir()
    refused(['report', tmp_path / 'd'], tmp_path, 'is a directory')


def test_study_and_report_outputs_are_checked_before_the_work(tmp_path):
    spec = Path(__file__).parent.parent / 'config/studies/chapter5.yaml'
    refused(['study', spec, '--table', '/proc/t.csv'], tmp_path, '--table', '/proc')
    refused(['study', spec, '--table', tmp_path / 't.csv', '--report', '/proc/r.md'],
            tmp_path, '--report', '/proc', outputs=[tmp_path / 't.csv'])
    refused(['study', spec, '--table', tmp_path / 't.csv', '--bags', '/proc/b'], tmp_path,
            '--bags', '/proc', outputs=[tmp_path / 't.csv'])
    table = tmp_path / 't.csv'
    table.write_text('run_id\nx\n', encoding='utf-8')
    refused(['report', table, '--out', '/proc/r.md'], tmp_path, '--out', '/proc')


def test_tune_checks_both_of_its_files_before_the_work(tmp_path):
    (tmp_path / 'g.params.yaml').write_text('x', encoding='utf-8')
    refused(['tune', '--controller', 'smc3', '--out', tmp_path / 'g.yaml'], tmp_path,
            'g.params.yaml', 'exists', outputs=[tmp_path / 'g.yaml'])
    refused(['tune', '--controller', 'smc3', '--out', '/proc/g.yaml'], tmp_path, '/proc')


def test_a_5_mb_metadata_line_is_refused_at_once(seeds, tmp_path):
    import time
    bag = _copy(seeds, tmp_path)
    text = (bag / 'metadata.yaml').read_text(encoding='utf-8')
    _metadata(bag, text.replace('ros_distro: rosbags', 'ros_distro: ' + 'x' * 5_000_000))
    start = time.monotonic()
    refused(['evaluate', bag], tmp_path, 'metadata.yaml', 'more than the')
    assert time.monotonic() - start < 20  # the bound of a hang; it takes milliseconds


# -- the YAML reader itself ------------------------------------------------------------------

@pytest.mark.parametrize('text, fragment', [
    (alias_bomb(), 'expands to more than'),
    ('a: *x\n', 'refers to no complete anchor'),
    ('a: ' + '[' * (MAX_YAML_DEPTH + 1) + ']' * (MAX_YAML_DEPTH + 1), 'deeper than'),
    ('1: a\n', 'a key must be a string'),
    ('a: 1\na: 2\n', 'duplicate key'),
    ('a: 2026-13-45\n', 'invalid YAML'),
    ('a: !!int abc\n', 'invalid YAML'),
    ('a: ' + '9' * 5000 + '\n', 'digits'),
    ('a: [1, 2\n', 'line'),
])
def test_the_yaml_reader_refuses_in_one_line_naming_the_file(text, fragment):
    with pytest.raises(ConfigError) as info:
        parse_yaml(text.encode(), 'f.yaml')
    message = str(info.value)
    assert message.startswith('f.yaml: ') and fragment in message and '\n' not in message


def test_aliases_within_the_bound_read_as_shared_values():
    # yaml.safe_dump writes an alias for a repeated object (a tuning file did): that reads
    doc = parse_yaml(b'a: &x [1, 2]\nb: *x\n', 'f.yaml')
    assert doc == {'a': [1, 2], 'b': [1, 2]}


def test_a_document_parsed_once_is_still_each_callers_own(tmp_path):
    # the reader parses a text once (a parameter swap re-reads the gains files): an edit of
    # what one caller got never reaches the next, and an edited file is read afresh
    from pneumatic_servo.resources import read_yaml
    path = tmp_path / 'g.yaml'
    path.write_text('smc3: {k: [1.0, 2.0]}\n', encoding='utf-8')
    first = read_yaml(path)
    first['smc3']['k'].append(3.0)
    assert read_yaml(path) == {'smc3': {'k': [1.0, 2.0]}}
    path.write_text('smc3: {k: [4.0]}\n', encoding='utf-8')
    assert read_yaml(path) == {'smc3': {'k': [4.0]}}
    path.write_text('smc3: {k: [4.0]\n', encoding='utf-8')   # an error is never cached
    with pytest.raises(ConfigError, match='g.yaml'):
        read_yaml(path)


def test_the_yaml_reader_reads_what_the_package_ships():
    root = Path(__file__).parent.parent / 'config'
    for path in sorted(root.rglob('*.yaml')):
        assert isinstance(parse_yaml(path.read_bytes(), path), dict), path


def test_a_fit_against_a_position_that_never_moves_is_na_not_inf(tmp_path, capsys):
    # found by benchmarks/fuzz.py (seed 2, case 115): validate printed -inf, --json would not
    # have been JSON
    import json
    from dataclasses import replace
    from pneumatic_servo.experiment import cli
    from pneumatic_servo.experiment.runner import RunConfig, simulate
    from pneumatic_servo.wire.bag import write_run
    run = simulate(RunConfig(controller='smc3', trajectory='sine',
                             trajectory_params={'duration': 0.1})).run
    run.samples[:] = [replace(s, y=0.3) for s in run.samples]
    bag = write_run(tmp_path / 'still', run)
    assert cli.main(['validate', 'hfc', str(bag), '--json']) == 0
    report = json.loads(capsys.readouterr().out)
    assert report['fit_y_pct'] is None
    assert cli.main(['validate', 'hfc', str(bag)]) == 0
    row = capsys.readouterr().out.splitlines()[2].split()
    assert row[1] == 'N/A' and 'inf' not in ' '.join(row)


def test_a_venting_fit_without_a_finite_standard_error_is_named_without_a_warning(tmp_path):
    # found by the independent fuzz run (seed 11, case 53): an LFC closed-loop quarter second
    # identified on the HFC base; chamber B's venting fit had no finite standard error, and its
    # product with the coefficient printed a RuntimeWarning before the (right) refusal of the leaf
    from pneumatic_servo.experiment.runner import RunConfig, simulate
    from pneumatic_servo.wire.bag import write_run
    run = simulate(RunConfig(controller='smci3', cylinder='lfc', trajectory='sine', seed=3,
                             trajectory_params={'duration': 0.25})).run
    bag = write_run(tmp_path / 'lfc_sine', run)
    got = outcome(['identify', str(bag), '--base', 'hfc', '--out', 'id.yaml'], tmp_path)
    assert (got.kind, got.code) == ('ok', 0), got
    assert (tmp_path / 'id.yaml').exists()


def test_an_excitation_of_one_sample_is_refused_before_it_runs(tmp_path):
    # found by the independent fuzz run (seed 11, case 1230): `excite push --duration-s 0.001`
    # ran one sample, then scoring it raised
    refused(['excite', 'push', '--bag', 'b', '--duration-s', '0.001'], tmp_path,
            '--duration-s = 0.001', '[0.002, 600] s', outputs=[tmp_path / 'b'])


def test_a_path_name_too_long_for_the_system_is_one_line_and_good_bags_still_score(
        seeds, tmp_path, capsys):
    # found by the independent fuzz run (seed 11, case 1790): `report <300 x>` raised OSError
    # (ENAMETOOLONG) from pathlib's checks; evaluate, validate, identify and --cylinder too
    from pneumatic_servo.experiment import cli
    long = 'x' * 300
    for argv in (['report', long], ['evaluate', long], ['validate', 'hfc', long],
                 ['identify', long, '--base', 'hfc', '--out', 'id.yaml']):
        line = refused(argv, tmp_path, 'File name too long')
        assert '(300 chars)' in line or 'cannot be read' in line, line
    refused(['simulate', '--controller', 'smc3', '--cylinder', long, '--bag', 'b'], tmp_path,
            'neither a preset (hfc, lfc) nor an existing cylinder file')
    assert cli.main(['evaluate', long, str(seeds / 'mbag'), '--json']) == 2
    out, err = capsys.readouterr()
    assert len(out.splitlines()) == 1 and str(seeds / 'mbag') in out
    assert len(err.splitlines()) == 1 and 'File name too long' in err


@pytest.mark.parametrize('value, why', [('!!bool x', "'x' is not a boolean"),
                                        ('!!timestamp smci3', "'smci3' is not a timestamp")])
def test_an_explicit_tag_on_a_scalar_of_another_kind_is_named_with_its_line(value, why):
    # found by the independent fuzz run (seed 11, case 1643): `controller: !!timestamp smci3`
    # in a gains file raised AttributeError inside PyYAML (and `!!bool x` a KeyError)
    with pytest.raises(ConfigError, match='line 2, column 13') as got:
        parse_yaml(f'# gains\ncontroller: {value}\n'.encode(), 'g.yaml')
    assert why in str(got.value) and str(got.value).startswith('g.yaml:')


def test_a_valve_fit_that_diverges_is_not_determined_without_a_warning(tmp_path):
    # found by the independent fuzz run (seed 23, case 1392): the LFC file with valve A's
    # zeta_choked at 0.029 (not 0.29) as the base of an HFC random excitation: the fit of
    # chamber A diverged and exp() of it overflowed with a RuntimeWarning
    import yaml
    from pneumatic_servo.resources import config_path
    doc = yaml.safe_load(config_path('lfc').read_text())
    doc['valves']['a']['zeta_choked']['value'] = 0.029
    base = tmp_path / 'base.yaml'
    base.write_text(yaml.safe_dump(doc))
    assert outcome(['excite', 'random', '--cylinder', 'hfc', '--duration-s', '1', '--seed', '4',
                    '--bag', 'ex'], tmp_path).code == 0
    got = outcome(['identify', 'ex', '--base', str(base), '--out', 'id.yaml', '--only',
                   'valves'], tmp_path)
    assert (got.kind, got.code) == ('ok', 0), got
    assert (tmp_path / 'id.yaml').exists()


def test_a_normal_std_of_minus_zero_is_zero():
    # found by the independent fuzz run (seed 23, case 514): `std: -0.0` passed `std >= 0`,
    # then numpy's normal refused its sign bit (ValueError: scale < 0) when the study drew
    import numpy as np
    from pneumatic_servo.studies.perturb import read_distribution
    d = read_distribution({'distribution': 'normal', 'mean': 1.0, 'std': -0.0}, 'x')
    assert d.draw(np.random.default_rng(0)) == 1.0


def test_a_newline_in_a_bags_name_stays_on_the_error_line(tmp_path):
    # found by the independent fuzz run (seed 23, case 990): `evaluate 'a<newline>b'` printed
    # its refusal on two lines
    refused(['evaluate', 'a\nb'], tmp_path, 'a b: no such bag')


def _study_table(path: Path, cells) -> Path:
    """Write a study table of the package's header and one row of `cells` (in its order)."""
    from pneumatic_servo.studies.table import COLUMNS
    path.write_text(','.join(COLUMNS) + '\n' + ','.join(cells) + '\n', encoding='utf-8')
    return path


def test_a_control_character_in_a_study_table_is_refused_before_a_figure(tmp_path):
    # found by the independent fuzz run (seed 23, case 1039): a NUL in a row's trajectory went
    # into a figure's file name (ValueError: embedded null byte) after its folder was made
    from pneumatic_servo.studies.report import _slug
    from pneumatic_servo.studies.table import COLUMNS
    cells = dict.fromkeys(COLUMNS, '')
    cells.update(trajectory='multi\x00step')
    table = _study_table(tmp_path / 't.csv', cells.values())
    refused(['report', table, '--out', tmp_path / 'r.md'], tmp_path,
            'line 2', 'trajectory holds a control character',
            outputs=[tmp_path / 'r.md', tmp_path / 'r_figures'])
    # and a figure's name never leaves its folder, two keys never share one
    assert _slug('mc', '../x', 'a/b') != _slug('mc', '..-x', 'a-b')
    assert '/' not in _slug('mc', '../x', 'a/b') and len(_slug('y' * 500)) <= 89


def test_a_study_table_number_beyond_any_run_or_an_empty_setting_is_refused(tmp_path):
    # found by the independent fuzz run (seed 37, case 527): `sse_mm = 1e308`, finite, overflowed
    # the report's figure axes (RuntimeWarning in matplotlib's tick locator)
    from pneumatic_servo.studies.table import COLUMNS
    cells = dict.fromkeys(COLUMNS, '')
    cells.update({c: '1.0' for c in COLUMNS if c.startswith('f_') or c.endswith('mass_kg')})
    cells.update(zoh_ms='5', seed='0', mc_sample='0', sse_mm='1e308')
    table = _study_table(tmp_path / 't.csv', cells.values())
    refused(['report', table, '--out', tmp_path / 'r.md'], tmp_path,
            'line 2', 'sse_mm = 1e308 is outside [-1e+09, 1e+09]',
            outputs=[tmp_path / 'r.md', tmp_path / 'r_figures'])
    # (seed 41, case 2663) a setting is never empty: an empty payload mass failed the report's
    # Monte Carlo title (TypeError formatting None)
    cells.update(sse_mm='3.0', mass_kg='')
    _study_table(table, cells.values())
    refused(['report', table, '--out', tmp_path / 'r.md'], tmp_path,
            'line 2', 'mass_kg is empty (every run has one)',
            outputs=[tmp_path / 'r.md', tmp_path / 'r_figures'])


def test_a_study_table_row_of_the_wrong_length_says_how_many_cells_it_has(tmp_path):
    # (seed 37) a short row was reported as '26 cells where the header has 26'
    from pneumatic_servo.studies.table import COLUMNS
    table = tmp_path / 't.csv'
    for cells, n in ((['x'] * 3, 3), (['x'] * (len(COLUMNS) + 2), len(COLUMNS) + 2)):
        _study_table(table, cells)
        refused(['report', table, '--out', tmp_path / 'r.md'], tmp_path,
                f'line 2 is not a row of a study table ({n} cells where the header has '
                f'{len(COLUMNS)})', outputs=[tmp_path / 'r.md'])


def test_a_study_cylinder_name_too_long_for_the_system_is_one_line(tmp_path):
    # found by the independent fuzz run (seed 23, case 1659): Path.is_file() raised OSError
    # (ENAMETOOLONG) while the spec was validated
    spec = tmp_path / 's.yaml'
    spec.write_text(f'grids: [{{controllers: smc3, cylinders: {"z" * 300}}}]\n',
                    encoding='utf-8')
    refused(['load-spec', spec], tmp_path, "cylinder = '", 'neither a preset')
    gains = tmp_path / 'g.yaml'
    text = config_path('tuned/smc7_hfc_zoh0_tuned').read_text(encoding='utf-8')
    gains.write_text(text.replace('cylinder: hfc', f'cylinder: {"z" * 300}'), encoding='utf-8')
    refused(['simulate', '--controller', 'smc7', '--gains', gains, '--bag', 'b'], tmp_path,
            'tuned_for.cylinder', 'neither a preset')
