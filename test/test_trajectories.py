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

"""Trajectories: the thesis multistep, derivative consistency, stroke limits, random modes."""

import math
import re
from types import SimpleNamespace

import numpy as np
import pytest

from pneumatic_servo.experiment.trajectories import (
    make_trajectory,
    modes_to_commands,
    MultiSine,
    MultiStep,
    multistep_for,
    random_modes,
    SCurve,
    Sine,
    TRAJECTORIES,
)

DT = 1e-3


def test_hfc_multistep_is_the_thesis_trajectory():
    traj = make_trajectory('multistep', 'hfc')
    assert traj == multistep_for('hfc')
    assert traj.initial_position == 0.222
    assert traj.duration == 4.0
    assert traj.steps == ((0.0, 0.422), (1.0, 0.222), (2.0, 0.322), (3.0, 0.332))
    t, y, v, a = traj.sample_arrays(DT)
    assert t.size == 4000 and t[0] == 0.0 and t[-1] == pytest.approx(3.999)
    # The step at t = 0 is already active at the first sample; each level holds 1000 samples.
    for start, level in ((0, 0.422), (1000, 0.222), (2000, 0.322), (3000, 0.332)):
        assert np.all(y[start:start + 1000] == level)
    assert not v.any() and not a.any()


def test_multistep_reference_switches_exactly_at_the_step_times():
    traj = multistep_for('hfc')
    assert traj.reference(0.999).y == 0.422
    assert traj.reference(1.0).y == 0.222
    assert traj.reference(1000 * DT).y == 0.222
    assert traj.reference(2.9995).y == 0.322
    assert traj.reference(3.0).y == 0.332
    assert traj.reference(10.0).y == 0.332  # holds the last target after the end
    ref = traj.reference(1.5)
    assert (ref.t, ref.v, ref.a) == (1.5, 0.0, 0.0)
    with pytest.raises(ValueError, match='must be finite and >= 0'):
        traj.reference(-0.1)


def test_lfc_multistep_is_the_hfc_one_scaled_by_half_and_fits_300_mm():
    hfc, lfc = multistep_for('hfc'), multistep_for('lfc')
    assert lfc.initial_position == pytest.approx(hfc.initial_position * 300 / 600)
    for (t_h, y_h), (t_l, y_l) in zip(hfc.steps, lfc.steps, strict=True):
        assert t_l == t_h
        assert y_l == pytest.approx(y_h * 300 / 600)
    low, high = lfc.position_bounds()
    assert (low, high) == (0.111, 0.211)
    assert make_trajectory('multistep', 'lfc', y_min=0.02, y_max=0.32) == lfc


def test_multistep_with_one_hold_per_step():
    traj = MultiStep(0.1, (0.2, 0.15, 0.3), (0.5, 1.0, 2.0))
    assert traj.steps == ((0.0, 0.2), (0.5, 0.15), (1.5, 0.3))
    assert traj.duration == 3.5
    with pytest.raises(ValueError, match='hold has 2 values but targets has 3'):
        MultiStep(0.1, (0.2, 0.15, 0.3), (0.5, 1.0))


def test_square_is_a_step_trajectory_alternating_about_its_center():
    traj = make_trajectory('square', center=0.3, amplitude=0.05, period=2.0, duration=3.5)
    assert traj.initial_position == 0.3
    assert [s[0] for s in traj.steps] == [0.0, 1.0, 2.0, 3.0]  # last half period cut short
    assert [s[1] for s in traj.steps] == pytest.approx([0.35, 0.25, 0.35, 0.25])
    t, y, v, a = traj.sample_arrays(DT)
    assert t.size == 3500
    assert y[999] == pytest.approx(0.35) and y[1000] == pytest.approx(0.25)
    assert not v.any() and not a.any()


def _central_difference_errors(traj, dt):
    t, y, v, a = traj.sample_arrays(dt)
    dv = (y[2:] - y[:-2]) / (2 * dt)
    da = (v[2:] - v[:-2]) / (2 * dt)
    return np.max(np.abs(dv - v[1:-1])), np.max(np.abs(da - a[1:-1]))


def test_sine_velocity_and_acceleration_are_the_derivatives():
    traj = Sine(center=0.3, amplitude=0.1, frequency_hz=2.0, duration=2.0)
    w = 2 * math.pi * 2.0
    dt = 1e-4
    # Central-difference error <= dt^2/6 * max|next derivative|: A w^3 for v, A w^4 for a.
    err_v, err_a = _central_difference_errors(traj, dt)
    assert err_v <= dt ** 2 / 6 * 0.1 * w ** 3 + 1e-9
    assert err_a <= dt ** 2 / 6 * 0.1 * w ** 4 + 1e-7
    ref = traj.reference(1 / 8)  # a quarter period: the crest
    assert ref.y == pytest.approx(0.4) and ref.v == pytest.approx(0.0, abs=1e-12)
    assert ref.a == pytest.approx(-0.1 * w * w)


