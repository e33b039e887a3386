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

"""Thesis 5.2.3 metrics on hand-computed synthetic runs, and the streaming tracker's equality."""

import math

import numpy as np
import pytest

from pneumatic_servo.experiment.metrics import (
    compute_metrics,
    MetricsTracker,
    RunMetrics,
    StepMetrics,
)

DT = 1e-3


def _closed(n):
    return np.zeros((n, 4), dtype=bool)


def _overshoot_error(t, e0, peak, tau):
    """
    Return a step's error: a line from e0 to `peak` over 0.1 s, then peak*exp(-(t-0.1)/tau).

    |e| beyond the target peaks at |peak| at t = 0.1 s; the error enters the 1 mm band for good
    at t = 0.1 + tau*ln(|peak|/1 mm).
    """
    ramp = e0 + (peak - e0) * t / 0.1
    return np.where(t < 0.1, ramp, peak * np.exp(-(t - 0.1) / tau))


def _single_step(e, target=0.3):
    """Return a one-step run of 1 s at 1 kHz with the step at t = 0 and the error profile e(t)."""
    t = np.arange(1000) * DT
    y = target + e(t)
    return compute_metrics(t, y, np.full_like(t, target), _closed(t.size), [(0.0, target)])


def test_rmse_of_a_constant_error_is_that_error():
    t = np.arange(500) * DT
    y_ref = 0.3 + 0.05 * np.sin(t)
    m = compute_metrics(t, y_ref + 2e-3, y_ref, _closed(t.size), [])
    assert m.rmse == pytest.approx(2e-3, rel=1e-12)
    assert (m.sps, m.steps, m.sse, m.ts, m.os) == (0.0, (), None, None, None)


def test_rmse_of_mixed_errors():
    t = np.arange(4) * DT
    e = np.array([3e-3, -4e-3, 0.0, 0.0])  # sqrt((9 + 16) / 4) mm = 2.5 mm
    m = compute_metrics(t, 0.2 + e, np.full(4, 0.2), _closed(4), [])
    assert m.rmse == pytest.approx(2.5e-3, rel=1e-12)


def test_sps_counts_changes_between_samples_per_valve_per_second():
    # 10 samples 0.1 s apart: a run of 10 periods = 1 s.
    n = 10
    t = np.arange(n) * 0.1
    cmds = np.zeros((n, 4), dtype=bool)
    cmds[3:6, 0] = True          # V1: on at k = 3, off at k = 6 -> 2 switches
    cmds[:, 1] = True            # V2: on from the first sample -> 0 (no predecessor)
    cmds[::2, 2] = True          # V3: toggles every sample -> 9 switches
    # V4 stays closed -> 0. Total 11 switches / 4 valves / 1 s.
    m = compute_metrics(t, np.zeros(n), np.zeros(n), cmds, [])
    assert m.sps == pytest.approx(11 / 4 / 1.0)
    # 0/1 integers are accepted like bools.
    assert compute_metrics(t, np.zeros(n), np.zeros(n), cmds.astype(int), []).sps == m.sps


def test_exponential_approach_without_overshoot():
    # e = -100 mm * exp(-t/0.1 s): inside 1 mm from t = 0.1*ln(100) = 0.4605 s -> sample 0.461 s.
    m = _single_step(lambda t: -0.1 * np.exp(-t / 0.1))
    (step,) = m.steps
    assert step.ts == pytest.approx(0.461, abs=1e-12)
    assert step.os == 0.0
    # ts <= 0.6 s: SSE over 0.6-1.0 s, largest at 0.6 s.
    assert step.sse == pytest.approx(0.1 * math.exp(-6.0), rel=1e-9)
    assert (m.ts, m.os, m.sse) == (step.ts, step.os, step.sse)


