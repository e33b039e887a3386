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
The package's own errors: what a bad input (a file, a bag, a flag) raises, one line each.

Every command maps a failure of its inputs to an `InputError` whose message names the file (and
the field, line and column where there is one); the CLI prints it as one line, exit code 2.
Anything else that escapes is a bug, and stays visible as one.
"""


class InputError(ValueError):
    """A bad input: its message is one line naming the file and what is wrong with it."""


class ConfigError(InputError):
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
    problem = one_line(getattr(exc, 'problem', None) or exc)[:200]
    if mark is None:
        return f'{file}: invalid YAML ({problem})'
    return f'{file}: invalid YAML at line {mark.line + 1}, column {mark.column + 1} ({problem})'


def one_line(text: object) -> str:
    """Return `text` (an exception, say) on one line: sqlite's and PyYAML's texts span several."""
    return ' '.join(str(text).split())


def shown(value: object, width: int = 60) -> str:
    """Return `repr(value)`, cut to `width` characters: an error names a value, never dumps it."""
    text = repr(value)
    return text if len(text) <= width else text[:width - 3] + '...'
