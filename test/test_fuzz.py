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
Property-based fuzzing of the CLI and its loaders, a fixed and derandomized budget for CI.

For every mutated bag (metadata, sqlite rows, mcap and storage bytes), cylinder file, gains
file, study spec and flag combination: the command exits 0 with finite results, or exits 2
with exactly one error line and nothing written; never a traceback, a hang (a per-case
timeout) or memory beyond a bound (bad_inputs.outcome). EXAMPLES cases per family, about a
minute in all on two cores; `benchmarks/fuzz.py --cases N` runs the same mutations longer.
"""

from pathlib import Path
import shutil
import tempfile

from hypothesis import given, HealthCheck, settings, strategies as st
import pytest

from bad_inputs import FAMILIES, make_case, make_seeds, outcome, warm_up

#: Examples per family: the CI budget (6 families, about 0.3 s a case on the CI machine).
EXAMPLES = 30
#: A case's timeout here [s]: shorter than the issue's 20 s hang bound, to keep CI bounded.
TIMEOUT_S = 15.0


@pytest.fixture(scope='module')
def seeds():
    """Return the seeds of every family, with the CLI's compiled paths warmed up."""
    d = Path(tempfile.mkdtemp(prefix='fuzz_seeds.'))
    try:
        make_seeds(d)
        warm_up(d)
        yield d
    finally:
        shutil.rmtree(d, ignore_errors=True)


@pytest.mark.parametrize('family', FAMILIES)
def test_a_mutated_input_is_run_or_refused_in_one_line(seeds, family):
    @settings(max_examples=EXAMPLES, derandomize=True, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(rng=st.randoms(use_true_random=False))
    def case(rng):
        work = Path(tempfile.mkdtemp(prefix='fuzz_case.'))
        try:
            argv, outputs = make_case(family, rng, seeds, work)
            got = outcome(argv, work / 'out', outputs, TIMEOUT_S)
            assert got.kind == 'ok', (got, argv)
        finally:
            shutil.rmtree(work, ignore_errors=True)
    case()


def test_the_independent_mutations_seeds_are_valid_inputs(tmp_path):
    # benchmarks/fuzz.py --mutations independent starts from these: each must run as it is
    # (a removed tuned file once stopped that run before its first case)
    from independent_inputs import make_seeds as independent_seeds
    from pneumatic_servo.experiment.gains import load_gains_file
    from pneumatic_servo.model.params import load_cylinder
    seeds = independent_seeds(tmp_path / 'seeds')
    loaded = {c: load_gains_file(seeds / f'{c}.gains.yaml') for c in ('smc7', 'smci3', 'dvmpc')}
    assert {c: (g.controller, g.zoh_ms) for c, g in loaded.items()} == {
        'smc7': ('smc7', 0), 'smci3': ('smci3', 0), 'dvmpc': ('dvmpc', 5)}
    assert load_cylinder(str(seeds / 'cylinder.yaml')).name


def test_a_kept_case_copies_links_as_links_and_skips_special_files(tmp_path):
    # the odd paths of a defect's case once made the copy read /dev/zero until the disk was full
    import os
    from bad_inputs import keep_case
    work = tmp_path / 'case'
    (work / 'odd').mkdir(parents=True)
    (work / 'odd' / 'file').write_text('not a bag\n')
    os.symlink('/dev/zero', work / 'odd' / 'zero')
    os.mkfifo(work / 'odd' / 'fifo')
    kept = keep_case(work, tmp_path / 'kept')
    assert os.readlink(kept / 'odd' / 'zero') == '/dev/zero'
    assert (kept / 'odd' / 'file').read_text() == 'not a bag\n'
    assert not os.path.lexists(kept / 'odd' / 'fifo')
    # a later run's defect of the same case number replaces the earlier copy (its links
    # once stopped the independent run: 'File exists')
    (work / 'odd' / 'file').write_text('another\n')
    assert keep_case(work, tmp_path / 'kept') == kept
    assert (kept / 'odd' / 'file').read_text() == 'another\n'


def test_a_field_edit_of_a_message_an_earlier_edit_broke_leaves_it_as_it_is():
    # an edit of the topic's type to Float64 before it stopped the independent run (seed 11)
    import random
    from independent_inputs import _field_edit
    raw = b'\x00\x01\x00\x00\x07'
    assert _field_edit(random.Random(1), 'std_msgs/msg/Float64', raw) == raw
