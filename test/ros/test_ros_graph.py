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

"""The real nodes in lockstep over DDS: the same run as the headless runner; a runtime swap."""

from dataclasses import replace

import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.parameter import Parameter  # noqa: E402

from pneumatic_servo.experiment.runner import RunConfig, simulate  # noqa: E402
from pneumatic_servo.wire import interface as itf  # noqa: E402
from pneumatic_servo.wire.bag import MESSAGES, read_run, write_run  # noqa: E402
import ros_harness  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.usefixtures('ros_context')]


def _as_bag(tmp_path, name, run):
    """Return a run through a bag and back, as `evaluate` sees it."""
    return read_run(write_run(tmp_path / name, run))


#: The thesis multistep's first two steps (2 s, not its 4 s: the lockstep graph answers a
#: few hundred samples a second on a loaded CI machine, and equality needs no more)
TWO_STEPS = {'targets': [0.422, 0.222], 'hold': 1.0}


def test_lockstep_graph_equals_the_headless_runner(tmp_path):
    config = replace(RunConfig(), controller='smc7', zoh_ms=5, seed=2,
                     trajectory_params=TWO_STEPS)
    play = {'trajectory_params': str(TWO_STEPS)}   # the plant and the trajectory node play it
    graph = ros_harness.Graph(plant={'seed': 2, **play},
                              controller={'controller': 'smc7', 'zoh_ms': 5}, trajectory=play,
                              metrics=True)
    try:
        assert graph.run(timeout=600.0), 'the lockstep run did not finish'
        graph.drain()
        rec = graph.recorder
        remote = graph.plant.remote
        assert (remote.missed, remote.stale) == (0, 0)
        assert graph.plant.thread.scheduling == ''   # no deadline: no real-time priority
    finally:
        graph.close()
    want = simulate(config).run
    assert len(rec.samples) == len(want.samples) == 2000
    seen = [itf.decode_sample(itf.encode_sample(MESSAGES, s)) for s in want.samples]
    assert rec.samples == seen
    assert [u for _, u in rec.commands] == want.commands
    assert [(r.y, r.v, r.a) for r in rec.references] == \
        [(r.y, r.v, r.a) for r in want.references]
    assert [v for _, _, v in rec.states] == want.internals
    # and through bags: the graph's recording scores like the runner's bag
    from pneumatic_servo.record import Run
    from pneumatic_servo.experiment.evaluation import score_run
    got = Run(samples=rec.samples, commands=[u for _, u in rec.commands],
              references=rec.references)
    assert score_run(_as_bag(tmp_path, 'graph', got)) == score_run(_as_bag(tmp_path, 'ref', want))
    final = [m for m in rec.metrics if m.status[0].message.startswith('final')]
    assert final, 'the metrics node published no final report'
    values = {kv.key: kv.value for kv in final[-1].status[0].values}
    assert float(values['rmse_m']) == pytest.approx(score_run(want).rmse, rel=1e-12)


def test_runtime_swap_takes_effect_at_the_next_sample_without_a_missed_command():
    # the swap 40 ms after the first step (1 s), then 0.3 s more
    play = {'trajectory_params': str({**TWO_STEPS, 'hold': [1.0, 0.3]})}
    graph = ros_harness.Graph(plant=play, controller={'controller': 'smc3'}, trajectory=play)
    switched = []

    def maybe_switch():
        if not switched and len(graph.recorder.samples) >= 1040:
            result = graph.controller.set_parameters_atomically(
                [Parameter('controller', value='smci3'), Parameter('smci3.zeta', value=4.0)])
            assert result.successful, result.reason
            switched.append(graph.controller.core.controller.name)

    try:
        assert graph.run(timeout=600.0, every=maybe_switch)
        graph.drain()
        remote = graph.plant.remote
        states = graph.recorder.states
        core = graph.controller.core
    finally:
        graph.close()
    assert switched == ['smc3']                 # not yet: at the next sample boundary
    assert remote.missed == 0
    names = [name for _, name, _ in states]
    k = names.index('smci3')
    assert set(names[:k]) == {'smc3'} and set(names[k:]) == {'smci3'}
    sw = core.switches[-1]
    assert sw.t == pytest.approx(states[k][0]) and sw.warmup_samples == 100
    assert core.config.gains['smci3']['zeta'] == 4.0
    # bumpless: 40 ms after the 1 s step the piston moves; the estimate went on, where a
    # fresh estimator would start from rest (v = 0)
    assert abs(states[k - 1][2]['v_est']) > 0.05
    assert states[k][2]['v_est'] == pytest.approx(states[k - 1][2]['v_est'], abs=0.02)