def test_overshoot_then_exponential_settling():
    # From -100 mm to +5 mm in 0.1 s (crossing the band on the way, which must not count),
    # then 5 mm * exp(-(t - 0.1)/0.2): in the band from 0.1 + 0.2*ln 5 = 0.42189 s -> 0.422 s.
    m = _single_step(lambda t: _overshoot_error(t, -0.1, 5e-3, 0.2))
    (step,) = m.steps
    assert step.os == pytest.approx(5e-3, rel=1e-9)
    assert step.ts == pytest.approx(0.422, abs=1e-12)
    assert step.sse == pytest.approx(5e-3 * math.exp(-0.5 / 0.2), rel=1e-9)


def test_late_settling_switches_the_sse_window_to_0_8_s():
    # tau = 0.4 s: in the band from 0.1 + 0.4*ln 5 = 0.7438 s -> ts = 0.744 s > 0.6 s, so the SSE
    # is the error at 0.8 s, 5 mm*exp(-1.75), not at 0.6 s (5 mm*exp(-1.25)).
    m = _single_step(lambda t: _overshoot_error(t, -0.1, 5e-3, 0.4))
    (step,) = m.steps
    assert step.ts == pytest.approx(0.744, abs=1e-12)
    assert step.sse == pytest.approx(5e-3 * math.exp(-0.7 / 0.4), rel=1e-9)


def test_never_settling_is_na_and_uses_the_late_window():
    # 5 mm*exp(-t/2 s) is still 3.03 mm at the end: ts N/A; SSE over 0.8-1.0 s = 5 mm*exp(-0.4).
    m = _single_step(lambda t: 5e-3 * np.exp(-t / 2.0))
    (step,) = m.steps
    assert step.ts is None and m.ts is None
    assert step.sse == pytest.approx(5e-3 * math.exp(-0.4), rel=1e-9)
    # A first step's direction comes from the first sample, 5 mm above the target: a downward
    # step that never goes below its target has no overshoot.
    assert step.os == 0.0


def test_settle_band_is_a_parameter():
    t = np.arange(1000) * DT
    y = 0.3 + 1.5e-3 * np.ones_like(t)
    args = (t, y, np.full_like(t, 0.3), _closed(t.size), [(0.0, 0.3)])
    assert compute_metrics(*args).steps[0].ts is None
    assert compute_metrics(*args, settle_band=2e-3).steps[0].ts == 0.0


def test_downward_step_overshoot_is_the_amount_below_the_target():
    # Step 0 holds 0.3 m; step 1 goes down to 0.2 m and dips to 3 mm below it.
    t = np.arange(2000) * DT
    y = np.full(t.size, 0.3)
    local = t[1000:] - 1.0
    y[1000:] = 0.2 + _overshoot_error(local, 0.1, -3e-3, 0.2)
    y_ref = np.where(t < 1.0, 0.3, 0.2)
    m = compute_metrics(t, y, y_ref, _closed(t.size), [(0.0, 0.3), (1.0, 0.2)])
    down = m.steps[1]
    assert down.os == pytest.approx(3e-3, rel=1e-9)
    assert down.ts == pytest.approx(0.1 + 0.2 * math.log(3), abs=1e-3)  # 0.3197 -> 0.320 s
    assert down.ts == pytest.approx(0.320, abs=1e-12)
    assert down.sse == pytest.approx(3e-3 * math.exp(-2.5), rel=1e-9)


def test_downward_step_approached_from_above_has_no_overshoot():
    t = np.arange(2000) * DT
    y = np.where(t < 1.0, 0.3, 0.2 + 0.1 * np.exp(-(t - 1.0) / 0.1))
    m = compute_metrics(t, y, np.where(t < 1.0, 0.3, 0.2), _closed(t.size),
                        [(0.0, 0.3), (1.0, 0.2)])
    assert m.steps[1].os == 0.0
    assert m.steps[1].ts == pytest.approx(0.461, abs=1e-12)


