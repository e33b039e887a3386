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

"""Progress bars: quiet off a terminal, advanced by simulated seconds, failures counted."""

import io

from pneumatic_servo import progress
from pneumatic_servo.signals import Sample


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
