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

"""The excitation experiments: seeded draws, soft limits, slow pushes, end-stop schedule."""

from __future__ import annotations

import numpy as np
import pytest

from pneumatic_servo.control.excitation import load_settings, make_excitation
from pneumatic_servo.control.modes import mode_of, SMC3_MODES
from pneumatic_servo.control.registry import available_controllers, make_controller
from pneumatic_servo.errors import ConfigError
from pneumatic_servo.experiment.cli import main
from pneumatic_servo.experiment.runner import RunConfig, simulate
from pneumatic_servo.model.params import load_cylinder
from pneumatic_servo.wire.bag import FRAME_KEY, read_run


def _run(cylinder: str, kind: str, noise_seed: int = 0, duration: float = 4.0,
         **settings):
    c = load_cylinder(cylinder)
    gains = {k: float(v) for k, v in settings.items()}
    e = make_excitation(kind, c, gains)
    geo = c.geometry
    if kind == 'excite_endstop':
        duration, start = e.duration, geo.y_a0 + 0.5 * geo.stroke
    else:
        start = 0.5 * (e.low + e.high)
    return e, simulate(RunConfig(cylinder=cylinder, controller=kind, seed=noise_seed,
                                 gains=gains,
                                 trajectory='multistep',
                                 trajectory_params={'initial': start, 'targets': (start,),
                                                    'hold': duration})).run