def _multistep_run():
    """Return the thesis multistep with a hand-designed response per step (see expected)."""
    t = np.arange(4000) * DT
    levels = [0.222, 0.422, 0.222, 0.322, 0.332]  # rest position, then the four targets
    errors = [
        lambda s: _overshoot_error(s, -0.2, 5e-3, 0.2),   # up 200 mm, OS 5 mm, ts 0.422 s
        lambda s: _overshoot_error(s, 0.2, -3e-3, 0.2),   # down 200 mm, OS 3 mm, ts 0.320 s
        lambda s: -0.1 * np.exp(-s / 0.1),                # up 100 mm, no OS, ts 0.461 s
        lambda s: _overshoot_error(s, -0.01, 5e-3, 0.4),  # up 10 mm, OS 5 mm, ts 0.744 s
    ]
    y = np.empty_like(t)
    y_ref = np.empty_like(t)
    for i, e in enumerate(errors):
        seg = slice(1000 * i, 1000 * (i + 1))
        y[seg] = levels[i + 1] + e(t[seg] - i)
        y_ref[seg] = levels[i + 1]
    steps = [(float(i), levels[i + 1]) for i in range(4)]
    return t, y, y_ref, steps


def test_multistep_per_step_values_and_averages():
    t, y, y_ref, steps = _multistep_run()
    m = compute_metrics(t, y, y_ref, _closed(t.size), steps)
    assert [s.t_step for s in m.steps] == [0.0, 1.0, 2.0, 3.0]
    assert [s.target for s in m.steps] == [0.422, 0.222, 0.322, 0.332]
    assert [s.ts for s in m.steps] == pytest.approx([0.422, 0.320, 0.461, 0.744], abs=1e-9)
    assert [s.os for s in m.steps] == pytest.approx([5e-3, 3e-3, 0.0, 5e-3], rel=1e-9)
    sse = [5e-3 * math.exp(-2.5), 3e-3 * math.exp(-2.5), 0.1 * math.exp(-6.0),
           5e-3 * math.exp(-1.75)]
    assert [s.sse for s in m.steps] == pytest.approx(sse, rel=1e-9)
    assert m.ts == pytest.approx((0.422 + 0.320 + 0.461 + 0.744) / 4, abs=1e-9)
    assert m.os == pytest.approx(13e-3 / 4, rel=1e-9)
    assert m.sse == pytest.approx(sum(sse) / 4, rel=1e-9)

    d = m.to_mm_dict()
    assert d['os_mm'] == pytest.approx(3.25) and d['ts_s'] == m.ts
    assert d['rmse_mm'] == pytest.approx(m.rmse * 1e3) and d['sps'] == 0.0
    assert d['steps'][3] == {'t_step_s': 3.0, 'target_mm': pytest.approx(332.0),
                             'sse_mm': pytest.approx(sse[3] * 1e3), 'ts_s': m.steps[3].ts,
                             'os_mm': pytest.approx(5.0), 'incomplete': ''}


def test_one_na_step_makes_that_average_na_only():
    t, y, y_ref, steps = _multistep_run()
    y[3000:] = 0.332 + 5e-3 * np.exp(-(t[3000:] - 3.0) / 2.0)  # step 4 never settles
    m = compute_metrics(t, y, y_ref, _closed(t.size), steps)
    assert m.steps[3].ts is None
    assert m.ts is None
    assert m.sse is not None and m.os is not None
    d = m.to_mm_dict()
    assert d['ts_s'] is None and d['steps'][3]['ts_s'] is None


def test_sse_window_is_clipped_to_the_steps_segment():
    # Segment 0 lasts 0.7 s: its SSE window is 0.6-0.7 s (the next step's samples excluded).
    # Segment 1 lasts 0.3 s: no sample in 0.6-1.0 s after it, so its SSE is N/A.
    t = np.arange(2000) * DT
    y = np.where(t < 0.7, 0.3 + 2e-4 * (t >= 0.65), np.where(t < 1.0 - DT / 2, 0.25, 0.3))
    y[699] = 0.3 + 4e-4
    y[700] = 0.26  # far from either target: only segment 1 may see it
    y_ref = np.where(t < 0.7, 0.3, np.where(t < 1.0 - DT / 2, 0.25, 0.3))
    m = compute_metrics(t, y, y_ref, _closed(t.size), [(0.0, 0.3), (0.7, 0.25), (1.0, 0.3)])
    assert m.steps[0].sse == pytest.approx(4e-4, rel=1e-9)
    assert m.steps[1].sse is None and m.sse is None
    assert m.steps[1].ts == pytest.approx(0.001, abs=1e-12)
    assert [s.incomplete for s in m.steps] == ['', '', '']


