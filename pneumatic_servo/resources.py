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

"""Where the package's data files live, for colcon installs, pip installs and source trees."""

from __future__ import annotations

import os
from pathlib import Path
import sys

PACKAGE = 'pneumatic_servo'


def share_dir() -> Path:
    """
    Return the directory holding `config/` and `launch/`.

    Tries, in order: the source tree beside this module (a checkout or editable install), the
    ament index (a colcon install), then `<prefix>/share/pneumatic_servo` (a pip install).
    """
    source = Path(__file__).resolve().parent.parent
    if (source / 'config').is_dir() and (source / 'package.xml').is_file():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory(PACKAGE))
    except Exception:  # noqa: BLE001 - ament is optional; any failure means "not a colcon install"
        pass
    for prefix in (sys.prefix, os.environ.get('VIRTUAL_ENV', ''), '/usr/local', '/usr'):
        candidate = Path(prefix) / 'share' / PACKAGE
        if (candidate / 'config').is_dir():
            return candidate
    raise FileNotFoundError(
        f'cannot find the {PACKAGE} data files (config/): not a source tree, no ament index '
        f'entry and no {sys.prefix}/share/{PACKAGE}; reinstall the package')


def config_path(name: str) -> Path:
    """Return the path of `config/<name>` (name may omit the `.yaml` suffix)."""
    if not name.endswith('.yaml'):
        name += '.yaml'
    return share_dir() / 'config' / name
