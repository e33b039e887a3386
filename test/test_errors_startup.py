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
Start-up honesty (issue 18), the ROS-free part: a compilation is said, and a signal ends it.

The child here is a stand-in (a sleeping or failing interpreter): the real compilation takes a
minute or more; its cold and warm times are measured in the README, not asserted.
"""

import os
import signal
import sys
import threading

import pytest

from pneumatic_servo import kernels

SLOW = [sys.executable, '-c', 'import sys, time; sys.stdout.buffer.write(b"imported\\n"); '
        'sys.stdout.flush(); time.sleep(60)']


def _signal_later(signum, delay=0.5):
    timer = threading.Timer(delay, os.kill, (os.getpid(), signum))
    timer.start()
    return timer


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_a_long_compilation_is_said_and_a_signal_ends_it(signum):
    said = []
    before = signal.getsignal(signum)
    timer = _signal_later(signum, 1.0)
    with pytest.raises(kernels.Interrupted) as info:
        kernels.ensure_compiled(said.append, patience=0.2, command=SLOW)
    timer.join()
    assert said == [kernels.MESSAGE] and info.value.signum == signum
    assert 'nothing was started' in str(info.value)
    assert signal.getsignal(signum) is before   # the node's own handlers come back


def test_a_quick_load_from_the_cache_says_nothing():
    said = []
    quick = [sys.executable, '-c', 'import sys; sys.stdout.buffer.write(b"imported\\n")']
    assert kernels.ensure_compiled(said.append, patience=30.0, command=quick) is False
    assert said == []


def test_the_child_compiles_the_package_the_node_runs_from_any_working_directory(
        tmp_path, monkeypatch):
    # a decoy package in the node's working directory (a source checkout beside an install)
    (tmp_path / 'pneumatic_servo').mkdir()
    (tmp_path / 'pneumatic_servo' / '__init__.py').write_text('')
    monkeypatch.chdir(tmp_path)
    said = []
    where = tmp_path / 'where'
    report = [sys.executable, '-c', 'import pathlib, pneumatic_servo, sys; '
              f'pathlib.Path({str(where)!r}).write_text(pneumatic_servo.__file__)']
    assert kernels.ensure_compiled(said.append, command=report) is False
    assert where.read_text() == kernels.__file__.replace('kernels.py', '__init__.py')


def test_a_failed_compilation_is_logged_and_not_fatal():
    said = []
    failing = [sys.executable, '-c', 'raise SystemExit("no numba here")']
    assert kernels.ensure_compiled(said.append, command=failing) is False
    assert len(said) == 1 and 'no numba here' in said[0] and 'compiles them itself' in said[0]


def test_the_nodes_that_build_dvmpc_compile_first(monkeypatch):
    from pneumatic_servo import ros_entry
    calls = []
    monkeypatch.setattr(ros_entry.importlib.util, 'find_spec', lambda name: object())
    monkeypatch.setattr(kernels, 'ensure_compiled', lambda log: calls.append(log) or False)

    class Node:
        @staticmethod
        def main(args):
            calls.append('main')
            return 0
    monkeypatch.setattr(ros_entry.importlib, 'import_module', lambda name: Node)
    assert ros_entry.run_node('plant') == 0 and calls == ['main']
    assert ros_entry.run_node('controller') == 0 and len(calls) == 3 and calls[-1] == 'main'

    def interrupted(log):
        raise kernels.Interrupted(signal.SIGTERM)
    monkeypatch.setattr(kernels, 'ensure_compiled', interrupted)
    assert ros_entry.run_node('realtime') == 128 + signal.SIGTERM and len(calls) == 3