def test_multisine_derivatives_and_seeded_phases():
    kwargs = {'center': 0.3, 'amplitudes': (0.05, 0.02), 'frequencies_hz': (0.5, 3.0),
              'duration': 2.0}
    traj = MultiSine(**kwargs, seed=7)
    assert traj == MultiSine(**kwargs, seed=7)
    assert traj.phases != MultiSine(**kwargs, seed=8).phases
    assert all(0.0 <= p < 2 * math.pi for p in traj.phases)
    given = MultiSine(**kwargs, phases=(0.0, math.pi / 2))
    assert given.initial_position == pytest.approx(0.3 + 0.02)
    dt = 1e-4
    w_max = 2 * math.pi * 3.0
    err_v, err_a = _central_difference_errors(traj, dt)
    assert err_v <= dt ** 2 / 6 * 0.07 * w_max ** 3 + 1e-9
    assert err_a <= dt ** 2 / 6 * 0.07 * w_max ** 4 + 1e-7


def test_scurve_is_consistent_and_rests_at_each_waypoint():
    waypoints = (0.2, 0.4, 0.25)
    traj = SCurve(waypoints=waypoints, move_time=0.5, dwell=0.25)
    assert traj.duration == 1.5
    assert traj.steps == ()
    dt = 1e-4
    # The quintic's jerk is at most 60*D/T^3 (at the ends of a move, where it jumps). For v
    # (smooth) the central difference errs by <= dt^2/6*max|jerk|; for a (a kink at the jump)
    # by <= dt/2*max|jerk|.
    jerk = 60 * 0.2 / 0.5 ** 3
    err_v, err_a = _central_difference_errors(traj, dt)
    assert err_v <= dt ** 2 / 6 * jerk + 1e-12
    assert err_a <= dt / 2 * jerk + 1e-9
    for k, y in enumerate(waypoints):
        ref = traj.reference(k * 0.75)
        assert ref.y == pytest.approx(y) and ref.v == pytest.approx(0.0, abs=1e-12)
        assert ref.a == pytest.approx(0.0, abs=1e-12)
    mid = traj.reference(0.25)  # middle of the first move: half way, peak speed, no accel
    assert mid.y == pytest.approx(0.3)
    assert mid.v == pytest.approx(1.875 * 0.2 / 0.5)
    assert mid.a == pytest.approx(0.0, abs=1e-12)
    assert traj.reference(5.0).y == pytest.approx(0.25)
    t, y, _, _ = traj.sample_arrays(dt)
    assert np.all(np.diff(y[:5000]) >= 0) and np.all(np.diff(y[7500:12500]) <= 0)  # monotone


def test_every_kind_builds_with_defaults_inside_each_stroke():
    for cylinder, limits in (('hfc', (0.02, 0.62)), ('lfc', (0.02, 0.32))):
        for name in TRAJECTORIES:
            traj = make_trajectory(name, cylinder, y_min=limits[0], y_max=limits[1])
            assert traj.name == name
            t, y, _, _ = traj.sample_arrays(DT)
            assert t.size == round(traj.duration / DT)
            assert limits[0] <= y.min() and y.max() <= limits[1]


def test_stroke_limits_refuse_a_trajectory_that_leaves_them():
    with pytest.raises(ValueError, match=re.escape(
            "trajectory 'sine': positions span [0.3, 0.7] m, which leaves the stroke limits "
            '[0.02, 0.62] m')):
        make_trajectory('sine', center=0.5, amplitude=0.2, y_min=0.02, y_max=0.62)
    with pytest.raises(ValueError, match='leaves the stroke limits'):
        make_trajectory('multistep', 'lfc', targets=(0.2, 0.33), y_min=0.02, y_max=0.32)
    # The initial rest position counts too, even if every target fits.
    with pytest.raises(ValueError, match=re.escape('positions span [0.01, 0.422] m')):
        make_trajectory('multistep', initial=0.01, y_min=0.02, y_max=0.62)
    with pytest.raises(ValueError, match='y_min = 0.5 m >= y_max = 0.4 m'):
        make_trajectory('multistep', y_min=0.5, y_max=0.4)


def test_stroke_limits_come_from_a_cylinder_object_with_geometry():
    lfc = SimpleNamespace(name='lfc', geometry=SimpleNamespace(y_a0=0.02, y_b0=0.32))
    assert make_trajectory('multistep', lfc) == multistep_for('lfc')
    with pytest.raises(ValueError, match=re.escape('[0.111, 0.422] m, which leaves')):
        make_trajectory('multistep', lfc, targets=(0.422,))


