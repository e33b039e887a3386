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

"""Errors shared by every loader of the package's configuration files."""


class ConfigError(ValueError):
    """
    A configuration file is missing, malformed, or holds an invalid or inconsistent value.

    The message always names the file, the field path (e.g. `valves.a.c_fill`), the offending
    value and the allowed range or choices, so that the user can fix the file without the code.
    """


def yaml_error_line(file: object, exc: Exception) -> str:
    """
    Return a YAML parser error as one line: the file, line and column, and the problem.

    PyYAML's messages span several lines (the context, a caret under the source); a user needs
    only where and what.
    """
    mark = getattr(exc, 'problem_mark', None)
    problem = getattr(exc, 'problem', None) or ' '.join(str(exc).split())
    if mark is None:
        return f'{file}: invalid YAML ({problem})'
    return f'{file}: invalid YAML at line {mark.line + 1}, column {mark.column + 1} ({problem})'
