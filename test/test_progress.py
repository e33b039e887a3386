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

"""Progress bars: quiet off a terminal, advanced by simulated seconds, fits and bags."""

import io
import sys

import numpy as np
import pytest

from pneumatic_servo import progress
from pneumatic_servo.experiment import identification as idf
from pneumatic_servo.experiment.cli import main
from pneumatic_servo.experiment.identification import BagData
from pneumatic_servo.model.params import load_cylinder
from pneumatic_servo.record import Run
from pneumatic_servo.signals import Reference, Sample
from pneumatic_servo.wire.bag import write_run


class Terminal(io.StringIO):
    """A stream that says it is a terminal."""

    def isatty(self) -> bool:
        return True


def _feed(recorder, samples: int) -> None:
    for k in range(samples):
        recorder.record(Sample(k * 1e-3, 0.0, 1e5, 1e5, 7e5), None, (0, 0, 0, 0), {}, None)
    recorder.close()


def test_no_bar_when_stderr_is_not_a_terminal(monkeypatch):
    monkeypatch.setattr(progress, 'DELAY_S', 0.0)
    monkeypatch.setattr(progress, 'REDRAW_S', 0.0)
    stream = io.StringIO()
    _feed(progress.RunProgress(3.0, 1000, 'smc3', stream), 3000)
    assert stream.getvalue() == ''


def test_a_run_advances_one_step_per_simulated_second(monkeypatch):
    monkeypatch.setattr(progress, 'DELAY_S', 0.0)
    monkeypatch.setattr(progress, 'REDRAW_S', 0.0)
    stream = Terminal()
    bar = progress.RunProgress(3.0, 1000, 'smc3', stream)
    _feed(bar, 2999)  # two whole simulated seconds and most of the third
    text = stream.getvalue()
    assert 'smc3' in text and '2/3' in text and '3/3' not in text


def test_failures_are_counted_beside_the_bar(monkeypatch):
    monkeypatch.setattr(progress, 'DELAY_S', 0.0)
    monkeypatch.setattr(progress, 'REDRAW_S', 0.0)
    stream = Terminal()
    bar = progress.Progress(4, 'runs', stream)
    for failed in (False, True, True, False):
        bar.update(failed=failed)
    bar.close()
    assert bar.failed == 2
    assert 'failed=2' in stream.getvalue()


def _still_bag(samples: int = 200) -> BagData:
    """Return a bag whose valves never switch and whose piston rests mid-stroke."""
    base = load_cylinder('hfc')
    t = np.arange(samples) * base.dt
    y = np.full(samples, 0.5 * (base.geometry.y_a0 + base.geometry.y_b0))
    p = np.full(samples, base.gas.p0)
    return BagData('still', t, y, p, p, np.full(samples, base.ps),
                   np.zeros((samples, 4), dtype=bool), '')


def test_identify_counts_each_fit_and_closes_its_bar_on_a_refusal(monkeypatch):
    monkeypatch.setattr(progress, 'DELAY_S', 0.0)
    monkeypatch.setattr(progress, 'REDRAW_S', 0.0)
    stream = Terminal()
    monkeypatch.setattr(sys, 'stderr', stream)
    # two chamber fits (nothing flows), then the friction fit (nothing slides): refused
    with pytest.raises(idf.IdentificationError, match='nothing can be identified'):
        idf.identify([_still_bag()], load_cylinder('hfc'), progress='identify')
    text = stream.getvalue()
    assert 'identify' in text and '2/3' in text and '3/3' in text
    # off a terminal, and without a label, nothing is drawn
    quiet = io.StringIO()
    monkeypatch.setattr(sys, 'stderr', quiet)
    with pytest.raises(idf.IdentificationError):
        idf.identify([_still_bag()], load_cylinder('hfc'), progress='identify')
    assert quiet.getvalue() == ''


def test_validate_counts_its_bags(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(progress, 'DELAY_S', 0.0)
    monkeypatch.setattr(progress, 'REDRAW_S', 0.0)
    bag = _still_bag()
    run = Run(controller='', samples=[Sample(*v) for v in
                                      zip(bag.t, bag.y, bag.pa, bag.pb, bag.ps)],
              commands=[(False,) * 4] * bag.t.size,
              references=[Reference(t, y) for t, y in zip(bag.t, bag.y)])
    names = [str(write_run(tmp_path / f'still{k}', run)) for k in range(2)]
    stream = Terminal()
    monkeypatch.setattr(sys, 'stderr', stream)
    assert main(['validate', 'hfc', *names]) == 0
    assert 'validate' in stream.getvalue() and '2/2' in stream.getvalue()
    assert 'still1' in capsys.readouterr().out
