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
The rig path in real time, through the launch files with `ros2 bag record` running.

    . /opt/ros/jazzy/setup.bash && . install/setup.bash     # an installed pneumatic_servo
    python benchmarks/realtime.py [--repeat 8] [--forms rig,sim,rig-distributed,...]

For each form (rig_sim in one process, real-time simulation in one process, and both
distributed: one process per node) and each controller (smc3 and smci7 without a hold, dvmpc
at hold 5 ms and without), it launches the graph on the thesis multistep repeated `--repeat`
times (8: 32 s), records a bag, and prints what the hardware node's loop measured (its last
/diagnostics status): loop rate, period p50/p99/max, overruns (periods over 1.5 ms) and the
share of periods under 1.5 ms, the share of samples answered within their own period, the
sample-to-command latency in the loop (hosted: read to command; distributed: sample sent to
command received), watchdog trips; and the play's metrics (the metrics node's final report in
the bag; `*`: none, the bag scored as `evaluate` scores it) beside the headless runner's for
the same scenario, with the targets' verdicts.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import tempfile
import time

from pneumatic_servo.experiment.runner import RunConfig, simulate
from pneumatic_servo.experiment.trajectories import MULTISTEP_PRESETS

CASES = (('smc3', 0), ('smci7', 0), ('dvmpc', 5), ('dvmpc', 0))
FORMS = {
    'rig': ('rig.launch.py', []),
    'sim': ('sim.launch.py', ['lockstep:=false']),
    'rig-distributed': ('rig.launch.py', ['distributed:=true']),
    'sim-distributed': ('sim.launch.py', ['lockstep:=false', 'distributed:=true']),
}


def _targets(repeat: int) -> tuple[float, ...]:
    return MULTISTEP_PRESETS['hfc'].targets * repeat


def _launch(form: str, controller: str, zoh: int, repeat: int, bag: Path, log: Path) -> int:
    file, extra = FORMS[form]
    targets = ', '.join(f'{t:g}' for t in _targets(repeat))
    cmd = ['ros2', 'launch', 'pneumatic_servo', file, f'controller:={controller}',
           f'zoh_ms:={zoh}', f'trajectory_params:={{targets: [{targets}]}}', f'bag:={bag}',
           'end_with_trajectory:=true', *extra]
    with open(log, 'w') as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True, env={**os.environ,
                                                             'PYTHONUNBUFFERED': '1'})
        try:
            return proc.wait(timeout=60 + 6 * repeat * 4)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(timeout=30)
            return -1


def _bag_figures(bag: Path) -> tuple[dict[str, str], dict[str, str], int]:
    """Return the hardware node's last loop status, the final metrics, the watchdog trips."""
    from rosbags.highlevel import AnyReader
    loop: dict[str, str] = {}
    final: dict[str, str] = {}
    trips = 0
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections
                 if c.topic in ('/diagnostics', '/pneumatic_servo/metrics')]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            for st in msg.status:
                values = {kv.key: kv.value for kv in st.values}
                if st.name in ('pneumatic_servo/daq', 'pneumatic_servo/plant') and \
                        'loop_periods' in values:
                    loop = values
                    if values.get('fault') == 'watchdog':
                        trips = 1
                if st.name == 'pneumatic_servo/metrics' and st.message.startswith('final'):
                    final = values
    return loop, final, trips


