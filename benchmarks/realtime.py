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
    python benchmarks/realtime.py --forms rig --cases smc3:0 --soak 1800   # one long run, RSS
    python benchmarks/realtime.py --forms '' --swaps 20                    # swap latency only
    python benchmarks/realtime.py --forms rt --cases dvmpc:5 --gain solve_ahead=1   # no ROS
    python benchmarks/realtime.py --forms rig,sim --cases dvmpc:5 --gain solve_ahead=1

For each form (rig_sim and real-time simulation, each a ROS host with the loop in its real-time
process; both distributed: one process per node; `rt`: the real-time process alone with this
process as its ROS-free host, no ROS needed) and each controller (smc3 and smci7 without a hold,
dvmpc at hold 5 ms and without), it launches the graph on the thesis multistep repeated
`--repeat` times (8: 32 s), records a bag, and prints what the hardware node's loop measured
(its last /diagnostics status): loop rate, period p50/p99/max, overruns (periods over 1.5 ms)
and the share of periods under 1.5 ms, the share of samples answered within their own period,
the sample-to-command latency in the loop (hosted: read to command; distributed: sample sent to
command received), watchdog trips; and the play's metrics (the metrics node's final report in
the bag; `*`: none, the bag scored as `evaluate` scores it) beside the headless runner's for the
same scenario and settings (the form's params file's and `--gain`: the rig's DVMPC solves
ahead), with the targets' verdicts (`ok`: a sliding-mode run's RMSE and SSE the
runner's, DVMPC's within 1 % and 0.1 mm; tables made before 2026-12-22 11:40 allowed 5 % and
0.3 mm).

