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

"""Cylinder files of the tests' own: a preset's file with some leaf values changed."""

from pathlib import Path
from typing import Mapping

import yaml

from pneumatic_servo.resources import config_path


def write_cylinder(directory: Path, base: str, name: str,
                   values: Mapping[str, float]) -> Path:
    """Write config/<base>.yaml as `directory`/<name>.yaml, named `name`, with {'a.b': value}."""
    doc = yaml.safe_load(config_path(base).read_text(encoding='utf-8'))
    doc['name'] = name
    for path, value in values.items():
        *parents, key = path.split('.')
        node = doc
        for part in parents:
            node = node[part]
        node[key]['value'] = value
    out = directory / f'{name}.yaml'
    out.write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')
    return out