def _row(form: str, controller: str, zoh: int, loop: dict, final: dict, trips: int,
         want, bag: Path | None = None) -> str:
    f = {k: float(v) for k, v in loop.items() if _is_number(v)}
    periods = f.get('loop_periods', 0.0)
    overruns = f.get('overruns', 0.0)
    under = 1.0 - overruns / periods if periods else float('nan')
    if 'samples_sent' in f:   # distributed: the remote controller's counts
        answered = f['answered_in_period'] / f['samples_sent'] if f['samples_sent'] else 0.0
        lat = (f.get('latency_ms_p50'), f.get('latency_ms_p99'), f.get('latency_ms_max'))
    else:
        answered = 1.0 - f.get('late_updates', 0.0) / periods if periods else 0.0
        lat = (f.get('update_p50_ms'), f.get('update_p99_ms'), f.get('update_max_ms'))
    rmse = float(final.get('rmse_m', 'nan'))
    sse = float(final.get('sse_m', 'nan'))
    mark = ' '
    if not rmse == rmse and bag is not None:   # no final report: score the bag as evaluate does
        from pneumatic_servo.experiment.evaluation import score_arrays
        from pneumatic_servo.wire.bag import read_arrays
        m = score_arrays(*read_arrays(bag))
        rmse, sse, mark = m.rmse, m.sse if m.sse is not None else float('nan'), '*'
    ok_rmse = abs(rmse - want.rmse) <= 0.05 * want.rmse
    ok_sse = abs(sse - want.sse) <= 3e-4
    return (f'{form:<16} {controller:<6} {zoh:>3} | {f.get("loop_rate_hz", 0):7.1f} '
            f'{f.get("period_p50_ms", 0):5.2f} {f.get("period_p99_ms", 0):5.2f} '
            f'{f.get("period_max_ms", 0):6.2f} {overruns:6.0f} {under * 100:7.2f}% | '
            f'{answered * 100:7.2f}% {_ms(lat[0])} {_ms(lat[1])} {_ms(lat[2])} | {trips:5d} | '
            f'{rmse * 1e3:6.2f}{mark}{want.rmse * 1e3:6.2f} {"ok" if ok_rmse else "NO":>2} '
            f'{sse * 1e3:5.2f} {want.sse * 1e3:5.2f} {"ok" if ok_sse else "NO":>2} | '
            f'{loop.get("scheduling", "?")}')


def _ms(value) -> str:
    return '   n/a' if value is None else f'{value:6.3f}'


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeat', type=int, default=8, help='multistep repetitions (4 s each)')
    parser.add_argument('--forms', default=','.join(FORMS), help='comma-separated forms')
    parser.add_argument('--cases', default='all',
                        help="comma-separated controller:zoh_ms, e.g. 'smc3:0,dvmpc:5'")
    parser.add_argument('--keep', default='', help='keep bags and logs in this directory')
    args = parser.parse_args()
    if shutil.which('ros2') is None or subprocess.run(
            ['ros2', 'pkg', 'prefix', 'pneumatic_servo'], capture_output=True).returncode:
        print('benchmarks/realtime.py needs ROS 2 and an installed pneumatic_servo: source '
              '/opt/ros/<distro>/setup.bash and the install/setup.bash of a colcon build',
              file=sys.stderr)
        return 2
    cases = CASES if args.cases == 'all' else tuple(
        (c.split(':')[0], int(c.split(':')[1])) for c in args.cases.split(','))
    forms = args.forms.split(',')
    out = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix='realtime_bench_'))
    out.mkdir(parents=True, exist_ok=True)
    seconds = 4.0 * args.repeat
    print(f'{seconds:g} s per run (multistep x {args.repeat}); load average '
          f'{" ".join(f"{x:.2f}" for x in os.getloadavg())}; bags in {out}')
    print(f'{"form":<16} {"ctrl":<6} {"zoh":>3} | {"rate":>7} {"p50":>5} {"p99":>5} '
          f'{"max":>6} {"overr":>6} {"<1.5ms":>8} | {"in-prd":>8} {"lat50":>6} {"lat99":>6} '
          f'{"latmx":>6} | {"trips":>5} | {"RMSE":>6} {"runner":>6} {"":>2} {"SSE":>5} '
          f'{"runnr":>5} {"":>2} | scheduling')
    print(f'{"":<27} | {"Hz":>7} {"ms":>5} {"ms":>5} {"ms":>6} {"":>6} {"":>8} | '
          f'{"":>8} {"ms":>6} {"ms":>6} {"ms":>6} | {"":>5} | {"mm":>6} {"mm":>6} {"":>2} '
          f'{"mm":>5} {"mm":>5}')
    for controller, zoh in cases:
        want = simulate(RunConfig(controller=controller, zoh_ms=zoh, trajectory_params={
            'targets': _targets(args.repeat)})).metrics
        for form in forms:
            bag = out / f'{form}_{controller}_{zoh}'
            code = _launch(form, controller, zoh, args.repeat, bag, out / f'{bag.name}.log')
            if code != 0 or not bag.exists():
                print(f'{form:<16} {controller:<6} {zoh:>3} | launch failed ({code}); see '
                      f'{bag.name}.log')
                continue
            loop, final, trips = _bag_figures(bag)
            print(_row(form, controller, zoh, loop, final, trips, want, bag), flush=True)
            time.sleep(1.0)
    return 0


if __name__ == '__main__':
    sys.exit(main())
