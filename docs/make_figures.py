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
Regenerate the figures that README.md and docs/ show: `python docs/make_figures.py`.

Each figure is what `pneumatic-servo compare` draws for its setting (seeded, so the same
numbers every time), copied into docs/figures/ under the setting's name.
"""

from pathlib import Path
import shutil
import sys
import tempfile

from pneumatic_servo.experiment.cli import main

FIGURES = Path(__file__).resolve().parent / 'figures'
#: (figure file, compare's arguments): the five controllers on each cylinder's multistep at
#: the thesis' 5 ms hold, the setting with every controller's published parameters.
SETTINGS = (
    ('compare_hfc_zoh5ms.png', ['--cylinder', 'hfc', '--zoh-ms', '5']),
    ('compare_lfc_zoh5ms.png', ['--cylinder', 'lfc', '--zoh-ms', '5']),
)


def make(folder: Path = FIGURES) -> list[Path]:
    """Run each setting's comparison and copy its figure into `folder`; return the figures."""
    folder.mkdir(parents=True, exist_ok=True)
    made = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, args in SETTINGS:
            out = Path(tmp) / name.removesuffix('.png')
            if main(['compare', *args, '--out', str(out)]) != 0:
                sys.exit(f'compare {" ".join(args)} failed')
            shutil.copyfile(out / 'compare.png', folder / name)
            made.append(folder / name)
    return made


if __name__ == '__main__':
    for path in make():
        print(path)