The machine's floor, in the same invocation: beside every run a bare reference process runs a
`Pacer` alone at the same SCHED_FIFO priority (no ROS, no controller, no hardware), and its
share of periods under 1.5 ms, its longest period and the form's shortfall against it in points
are printed on the run's row, with the floor's stalls over 5 ms beside the loop's own (`loop
stalls`: how many, the last as ms, `m` on one the floor saw at the same time: the machine's).
`--soak SECONDS`: one long run of the first form and case with the RSS of the host and of the
real-time process sampled every 10 s (growth after the first minute). `--swaps N`: a rig
run with N controller changes (smc3 <-> smc7) through the controller's set_parameters service,
each timed from the call to its answer, which comes only after the real-time process has swapped
the new controller in (so: an upper bound of the time to the new controller's first sample).
"""

from __future__ import annotations

import argparse
import gc
import json
import math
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
#: 'rt': the real-time process alone (plant), this process its ROS-free host: no ROS needed.
FORMS = {
    'rt': ('', []),
    'rig': ('rig.launch.py', []),
    'sim': ('sim.launch.py', ['lockstep:=false']),
    'rig-distributed': ('rig.launch.py', ['distributed:=true']),
    'sim-distributed': ('sim.launch.py', ['lockstep:=false', 'distributed:=true']),
}


def _targets(repeat: int) -> tuple[float, ...]:
    return MULTISTEP_PRESETS['hfc'].targets * repeat


#: The priority of the loop (config: loop_priority) that the floor process runs at.
PRIORITY = 50
#: A floor period longer than this is listed as a stall (s).
STALL_S = 5e-3


def floor(seconds: float, priority: int) -> dict:
    """Run a bare `Pacer` at 1 kHz for `seconds` (or until SIGTERM); return its figures."""
    from pneumatic_servo.loop.control_loop import OVERRUN_FACTOR, Pacer
    from pneumatic_servo.loop.recording import Histogram
    from pneumatic_servo.rt.scheduling import lock_memory, set_realtime_priority
    memory = lock_memory()
    gc.collect()
    gc.freeze()
    scheduling = set_realtime_priority(priority)
    dt = 1e-3
    pacer, hist = Pacer(dt), Histogram()
    stalls: list[tuple[float, float]] = []
    stop: list[int] = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    pacer.start()
    last = time.monotonic()
    end = last + seconds
    overruns = 0
    while last < end and not stop:
        pacer.wait()
        now = time.monotonic()
        period = now - last
        hist.add(period)
        overruns += period > OVERRUN_FACTOR * dt
        if period > STALL_S:
            stalls.append((now, period))
        last = now
    return {'periods': hist.count, 'overruns': overruns, 'p99_ms': hist.percentile(99.0) * 1e3,
            'max_ms': hist.max * 1e3, 'stalls': stalls, 'scheduling': scheduling,
            'memory': memory}


class _Floor:
    """The floor process, run beside a launch for as long as it lasts."""

    def __init__(self, seconds: float):
        self.proc = subprocess.Popen(
            [sys.executable, __file__, '--floor', f'{seconds:g}'], stdout=subprocess.PIPE,
            text=True)

    def result(self) -> dict:
        out, _ = self.proc.communicate(timeout=600)
        try:
            return json.loads(out.strip().splitlines()[-1])
        except (IndexError, ValueError):
            return {}


def _params_name(form: str) -> str:
    """Return the params file a form launches with (`rt`: the plant's, sim_params)."""
    return 'rig_params' if FORMS[form][0].startswith('rig') else 'sim_params'


def _controller_section(doc: dict, controller: str) -> dict:
    """Return (made if absent) a params file's mapping of the controller node's `controller`."""
    params = doc.setdefault('controller', {}).setdefault('ros__parameters', {})
    return params.setdefault(controller, {})


def _form_gains(form: str, controller: str, gains: dict) -> dict:
    """
    Return the controller's settings a form runs with: its params file's, then `--gain`.

    So the headless runner it is compared with runs the same settings (the rig's params file
    has DVMPC solve ahead; the offline default does not).
    """
    from pneumatic_servo.resources import config_path, read_yaml
    own = _controller_section(read_yaml(config_path(_params_name(form))), controller)
    return {**{k: float(v) if isinstance(v, (bool, int, float)) else v
               for k, v in own.items()}, **gains}


def _params_file(form: str, controller: str, gains: dict, out: Path) -> Path:
    """Write the launch file's own params file with `--gain` values for the controller node."""
    import yaml

    from pneumatic_servo.resources import config_path, read_yaml
    name = _params_name(form)
    doc = read_yaml(config_path(name))
    _controller_section(doc, controller).update(
        {k.split('.', 1)[1]: v for k, v in _gain_values(controller, gains).items()})
    path = out / f'{name}_{controller}_gains.yaml'
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')
    return path


def _command(form: str, controller: str, zoh: int, repeat: int, bag: Path,
             params_file: Path | None = None) -> list[str]:
    file, extra = FORMS[form]
    targets = ', '.join(f'{t:g}' for t in _targets(repeat))
    return ['ros2', 'launch', 'pneumatic_servo', file, f'controller:={controller}',
            f'zoh_ms:={zoh}', f'trajectory_params:={{targets: [{targets}]}}', f'bag:={bag}',
            'end_with_trajectory:=true', *extra,
            *([f'params_file:={params_file}'] if params_file else [])]


def _launch(form: str, controller: str, zoh: int, repeat: int, bag: Path, log: Path,
            during=None, params_file: Path | None = None) -> int:
    """Launch one run and wait for its end; `during(proc, log)` runs meanwhile (this thread)."""
    cmd = _command(form, controller, zoh, repeat, bag, params_file)
    with open(log, 'w') as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True, env={**os.environ,
                                                             'PYTHONUNBUFFERED': '1'})
        try:
            if during is not None:
                during(proc, log)
            return proc.wait(timeout=60 + 6 * repeat * 4)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(timeout=30)
            return -1


def _gain_values(controller: str, gains: dict) -> dict:
    """Return `--gain` values as the controller node's parameters (booleans, integers kept)."""
    from pneumatic_servo.experiment.gains import typed_gains
    from pneumatic_servo.graph.node_params import DEFAULTS
    return {f'{controller}.{name}': value for name, value in
            typed_gains(controller, DEFAULTS.cylinder, DEFAULTS.zoh_ms, gains).items()}


def _rt_alone(controller: str, zoh: int, repeat: int, samples: list | None = None,
              gains: dict | None = None) -> tuple[dict, dict, int]:
    """Run the real-time process (plant) with this process as its host; the bag's figures."""
    import numpy as np

    from pneumatic_servo.experiment.evaluation import score_arrays
    from pneumatic_servo.graph.node_params import (
        build_plant_config, build_trajectory, build_trajectory_config, controller_builder,
        controller_specs, plant_specs, trajectory_specs)
    from pneumatic_servo.graph.params import ParamSet
    from pneumatic_servo.rt.link import RtLink
    from pneumatic_servo.rt.server import Play, RtSpec
    params = f'{{targets: [{", ".join(f"{t:g}" for t in _targets(repeat))}]}}'
    specs = controller_specs()
    ctrl = ParamSet(specs, controller_builder(specs), {
        'controller': controller, 'zoh_ms': zoh, **_gain_values(controller, gains or {})}).config
    plant = ParamSet(plant_specs(), build_plant_config, {
        'lockstep': False, 'trajectory_params': params, 'loop_priority': PRIORITY}).config
    run = ParamSet(trajectory_specs(), build_trajectory_config,
                   {'trajectory_params': params}).config.run
    trajectory = build_trajectory(run)
    n = len(trajectory.sample_arrays(1e-3)[0])   # the HFC's 1 kHz
    played: list = []
    link = RtLink(RtSpec('plant', ctrl, plant=plant, play=Play(trajectory, 0, params, 1)),
                  lambda batch: played.extend((p[0].t, p[0].y, p[1].y, p[2])
                                              for p in batch if p[6]),
                  lambda exc: print(f'{type(exc).__name__}: {exc}', file=sys.stderr))
    link.start()
    try:
        if link.request('go')[0]:
            start = time.monotonic()
            end, beat = start + 60 + 2 * n * 1e-3, start
            while len(played) < n and time.monotonic() < end and link.exitcode is None:
                time.sleep(0.1)
                if samples is not None and time.monotonic() >= beat:   # every 10 s: RSS
                    beat += 10.0
                    samples.append((beat - 10.0 - start, _rss_mb(os.getpid()),
                                    _rss_mb(link.pid)))
    finally:
        final = link.stop('benchmark run over') or {'values': []}
    values = dict(final['values'])
    values['ring_dropped'] = str(link.ring.dropped)
    if not played:
        return values, {}, 0
    t, y, y_ref, u = (np.array(column) for column in zip(*played))
    m = score_arrays(t, y, y_ref, u)
    sse = m.sse if m.sse is not None else math.nan
    return values, {'rmse_m': str(m.rmse), 'sse_m': str(sse)}, 0


def _pids(log: Path) -> tuple[int | None, int | None]:
    """Return the host's and the real-time process's pids, as the launch log names them."""
    import re
    text = log.read_text(errors='replace')
    host = re.search(r'\[realtime-\d+\]: process started with pid \[(\d+)\]', text)
    rt = re.search(r'activate: the loop runs \(real-time process (\d+)\)', text)
    return (int(host.group(1)) if host else None, int(rt.group(1)) if rt else None)


def _rss_mb(pid: int | None) -> float:
    try:
        with open(f'/proc/{pid}/status') as f:
            for line in f:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) / 1024.0
    except (OSError, TypeError):
        pass
    return math.nan


def _soak_sampler(samples: list, period: float = 10.0):
    def during(proc, log: Path) -> None:
        start = time.monotonic()
        while proc.poll() is None:
            host, rt = _pids(log)
            if rt is not None:
                samples.append((time.monotonic() - start, _rss_mb(host), _rss_mb(rt)))
            time.sleep(period)
    return during


def _print_soak(samples: list) -> None:
    print('soak: RSS (MB) every 10 s: t host real-time')
    for t, host, rt in samples:
        print(f'  {t:7.0f} {host:8.1f} {rt:8.1f}')
    after = [s for s in samples if s[0] >= 60.0]
    if len(after) >= 2:
        print(f'soak: growth after the first minute: host {after[-1][1] - after[0][1]:+.1f} MB, '
              f'real-time {after[-1][2] - after[0][2]:+.1f} MB (target: under 10 MB each)')


def _swap_latencies(n: int, out: Path) -> list[float]:
    """Launch the rig, change the controller n times by service; return each call's time."""
    import rclpy
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    times: list[float] = []

    def during(proc, log: Path) -> None:
        rclpy.init()
        node = rclpy.create_node('swap_latency_bench')
        client = node.create_client(SetParameters, '/controller/set_parameters')
        try:
            if not client.wait_for_service(timeout_sec=120.0):
                return
            while _pids(log)[1] is None and proc.poll() is None:
                time.sleep(0.5)
            time.sleep(3.0)   # the loop runs, the play has started
            for i in range(n):
                name = 'smc7' if i % 2 == 0 else 'smc3'
                req = SetParameters.Request(
                    parameters=[Parameter('controller', value=name).to_parameter_msg()])
                start = time.monotonic()
                future = client.call_async(req)
                rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
                result = future.result()
                if result is not None and result.results[0].successful:
                    times.append(time.monotonic() - start)
                time.sleep(0.5)
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
            if proc.poll() is None:   # else the run ended first (its swaps are what came back)
                os.killpg(proc.pid, signal.SIGINT)

    repeat = max(2, int(math.ceil((n * 0.6 + 20.0) / 4.0)))
    _launch('rig', 'smc3', 0, repeat, out / 'swaps', out / 'swaps.log', during)
    return times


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


def _floor_text(form_under: float, fl: dict) -> str:
    if not fl.get('periods'):
        return '   floor n/a'
    under = 1.0 - fl['overruns'] / fl['periods']
    stalls = ','.join(f'{p * 1e3:.1f}' for _, p in fl['stalls'][:4])
    return (f'{under * 100:7.2f}% {fl["max_ms"]:6.2f} {(under - form_under) * 100:+6.2f} '
            f'[{stalls}]')


def _stall_text(loop: dict, fl: dict) -> str:
    """
    Return the loop's stalls over 5 ms (its status's last 16) as ms, `m` where the floor.

    `m`: the floor process had a stall overlapping it (within 1 ms, on the machine's one
    monotonic clock): the machine's, not the loop's own.
    """
    floor_stalls = [(t - p, t) for t, p in fl.get('stalls', [])]
    out = []
    for item in str(loop.get('stalls_ms_at_s', '')).split():
        ms, _, at = item.partition('@')
        end = float(at)
        begin = end - float(ms) * 1e-3
        machine = any(b - 1e-3 <= end and begin <= e + 1e-3 for b, e in floor_stalls)
        out.append(f'{float(ms):.1f}{"m" if machine else ""}')
    count = loop.get('stalls_over_5ms', '?')
    return f'{count} [{",".join(out[-6:])}]'


def _row(form: str, controller: str, zoh: int, loop: dict, final: dict, trips: int,
         want, bag: Path | None = None, fl: dict | None = None) -> str:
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
    # the bar: the sliding-mode runs identical to the runner's, DVMPC within 1 % RMSE
    # and 0.1 mm SSE (its solve ahead may be late where the runner's never is)
    rel, sse_tol = (0.01, 1e-4) if controller == 'dvmpc' else (1e-6, 1e-7)
    ok_rmse = abs(rmse - want.rmse) <= rel * want.rmse
    ok_sse = abs(sse - want.sse) <= sse_tol
    return (f'{form:<16} {controller:<6} {zoh:>3} | {f.get("loop_rate_hz", 0):7.1f} '
            f'{f.get("period_p50_ms", 0):5.2f} {f.get("period_p99_ms", 0):5.2f} '
            f'{f.get("period_max_ms", 0):6.2f} {overruns:6.0f} {under * 100:7.2f}% | '
            f'{answered * 100:7.2f}% {_ms(lat[0])} {_ms(lat[1])} {_ms(lat[2])} | {trips:5d} | '
            f'{rmse * 1e3:6.2f}{mark}{want.rmse * 1e3:6.2f} {"ok" if ok_rmse else "NO":>2} '
            f'{sse * 1e3:5.2f} {want.sse * 1e3:5.2f} {"ok" if ok_sse else "NO":>2} | '
            f'{_floor_text(under, fl or {})} | {_stall_text(loop, fl or {}):>12} | '
            f'{loop.get("scheduling", "?")}'
            + (f' | solves ahead {loop["solves_ahead"]}, late {loop["solves_ahead_late"]} '
               f'(taken stale {loop.get("solves_ahead_stale", "?")})'
               if 'solves_ahead' in loop else ''))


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
    parser.add_argument('--soak', type=float, default=0.0, metavar='SECONDS',
                        help='one long run of the first form and case, RSS sampled every 10 s')
    parser.add_argument('--swaps', type=int, default=20,
                        help='controller changes timed in a rig run (0: none)')
    parser.add_argument('--gain', action='append', default=[], metavar='NAME=VALUE',
                        help='a controller setting for every form (a launched one gets it '
                             'in a copy of its params file) and the headless runner, e.g. '
                             'solve_ahead=1 (DVMPC); repeatable')
    parser.add_argument('--floor', type=float, default=0.0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.floor:   # the floor process itself: one JSON line
        print(json.dumps(floor(args.floor, PRIORITY)))
        return 0
    forms = [f for f in args.forms.split(',') if f]
    ros = forms != ['rt']
    gains = {}
    for text in args.gain:
        name, sep, value = text.partition('=')
        try:
            gains[name] = float(value)
        except ValueError:
            sep = ''
        if not sep or not name:
            print(f'--gain {text!r}: not NAME=VALUE with a number', file=sys.stderr)
            return 2
    if ros and (shutil.which('ros2') is None or subprocess.run(
            ['ros2', 'pkg', 'prefix', 'pneumatic_servo'], capture_output=True).returncode):
        print('benchmarks/realtime.py needs ROS 2 and an installed pneumatic_servo: source '
              '/opt/ros/<distro>/setup.bash and the install/setup.bash of a colcon build '
              '(or --forms rt: the real-time process alone, no ROS)', file=sys.stderr)
        return 2
    cases = CASES if args.cases == 'all' else tuple(
        (c.split(':')[0], int(c.split(':')[1])) for c in args.cases.split(','))
    out = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix='realtime_bench_'))
    out.mkdir(parents=True, exist_ok=True)
    if args.soak:
        args.repeat = max(1, int(math.ceil(args.soak / 4.0)))
    seconds = 4.0 * args.repeat
    print(f'{seconds:g} s per run (multistep x {args.repeat}); load average '
          f'{" ".join(f"{x:.2f}" for x in os.getloadavg())}; bags in {out}')
    print(f'{"form":<16} {"ctrl":<6} {"zoh":>3} | {"rate":>7} {"p50":>5} {"p99":>5} '
          f'{"max":>6} {"overr":>6} {"<1.5ms":>8} | {"in-prd":>8} {"lat50":>6} {"lat99":>6} '
          f'{"latmx":>6} | {"trips":>5} | {"RMSE":>6} {"runner":>6} {"":>2} {"SSE":>5} '
          f'{"runnr":>5} {"":>2} | {"floor":>8} {"flmax":>6} {"short":>6} [stalls ms] | '
          f'{"loop stalls":>12} | scheduling')
    print(f'{"":<27} | {"Hz":>7} {"ms":>5} {"ms":>5} {"ms":>6} {"":>6} {"":>8} | '
          f'{"":>8} {"ms":>6} {"ms":>6} {"ms":>6} | {"":>5} | {"mm":>6} {"mm":>6} {"":>2} '
          f'{"mm":>5} {"mm":>5}    | {"<1.5ms":>8} {"ms":>6} {"pts":>6}')
    if args.soak:
        cases, forms = cases[:1], forms[:1]
    runner: dict = {}
    for controller, zoh in cases:
        for form in forms:
            settings = _form_gains(form, controller, gains)
            key = (controller, zoh, *sorted(settings.items()))
            if key not in runner:
                runner[key] = simulate(RunConfig(
                    controller=controller, zoh_ms=zoh, gains=settings,
                    trajectory_params={'targets': _targets(args.repeat)})).metrics
            want = runner[key]
            bag = out / f'{form}_{controller}_{zoh}'
            samples: list = []
            fl = _Floor(seconds + 60.0)   # beside the whole launch (start-up included)
            if form == 'rt':
                loop, final, trips = _rt_alone(controller, zoh, args.repeat,
                                               samples if args.soak else None, settings)
                fl.proc.terminate()
                if args.soak:
                    _print_soak(samples)
                print(_row(form, controller, zoh, loop, final, trips, want, None, fl.result()),
                      flush=True)
                continue
            code = _launch(form, controller, zoh, args.repeat, bag, out / f'{bag.name}.log',
                           _soak_sampler(samples) if args.soak else None,
                           _params_file(form, controller, gains, out) if gains else None)
            fl.proc.terminate()
            floor_result = fl.result()
            if args.soak:
                _print_soak(samples)
            if code != 0 or not bag.exists():
                print(f'{form:<16} {controller:<6} {zoh:>3} | launch failed ({code}); see '
                      f'{bag.name}.log')
                continue
            loop, final, trips = _bag_figures(bag)
            print(_row(form, controller, zoh, loop, final, trips, want, bag, floor_result),
                  flush=True)
            time.sleep(1.0)
    if args.swaps and not args.soak and ros:
        times = sorted(_swap_latencies(args.swaps, out))
        if times:
            p = [times[min(len(times) - 1, math.ceil(q * len(times)) - 1)] * 1e3
                 for q in (0.5, 0.99)]
            print(f'parameter swap (set_parameters answered after the swap), {len(times)} of '
                  f'{args.swaps}: p50 {p[0]:.1f} ms, p99 {p[1]:.1f} ms, max {times[-1] * 1e3:.1f} '
                  'ms (target p99 < 50 ms)')
        else:
            print('parameter swap: no successful change (see swaps.log)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