def test_step_between_samples_and_samples_before_the_first_step():
    t = np.arange(1300) * DT
    y = np.where(t < 0.2005, 0.1, 0.2)
    y_ref = np.where(t < 0.2005, 0.1, 0.2)
    m = compute_metrics(t, y, y_ref, _closed(t.size), [(0.2005, 0.2)])
    # The segment starts at the first sample after the step, 0.201 s: ts is 0.5 ms.
    assert m.steps[0].ts == pytest.approx(0.0005, abs=1e-12)
    assert m.rmse == 0.0


def _noisy_run(seed=1):
    t, y, y_ref, steps = _multistep_run()
    rng = np.random.default_rng(seed)
    y = y + rng.normal(0.0, 2e-4, t.size)
    cmds = rng.random((t.size, 4)) < 0.1
    return t, y, y_ref, cmds, steps


def test_tracker_gives_exactly_the_batch_metrics_and_emits_steps_on_time():
    t, y, y_ref, cmds, steps = _noisy_run()
    batch = compute_metrics(t, y, y_ref, cmds, steps)
    tracker = MetricsTracker(steps)
    emitted = {}
    for k in range(t.size):
        for step in tracker.add(t[k], y[k], y_ref[k], tuple(cmds[k])):
            emitted[k] = step
        if k in (1, 1500, 2999):
            prefix = compute_metrics(t[:k + 1], y[:k + 1], y_ref[:k + 1], cmds[:k + 1],
                                     [s for s in steps if s[0] <= t[k]])
            assert tracker.rmse == prefix.rmse and tracker.sps == prefix.sps
    # Steps 1-3 are known at the first sample of the next segment, step 4 at the end.
    assert sorted(emitted) == [1000, 2000, 3000]
    assert [emitted[k] for k in (1000, 2000, 3000)] == list(batch.steps[:3])
    final = tracker.finish()
    assert isinstance(final, RunMetrics) and isinstance(final.steps[0], StepMetrics)
    assert final == batch
    assert tracker.completed_steps == batch.steps
    assert tracker.n == 4000


def test_tracker_before_enough_samples():
    tracker = MetricsTracker([(0.0, 0.3)])
    assert tracker.rmse is None and tracker.sps is None
    tracker.add(0.0, 0.301, 0.3, (0, 0, 0, 0))
    assert tracker.rmse == pytest.approx(1e-3) and tracker.sps is None
    with pytest.raises(ValueError, match='at least 2 samples'):
        tracker.finish()


