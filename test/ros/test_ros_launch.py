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

"""`ros2 launch sim.launch.py` with `ros2 bag record`: its bag equals the runner's run."""

from dataclasses import replace
import os
import shutil
import signal
import subprocess

import pytest

pytest.importorskip('rclpy')

from pneumatic_servo.experiment.runner import RunConfig, simulate  # noqa: E402
from pneumatic_servo.wire.bag import read_run  # noqa: E402

pytestmark = pytest.mark.ros


def _installed() -> bool:
    if shutil.which('ros2') is None:
        return False
    done = subprocess.run(['ros2', 'pkg', 'prefix', 'pneumatic_servo'], capture_output=True,
                          text=True, timeout=60)
    return done.returncode == 0


def _launch(cmd: list[str], timeout: float) -> str:
    """Run a launch that ends by itself; return its log (fail on a timeout or an error)."""
    # a session of its own, so that a timeout can stop the nodes too, not only ros2 launch
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, 'PYTHONUNBUFFERED': '1'}, start_new_session=True)
    try:
        log, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGINT)
        log, _ = proc.communicate(timeout=30)
        pytest.fail('the launch did not end with the trajectory:\n' + log[-4000:])
    assert proc.returncode == 0, log[-4000:]
    return log


@pytest.mark.skipif(not _installed(), reason='needs ros2 and an installed pneumatic_servo')
def test_launched_graph_records_the_runners_run(tmp_path):
    bag = tmp_path / 'graph'
    # the thesis multistep's first step (1 s: a distributed lockstep graph answers a few hundred
    # samples a second on a loaded CI machine, and equality needs no more)
    step = {'targets': [0.422], 'hold': 1.0}
    cmd = ['ros2', 'launch', 'pneumatic_servo', 'sim.launch.py', 'controller:=smci7',
           'zoh_ms:=10', 'seed:=1', f'trajectory_params:={step}', f'bag:={bag}',
           'end_with_trajectory:=true']
    log = _launch(cmd, timeout=600)
    assert 'run complete: 1000 samples; 1000 answered in time, 0 missed, 0 stale' in log, \
        log[-4000:]
    got = read_run(bag)
    want = simulate(replace(RunConfig(), controller='smci7', zoh_ms=10, seed=1,
                            trajectory_params=step)).run
    assert len(got.samples) == 1000
    assert got.samples == read_run_of(want, tmp_path).samples
    assert got.commands == want.commands
    assert [(r.y, r.v, r.a) for r in got.references] == \
        [(r.y, r.v, r.a) for r in want.references]


@pytest.mark.skipif(not _installed(), reason='needs ros2 and an installed pneumatic_servo')
def test_a_params_file_value_takes_effect_when_no_argument_overrides_it(tmp_path):
    params = tmp_path / 'params.yaml'
    params.write_text(
        "/**:\n  ros__parameters:\n    trajectory_params: '{targets: [0.3], hold: 0.3}'\n"
        'plant:\n  ros__parameters: {expected_subscribers: 3, start_delay_ms: 300}\n'
        'controller:\n  ros__parameters: {controller: smc7, zoh_ms: 5}\n')
    cmd = ['ros2', 'launch', 'pneumatic_servo', 'sim.launch.py', f'params_file:={params}',
           'end_with_trajectory:=true', 'zoh_ms:=10']   # the argument beats the file's 5
    log = _launch(cmd, timeout=300)
    assert 'smc7 on hfc, zoh 10 ms' in log, log[-4000:]
    assert 'run complete: 300 samples' in log, log[-4000:]


def read_run_of(run, tmp_path):
    """Return the runner's run through a bag of its own (stamps on the same ns grid)."""
    from pneumatic_servo.wire.bag import write_run
    return read_run(write_run(tmp_path / 'runner', run))