@pytest.mark.parametrize(('name', 'params', 'message'), [
    ('sine', {'frequency_hz': -1}, "trajectory 'sine': frequency_hz = -1 is out of range (0, 50]"),
    ('sine', {'frequency_hz': 60.0}, 'frequency_hz = 60 is out of range (0, 50]'),
    ('sine', {'amplitude': 0.0}, "trajectory 'sine': amplitude = 0 is out of range (0, 1]"),
    ('sine', {'duration': float('nan')}, "trajectory 'sine': duration = nan is not finite"),
    ('sine', {'center': 'middle'}, "trajectory 'sine': center = 'middle' is not a number"),
    ('square', {'period': 0}, "trajectory 'square': period = 0 is out of range (0, 3600]"),
    ('multisine', {'frequencies_hz': (1.0, -2.0, 3.0)},
     "trajectory 'multisine': frequencies_hz[1] = -2 is out of range (0, 50]"),
    ('multisine', {'amplitudes': (0.01,)}, 'frequencies_hz has 3 values but amplitudes has 1'),
    ('multisine', {'seed': -3}, 'seed = -3 must be an integer >= 0'),
    ('multistep', {'hold': -1.0}, "trajectory 'multistep': hold = -1 is out of range (0, 3600]"),
    ('multistep', {'targets': ()}, "trajectory 'multistep': targets needs at least 1 value"),
    ('scurve', {'waypoints': (0.3,)}, "trajectory 'scurve': waypoints needs at least 2 value"),
    ('scurve', {'dwell': -0.1}, "trajectory 'scurve': dwell = -0.1 is out of range [0, 3600]"),
    ('sine', {'freq': 1.0}, "trajectory 'sine': unknown parameter(s) freq; allowed: center"),
])
def test_bad_parameters_are_named_with_value_and_range(name, params, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        make_trajectory(name, **params)


def test_unknown_names_are_refused():
    with pytest.raises(ValueError, match="unknown trajectory 'ramp'; known: multistep, sine"):
        make_trajectory('ramp')
    with pytest.raises(ValueError, match="unknown cylinder 'xfc'; known: hfc, lfc"):
        make_trajectory('sine', 'xfc')
    with pytest.raises(ValueError, match="no multistep preset for cylinder 'xfc'"):
        multistep_for('xfc')


def test_random_modes_are_seeded_held_and_sized():
    modes = random_modes(4.0, 0.01, seed=3)
    assert modes.shape == (4000,)
    assert np.array_equal(modes, random_modes(4.0, 0.01, seed=3))
    assert not np.array_equal(modes, random_modes(4.0, 0.01, seed=4))
    blocks = modes.reshape(400, 10)
    assert np.all(blocks == blocks[:, :1])  # constant within each 10 ms hold
    assert set(np.unique(modes)) == {1, 2, 3}
    # The last hold is cut by the duration.
    assert random_modes(0.025, 0.01, seed=3).shape == (25,)
    assert set(np.unique(random_modes(1.0, 0.005, seed=0, modes=(2, 3)))) == {2, 3}


def test_random_modes_are_uniform_over_the_modes():
    # One draw per hold: 12000 draws over 3 modes, 4000 expected each. Pearson's statistic has
    # 2 degrees of freedom; a correct uniform sampler exceeds 13.82 with probability 0.001 per
    # seed, while a bias as small as (0.30, 0.35, 0.35) would give about 60.
    for seed in range(5):
        draws = random_modes(60.0, 0.005, seed=seed)[::5]
        counts = np.array([np.count_nonzero(draws == m) for m in (1, 2, 3)])
        assert counts.sum() == 12000
        chi2 = float(np.sum((counts - 4000.0) ** 2 / 4000.0))
        assert chi2 < 13.82, (seed, counts)


def test_random_modes_bad_arguments():
    with pytest.raises(ValueError, match='hold = 0.0025 s is not a multiple of dt = 0.001 s'):
        random_modes(1.0, 0.0025, seed=0)
    with pytest.raises(ValueError, match='must be distinct integers >= 1'):
        random_modes(1.0, 0.005, seed=0, modes=(1, 1))
    with pytest.raises(ValueError, match='seed = 1.5 must be an integer >= 0'):
        random_modes(1.0, 0.005, seed=1.5)
    with pytest.raises(ValueError, match=r'hold = 0 is out of range \[0.001, 3600\]'):
        random_modes(1.0, 0.0, seed=0)


def test_modes_map_to_valve_commands_through_a_given_table():
    table = {1: (False, False, False, False), 2: (True, False, False, True),
             3: (False, True, True, False)}
    commands = modes_to_commands(np.array([1, 2, 3, 2]), table)
    assert commands.dtype == bool and commands.shape == (4, 4)
    assert commands.tolist() == [[False] * 4, [True, False, False, True],
                                 [False, True, True, False], [True, False, False, True]]
    with pytest.raises(ValueError, match=r'mode\(s\) \[4\] are not in the mode table'):
        modes_to_commands(np.array([1, 4]), table)