def test_random_modes_are_seeded_held_and_uniform():
    _, a = _run('hfc', 'excite_random', band_low=0.0, band_high=1.0, seed=1)
    _, b = _run('hfc', 'excite_random', band_low=0.0, band_high=1.0, seed=1)
    _, c = _run('hfc', 'excite_random', band_low=0.0, band_high=1.0, seed=2)
    assert a.commands == b.commands and a.commands != c.commands
    modes = np.array([mode_of(SMC3_MODES, u) for u in a.commands])
    hold = 30   # the 30 ms of config/excitation.yaml at 1 kHz
    blocks = modes[:len(modes) // hold * hold].reshape(-1, hold)
    assert np.all(blocks == blocks[:, :1])          # constant inside each hold
    counts = np.bincount(blocks[:, 0], minlength=4)[1:]
    assert counts.min() > 0.25 * counts.sum()        # about a third each (133 draws)


@pytest.mark.parametrize('cylinder', ['hfc', 'lfc'])
def test_random_modes_keep_the_piston_near_the_band(cylinder):
    e, run = _run(cylinder, 'excite_random', band_low=0.45, band_high=0.55, hold=0.05)
    y = np.array([s.y for s in run.truths])
    stroke = load_cylinder(cylinder).geometry.stroke
    # the drive-back mode starts 30 ms ahead of the edge; valve delays let it overshoot a bit
    assert y.min() > e.low - 0.03 * stroke and y.max() < e.high + 0.03 * stroke
    # and the draws do push it to both edges, where the soft limits turn it back
    assert y.min() < e.low + 0.01 * stroke and y.max() > e.high - 0.01 * stroke


def test_pushes_raise_dp_slowly_and_alternate():
    _, run = _run('hfc', 'excite_push')
    phase = np.array([d['phase'] for d in run.internals])
    mode = np.array([d['mode'] for d in run.internals])
    starts = np.flatnonzero(np.diff(phase) > 0) + 1
    directions = mode[starts]
    assert len(starts) >= 4 and np.all(directions[1:] != directions[:-1])
    dp = np.array([t.pa - t.pb for t in run.truths])
    v = np.array([t.v for t in run.truths])
    # before each breakaway dP rises in several small steps (each < 20 % of the dP it breaks at)
    broke = 0
    for k in starts:
        moving = np.flatnonzero(v[k:] != 0.0)
        if not moving.size:
            continue                                 # the last push may not break away
        broke += 1
        stop = k + moving[0]
        assert stop > k + 100
        assert np.max(np.abs(np.diff(dp[k:stop:10]))) < 0.2 * abs(dp[stop])
    assert broke >= 3


def test_endstop_holds_the_piston_at_each_end_while_the_chambers_fill_and_vent():
    e, run = _run('hfc', 'excite_endstop')
    geo = load_cylinder('hfc').geometry
    phase = np.array([d['phase'] for d in run.internals])
    y = np.array([t.y for t in run.truths])
    pa = np.array([t.pa for t in run.truths])
    pb = np.array([t.pb for t in run.truths])
    n = len(e.PHASES)
    for offset, end in ((0, geo.y_b0), (n, geo.y_a0)):
        held = (phase > offset + 2) & (phase <= offset + n)   # the fill and vent phases
        assert np.all(np.abs(y[held] - end) < 1e-6)
    ps = load_cylinder('hfc').ps
    assert pa[phase == 3].max() > 0.9 * ps and pb[phase == 4].max() > 0.9 * ps
    assert len(run.samples) == round(e.duration / 1e-3)


def test_experiments_are_not_controllers_but_are_built_by_name():
    assert not any(n.startswith('excite_') for n in available_controllers())
    c = make_controller('excite_push', load_cylinder('lfc'))
    assert c.name == 'excite_push' and c.internal_names[-1] == 'held'


@pytest.mark.parametrize('kind, overrides, words', [
    ('excite_random', {'hold': 0.0}, ['hold = 0.0 s', '(0, 1]']),
    ('excite_random', {'band_low': 0.8}, ['band_low = 0.8', 'band_high']),
    ('excite_push', {'pulse_on': 0.05}, ['pulse_on = 0.05 s', 'pulse_period']),
    ('excite_endstop', {'gaps': 2.5}, ['gaps = 2.5', '[0, 1000]']),
    ('excite_endstop', {'hold': 0.1}, ["unknown setting 'hold'", 'approach']),
])
def test_bad_settings_are_refused_naming_field_value_and_range(kind, overrides, words):
    with pytest.raises(ConfigError) as info:
        load_settings(kind, overrides=overrides)
    for w in words:
        assert w in str(info.value), str(info.value)


def test_cli_excite_writes_a_bag_and_refuses_bad_input(tmp_path, capsys):
    bag = tmp_path / 'r'
    assert main(['excite', 'random', '--cylinder', 'lfc', '--duration-s', '1', '--bag',
                 str(bag)]) == 0
    run = read_run(bag)
    assert run.controller == 'excite_random' and len(run.samples) == 1000
    # the bag records the frame its positions are in, beside the run's settings (with spaces)
    assert float(run.metadata[FRAME_KEY]) == load_cylinder('lfc').geometry.y_a0
    assert run.metadata['controller'] == 'excite_random'
    assert run.metadata['trajectory_params'].startswith("{'initial': ")
    capsys.readouterr()
    for argv, word in ((['excite', 'random', '--duration-s', '0'], '--duration-s'),
                       (['excite', 'random', '--set', 'hold=-1'], 'hold'),
                       (['excite', 'endstop', '--duration-s', '2'], 'endstop'),
                       (['excite', 'push', '--cylinder', 'nope.yaml'], 'nope.yaml')):
        assert main([*argv, '--bag', str(tmp_path / 'x')]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and word in err, err
    assert not (tmp_path / 'x').exists()


class _Clock:
    """A steady clock the test advances by hand (the DAQ loop runs unpaced)."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _through_daq(rig_file, kind: str, cycles: int):
    """Run an experiment through the DAQ loop of a sim rig; return (trip, positions)."""
    from pneumatic_servo.hardware.config import load_rig
    from pneumatic_servo.hardware.rig import RigHardware
    from pneumatic_servo.hardware.sim import SimBackend
    from pneumatic_servo.signals import Reference
    cfg = load_rig(rig_file)
    clock = _Clock()
    loop = RigHardware(cfg, SimBackend(cfg, clock=clock), clock=clock)
    loop.start()
    experiment = make_controller(kind, cfg.cylinder)
    ys = []
    try:
        for _ in range(cycles):
            s = loop.read()
            ys.append(s.y)
            loop.apply(experiment.step(s, Reference(s.t, s.y)))
            if loop.trip is not None:
                break
            clock.t += cfg.dt
        trip = loop.trip
    finally:
        loop.shutdown()
    return trip, np.array(ys)


def test_on_the_rig_the_safety_supervisor_guards_the_experiments(tmp_path):
    from pneumatic_servo.resources import config_path
    trip, ys = _through_daq('rig_sim', 'excite_random', 2000)
    assert trip is None and ys.max() - ys.min() > 0.01
    # the end-stop experiment drives onto the end caps: the 25 mm soft limit stops it ...
    trip, _ = _through_daq('rig_sim', 'excite_endstop', 12_000)
    assert trip is not None and trip.fault.value == 'soft_limit'
    # ... and runs to the end with a rig config without soft limit and stall check, as the
    # README says
    text = config_path('rig_sim').read_text(encoding='utf-8')
    text = text.replace('soft_limit: {value: 0.025', 'soft_limit: {value: 0.0')
    text = text.replace('stall_force: {value: 90.0', 'stall_force: {value: 1.0e5')
    text = text.replace('cylinder: hfc', f'cylinder: {config_path("hfc")}')
    rig = tmp_path / 'rig_endstop.yaml'
    rig.write_text(text, encoding='utf-8')
    e = make_excitation('excite_endstop', load_cylinder('hfc'))
    trip, ys = _through_daq(rig, 'excite_endstop', round(e.duration / 1e-3))
    geo = load_cylinder('hfc').geometry
    assert trip is None
    assert ys.max() > geo.y_b0 - 1e-4 and ys.min() < geo.y_a0 + 1e-4


def test_the_controller_node_takes_an_experiment_and_its_settings():
    from pneumatic_servo.graph import node_params as npar
    specs = npar.controller_specs()
    defaults = {s.name: s.default for s in specs}
    assert 'excite_random' in next(s for s in specs if s.name == 'controller').choices
    assert defaults['excite_random.hold'] == 0.03
    values = dict(defaults, controller='excite_random', **{'excite_random.hold': 0.05})
    config = npar.build_controller_config(values, defaults)
    assert config.overrides() == {'hold': 0.05}
    built = make_controller('excite_random', load_cylinder('hfc'), overrides=config.overrides())
    assert built.inner.hold_steps == 50
    with pytest.raises(ConfigError, match='hold = -1.0 s is out of range'):
        npar.build_controller_config(dict(values, **{'excite_random.hold': -1.0}), defaults)