@pytest.mark.parametrize(('change', 'message'), [
    (lambda a: a.update(y=a['y'][:-1]), 'y has 9 samples but t has 10'),
    (lambda a: a.update(y_ref=a['y_ref'][:-2]), 'y_ref has 8 samples but t has 10'),
    (lambda a: a.update(t=np.array([])), 't is empty'),
    (lambda a: a.update(t=a['t'][:1], y=a['y'][:1], y_ref=a['y_ref'][:1],
                        valve_cmds=a['valve_cmds'][:1]), 't needs at least 2 samples'),
    (lambda a: a['y'].__setitem__(4, np.nan), r'y contains NaN or inf \(first at index 4\)'),
    (lambda a: a['y_ref'].__setitem__(2, np.inf), r'y_ref contains NaN or inf'),
    (lambda a: a['t'].__setitem__(5, np.nan), r't contains NaN or inf \(first at index 5\)'),
    (lambda a: a['t'].__setitem__(5, 0.0), r't must be strictly increasing \(index 5\)'),
    (lambda a: a.update(y=np.zeros((10, 2))), r'y must be 1-D, got shape \(10, 2\)'),
    (lambda a: a.update(valve_cmds=np.zeros((10, 3))),
     r'valve_cmds has shape \(10, 3\), expected \(10, 4\)'),
    (lambda a: a['valve_cmds'].__setitem__((3, 1), 2.0), 'valve_cmds must be 0/1 or bool'),
    (lambda a: a['valve_cmds'].__setitem__((3, 1), np.nan), 'NaN or other value at row 3'),
    (lambda a: a.update(steps=[(0.5, 0.3), (0.2, 0.3)]), r'steps\[1\]: t_step = 0.2 s is not'),
    (lambda a: a.update(steps=[(0.0, np.nan)]), r'steps\[0\] = .* contains NaN'),
    (lambda a: a.update(steps=[(0.0,)]), r'steps\[0\] = .* is not a \(t_step, y_target\)'),
    (lambda a: a.update(steps=[(0.0, 0.3), (5.0, 0.3)]), r'steps\[1\] at t = 5 s has no sample'),
    (lambda a: a.update(steps=[(0.0, 0.3), (0.0101, 0.3), (0.0102, 0.3)]),
     r'steps\[1\] at t = 0.0101 s has no sample'),
    (lambda a: a.update(settle_band=0.0), 'settle_band = 0.0 m must be finite and > 0'),
])
def test_bad_inputs_name_the_array(change, message):
    n = 10
    args = {'t': np.arange(n) * 0.01, 'y': np.full(n, 0.3), 'y_ref': np.full(n, 0.3),
            'valve_cmds': np.zeros((n, 4)), 'steps': [(0.0, 0.3)], 'settle_band': 1e-3}
    change(args)
    band = args.pop('settle_band')
    with pytest.raises(ValueError, match=message):
        compute_metrics(**args, settle_band=band)


def test_tracker_rejects_bad_samples_and_missing_steps():
    tracker = MetricsTracker([(0.0, 0.3), (1.0, 0.2)])
    with pytest.raises(ValueError, match='y = nan is NaN or inf'):
        tracker.add(0.0, float('nan'), 0.3, (0, 0, 0, 0))
    with pytest.raises(ValueError, match=r'valve_cmd = \(0, 0, 0\) must be 4 values'):
        tracker.add(0.0, 0.3, 0.3, (0, 0, 0))
    tracker.add(0.0, 0.3, 0.3, (0, 0, 0, 0))
    with pytest.raises(ValueError, match='t must be strictly increasing'):
        tracker.add(0.0, 0.3, 0.3, (0, 0, 0, 0))
    tracker.add(0.001, 0.3, 0.3, (1, 0, 0, 0))
    with pytest.raises(ValueError, match=r'steps\[1\] at t = 1 s has no sample'):
        tracker.finish()
    with pytest.raises(ValueError, match=r'steps\[1\]: t_step = 0 s is not after'):
        MetricsTracker([(0.0, 0.3), (0.0, 0.2)])


def test_a_run_cut_off_mid_step_flags_that_step_and_no_other():
    # The thesis multistep stopped 0.5 s into its fourth step.
    t, y, y_ref, steps = _multistep_run()
    m = compute_metrics(t[:3500], y[:3500], y_ref[:3500], _closed(3500), steps)
    full = compute_metrics(t, y, y_ref, _closed(t.size), steps)
    assert m.steps[:3] == full.steps[:3] and [s.incomplete for s in m.steps[:3]] == [''] * 3
    cut = m.steps[3]
    assert (cut.sse, cut.ts, cut.os) == (None, None, None)
    assert cut.incomplete == 'the run ends 0.500 s into this step; scoring it needs 1 s'
    assert (m.sse, m.ts, m.os) == (None, None, None)
    # A step as long as every earlier one is complete, however short (a fast square wave).
    fast = compute_metrics(t[:1000], y_ref[:1000], y_ref[:1000], _closed(1000),
                           [(0.0, 0.422), (0.5, 0.222)])
    assert [s.incomplete for s in fast.steps] == ['', '']


def test_tracker_flags_the_same_cut_off_step():
    t, y, y_ref, steps = _multistep_run()
    tracker = MetricsTracker(steps)
    for k in range(3500):
        tracker.add(t[k], y[k], y_ref[k], (False,) * 4)
    assert tracker.finish() == compute_metrics(t[:3500], y[:3500], y_ref[:3500],
                                               _closed(3500), steps)
