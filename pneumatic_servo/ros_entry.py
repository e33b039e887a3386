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
Entry points of the node executables: a clear message without ROS 2 instead of a traceback.

`pip install` puts `controller`, `plant`, `trajectory`, `metrics`, `daq` and `realtime` on PATH as
`pneumatic-servo`; run without a sourced ROS 2 they say so and exit 2. With ROS 2 they are the
nodes' own `main` (`ros2 run pneumatic_servo <node>`).
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from typing import Callable


#: The nodes that build the controllers (DVMPC among them) at start.
COMPILING_NODES = ('controller', 'realtime')


def run_node(name: str, args: list[str] | None = None) -> int:
    """
    Run node `name`'s main, or say that it needs ROS 2 (rclpy) and return 2.

    A node that builds the controllers first has the DVMPC kernels compiled into numba's
    cache (`kernels.ensure_compiled`): said when it takes long, ended by SIGINT or SIGTERM.
    """
    if importlib.util.find_spec('rclpy') is None:
        print(f'{name}: needs ROS 2 (rclpy); source a ROS 2 setup (e.g. '
              f'/opt/ros/jazzy/setup.bash) and use `ros2 run pneumatic_servo {name}`',
              file=sys.stderr)
        return 2
    if name in COMPILING_NODES:
        from pneumatic_servo.kernels import ensure_compiled, Interrupted
        try:
            ensure_compiled(lambda text: print(f'[{name}] {text}', file=sys.stderr,
                                               flush=True))
        except Interrupted as exc:
            print(f'[{name}] {exc}', file=sys.stderr)
            return 128 + exc.signum
    module = importlib.import_module(f'pneumatic_servo.nodes.{name}')
    return module.main(args)


def _entry(name: str) -> Callable[[], int]:
    def main() -> int:
        return run_node(name)
    main.__doc__ = f'Run the {name} node (needs ROS 2).'
    return main


controller = _entry('controller')
plant = _entry('plant')
trajectory = _entry('trajectory')
metrics = _entry('metrics')
daq = _entry('daq')
realtime = _entry('realtime')
