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
The real-time process: hardware, trajectory player, controller core and loop; never rclpy.

The ROS host (`pneumatic_servo.nodes.realtime`) starts it through `rt.link.RtLink`
(multiprocessing's spawn: a fresh interpreter, no fork of a process with DDS threads) with an
`RtSpec`: which hardware (the simulated plant, or the rig config with its DAQ backend, safety
supervisor, homing and card watchdog), the controller's configuration and the first play. Its
main thread runs `ControlLoop` (read -> the player's reference -> the core's update -> write
-> one ring record) and nothing else, no pipe I/O; it shares the interpreter with the command
thread, which sleeps in `recv` until the host asks something, and a thread that announces the
names of records that no build interned (`rt.periods`):

- (before `ready`, the host's configure) build everything; a rig's card is opened, its outputs
  set safe and one reading checked (`RigHardware.configure`): a failure is the `failed` reason;
- `go`: lock memory (mlockall), start the thread of DVMPC's solves ahead (`solve_ahead`, at
  `loop_priority` - 1; the command thread runs at - 2), pin the CPU (`loop_cpu`), collect and
  freeze the start-up heap, SCHED_FIFO at `loop_priority`, start the rig (which arms the
  card's watchdog), run the loop;
- `controller` (a validated `ControllerConfig`): the new controller is built in the command
  thread, swapped in by the core at the next sample (bumpless, `loop.switching`), and the reply
  names the sample it took over at (a refusal carries the reason);
- `play`, `reset_safety`, `home`, `status`, `stop`.

Records go to the host through a shared-memory ring the loop never waits on (`rt.ring`).
The host proves it is alive by a heartbeat in shared memory, which the loop reads every period:
if it is older than `HOST_TIMEOUT` (the host hung or was killed), or the host's end of the
request pipe closes (it died), the loop stops, the hardware goes to its safe state and the
process exits with `EXIT_HOST_LOST`; the card's watchdog remains the last line should this
process itself die. SIGINT and SIGTERM are ignored: a terminal's Ctrl-C reaches the whole
process group, and the host, which must first make its nodes safe, ends this process by `stop`.
"""

from __future__ import annotations

from dataclasses import dataclass
import os
import signal
import sys
import threading
import time
import traceback
from typing import Any, Optional

from pneumatic_servo.errors import one_line
from pneumatic_servo.graph.node_params import (
    build_controller,
    ControllerConfig,
    DaqConfig,
    PlantConfig,
    prebuild_others,
    warm_up,
    warmup_samples,
)
from pneumatic_servo.rt.periods import PERIOD, RingRecorder
from pneumatic_servo.rt.ring import Ring
from pneumatic_servo.rt.scheduling import GcTimer, lock_memory, pin_cpu, set_realtime_priority
from pneumatic_servo.wire import interface as itf

#: The host's heartbeat older than this (s) means it hung or died: the loop ends safe. A Python
#: host can stall this long for itself (a full collection of a large heap); the ring holds 4 s.
HOST_TIMEOUT = 2.0
#: Longest wait of a `controller` request for its swap at a sample boundary (s).
SWAP_WAIT = 1.0
#: Longest wait of a `stop` request for the loop's end and the safe state (s).
STOP_WAIT = 2.0
#: The interpreter's switch interval in this process (s): the loop's longest wait for the GIL
#: while the command thread holds it.
SWITCH_INTERVAL = 1e-4
#: Exit codes: stopped by the host; failed (build, start or loop); the host was lost.
EXIT_STOPPED, EXIT_FAILED, EXIT_HOST_LOST = 0, 1, 3
#: Diagnostic status name of the simulated plant's loop (the rig's is `hardware.rig`'s).
PLANT_STATUS = f'{itf.PREFIX}/plant'


@dataclass(frozen=True)
class Play:
    """A play to schedule: the trajectory, its first sample's stamp, parameters and count."""

    trajectory: Any
    start_ns: int
    params: str
    generation: int


@dataclass(frozen=True)
class RtSpec:
    """What the real-time process runs: `plant` or `daq` (its config), controller, first play."""

    hardware: str
    controller: ControllerConfig
    plant: Optional[PlantConfig] = None
    daq: Optional[DaqConfig] = None
    play: Optional[Play] = None
    #: A shared emulated card for the sim backend (tests: it outlives a killed process).
    card: Any = None
    ring_capacity: int = 4096

    @property
    def loop(self) -> PlantConfig | DaqConfig:
        """Return the hardware node's config (priority, CPU)."""
        cfg = self.plant if self.hardware == 'plant' else self.daq
        if cfg is None:
            raise ValueError(f'RtSpec: hardware {self.hardware!r} without its config')
        return cfg


def _one_line(exc: BaseException) -> str:
    return one_line(f'{type(exc).__name__}: {exc}')


class RealtimeProcess:
    """The process's state: built in the constructor, run by `run` until it ends."""

    def __init__(self, spec: RtSpec, ring: Ring, beat: Any, events: Any,
                 clock=time.monotonic):
        """Build everything the loop needs (heavy imports and DVMPC compiles happen here)."""
        from pneumatic_servo.loop.control_loop import ControlLoop, Pacer
        from pneumatic_servo.loop.reference import TrajectoryPlayer
        from pneumatic_servo.loop.switching import ControllerCore
        from pneumatic_servo.model.params import load_cylinder

        self.spec = spec
        self.ring = ring
        self._beat = beat
        self._events = events
        self._events_lock = threading.Lock()
        self._clock = clock
        self._go = threading.Event()
        self._started = threading.Event()
        self._ended = threading.Event()
        self._start_reply: tuple[bool, str] = (False, 'not started')
        self._stop_reason: Optional[str] = None
        self.exit_code = EXIT_STOPPED
        self.running = False
        self.scheduling = self.memory = self.cpu = 'not started'
        self.gc = GcTimer()
        config = spec.controller
        dt = load_cylinder(config.cylinder).dt
        self.player = TrajectoryPlayer(dt)
        self.recorder = RingRecorder(ring, lambda: self.core.controller.name,
                                     self.player.in_play, self._announce)
        self.recorder.intern(())   # the internals of a period without a reference
        from pneumatic_servo.control.dvmpc.ahead import Worker
        #: the thread of DVMPC's solves ahead (started with the loop, just below its priority)
        self.solves = Worker(self._solves_setup, lambda exc: traceback.print_exc())
        self.core = ControllerCore(config, self._build, lambda c: warmup_samples(c, dt))
        warm_up(config)   # the active controller's first solve is not the loop's first period
        self.unbuildable = prebuild_others(config)
        if spec.play is not None:
            self._schedule(spec.play)
        cfg = spec.loop
        self.rig = None
        if spec.hardware == 'plant':
            from pneumatic_servo.experiment.runner import build_plant
            from pneumatic_servo.hardware.config import SAFE_STATES
            from pneumatic_servo.hardware.mock import PlantHardware
            cylinder, plant, trajectory = build_plant(cfg.run)
            self.hardware = PlantHardware(plant, trajectory.initial_position)
            self._safe = SAFE_STATES[cfg.safe_state]
            self.hardware.lines = self._safe   # until the first command (no step yet)
            self.configured = (f'{cfg.run.cylinder} at {trajectory.initial_position * 1e3:.1f} '
                               f'mm, valves in the safe state {cfg.safe_state}')
            self.hardware_id = f'plant:{cfg.run.cylinder}'
            self.loop = ControlLoop(self.hardware, self.player, self.core, [self.recorder],
                                    dt=cylinder.dt, pacer=Pacer(cylinder.dt), budget=cylinder.dt,
                                    wants_truth=True)
        else:
            from pneumatic_servo.hardware.config import load_rig
            from pneumatic_servo.hardware.rig import make_backend, RigHardware
            rig = load_rig(cfg.rig)
            if spec.card is not None:
                from pneumatic_servo.hardware.sim import SimBackend
                backend = SimBackend(rig, card=spec.card)
            else:
                backend = make_backend(rig, cfg.backend or None)
            self.rig = self.hardware = RigHardware(rig, backend)
            self.loop = ControlLoop(self.rig, self.player, self.core, [self.recorder],
                                    dt=rig.dt, budget=rig.dt)
            #: The configure check: card open, outputs safe, a reading checked (or it raises).
            self.configured = self.rig.configure()

    # -- the main thread -----------------------------------------------------------------------
    def run(self, requests: Any) -> int:
        """Serve requests, run the loop from `go` until it ends; return the exit code."""
        server = threading.Thread(target=self._serve, args=(requests,), name='rt_requests',
                                  daemon=True)
        server.start()
        threading.Thread(target=self._announce_pending, name='rt_names', daemon=True).start()
        self._send(('ready', {'pid': os.getpid(), 'unbuildable': self.unbuildable,
                              'configured': self.configured}))
        while not self._go.wait(0.05):
            self._host_silent()
        reason = self._stop_reason
        if reason is None:
            reason = self._run_loop()
        self.running = False
        safe = self._make_safe()
        self.gc.stop()
        print(f'[rt] {reason}: {safe} after {self.loop.k} periods', file=sys.stderr,
              flush=True)
        self._final = self.status()
        self._ended.set()
        self._send(('ended', reason, self._final))
        server.join(STOP_WAIT)
        return self.exit_code

    def _run_loop(self) -> str:
        from pneumatic_servo.loop.control_loop import Pacer
        cfg = self.spec.loop
        self.memory = lock_memory()
        self.solves.start()   # before the pin: the solves run on another CPU than the loop
        self.cpu = pin_cpu(cfg.loop_cpu)
        sys.setswitchinterval(SWITCH_INTERVAL)
        self.gc.start()
        self.scheduling = set_realtime_priority(cfg.loop_priority) if cfg.loop_priority > 0 \
            else 'normal'
        try:
            if self.rig is not None:
                self.rig.start()
                # after start(): an 'auto' backend knows only now whether it has a sample clock
                self.loop.pacer = None if self.rig.hardware_timed else Pacer(self.loop.dt)
        except Exception as exc:  # noqa: BLE001 - e.g. HardwareUnavailable: the host says why
            self._start_reply = (False, one_line(exc))
            self.exit_code = EXIT_FAILED
            self._started.set()
            return f'the rig did not start: {_one_line(exc)}'
        self.running = True
        self._start_reply = (True, 'running')
        self._started.set()
        try:
            self.loop.run(None, self._should_stop)
        except Exception as exc:  # noqa: BLE001 - the loop's failure ends in the safe state
            if self.rig is not None:
                self.rig.report_exception(exc, 'control loop')
            self.exit_code = EXIT_FAILED
            traceback.print_exc()
            return f'control loop failed: {_one_line(exc)}'
        return self._stop_reason or 'stopped'

    def _should_stop(self) -> bool:
        """Ask once a period: stop requested, or the host lost (its heartbeat too old)."""
        return self._stop_reason is not None or self._host_silent()

    def _host_silent(self) -> bool:
        silent = self._clock() - self._beat[0]
        if silent > HOST_TIMEOUT:
            self._lose_host(f'the host is silent for {silent:.2f} s (hung or dead)')
            return True
        return False

    def _lose_host(self, why: str) -> None:
        if self._stop_reason is None:
            self._stop_reason = why
            self.exit_code = EXIT_HOST_LOST
        self._go.set()

    def _make_safe(self) -> str:
        if self.rig is not None:
            self.rig.shutdown()
            return (f'valves in the safe state {self.rig.config.safety.safe_state_name} '
                    f'({"".join(str(int(x)) for x in self.rig.outputs)})')
        self.hardware.hold(self._safe)
        return f'valves in the safe state {self.spec.loop.safe_state}'

    # -- the command thread --------------------------------------------------------------------
    def _serve(self, conn: Any) -> None:
        priority = self.spec.loop.loop_priority
        if priority > 2:   # below the loop and its solves: no normal process holds the GIL up
            set_realtime_priority(priority - 2)
        while True:
            try:
                rid, kind, payload = conn.recv()
            except (EOFError, OSError):
                self._lose_host("the host's request pipe closed (the host is gone)")
                return
            try:
                ok, value = self._handle(kind, payload)
            except Exception as exc:  # noqa: BLE001 - a refusal, with the reason
                ok, value = False, one_line(exc) if isinstance(exc, ValueError) \
                    else _one_line(exc)
            try:
                conn.send((rid, ok, value))
            except (EOFError, OSError):
                self._lose_host("the host's request pipe closed (the host is gone)")
                return
            if kind == 'stop':
                return

    def _handle(self, kind: str, payload: Any) -> tuple[bool, Any]:
        if kind == 'go':
            self._go.set()
            self._started.wait(STOP_WAIT + 60.0)
            return self._start_reply
        if kind == 'controller':
            return True, self._swap(payload)
        if kind == 'play':
            self._schedule(payload)
            return True, {'generation': self.player.generation,
                          'n_samples': self.player.n_samples}
        if kind in ('reset_safety', 'home'):
            if self.rig is None:
                return False, f'{kind}: the simulated plant has no rig'
            return self.rig.reset_safety() if kind == 'reset_safety' else self.rig.home()
        if kind == 'status':
            return True, self.status()
        if kind == 'stop':
            if self._stop_reason is None:
                self._stop_reason = str(payload)
            self._go.set()
            self._ended.wait(STOP_WAIT)
            return True, getattr(self, '_final', None) or self.status()
        raise ValueError(f'unknown request {kind!r}')

    def _build(self, config: ControllerConfig) -> Any:
        """Build a controller (outside the loop) and intern its names for the records."""
        controller = build_controller(config)
        self.recorder.intern_controller(controller)
        ahead = _solving_ahead(controller)
        if ahead is not None:
            ahead.solves = self.solves   # its solve for the next hold runs beside the loop
        return controller

    def _solves_setup(self) -> None:
        priority = self.spec.loop.loop_priority
        if priority > 1:
            set_realtime_priority(priority - 1)

    def _swap(self, config: ControllerConfig) -> dict[str, Any]:
        """Build (here, outside the loop), hand to the core, wait for its sample boundary."""
        core = self.core
        since = len(core.switches)
        number = core.request(config)
        if not (self.running and self.recorder.answering):
            return {'controller': config.controller, 'pending': True}
        end = self._clock() + SWAP_WAIT
        # this request's swap, not an earlier one's that ends meanwhile
        sw = core.switch_for(number, since)
        while sw is None and self._clock() < end and self.running:
            time.sleep(2e-4)
            sw = core.switch_for(number, since)
        if sw is None:
            return {'controller': config.controller, 'pending': True}
        return {'controller': sw.controller, 't': sw.t, 'warmup_samples': sw.warmup_samples,
                'pending': False}

    def _schedule(self, play: Play) -> None:
        self.player.schedule(play.trajectory, play.start_ns, play.params, play.generation)

    # -- to the host ---------------------------------------------------------------------------
    def _send(self, message: tuple) -> None:
        with self._events_lock:
            try:
                self._events.send(message)
            except (EOFError, OSError):
                pass   # the host is gone: its heartbeat stops, the loop ends

    def _announce(self, i: int, value: Any) -> None:
        self._send(('name', i, value))

    def _announce_pending(self) -> None:
        """Announce the names the loop met first (it only queues them: no pipe I/O there)."""
        while not self._ended.is_set():
            self.recorder.announce_pending(0.1)

    def _ahead_report(self) -> dict[str, int]:
        """Return the active DVMPC's solves ahead (in time, late, taken late) and rests."""
        ahead = _solving_ahead(self.core.controller)
        if ahead is None:
            return {}
        return {'solves_ahead': ahead.ahead_solves, 'solves_ahead_late': ahead.late_solves,
                'solves_ahead_stale': ahead.stale_takes, 'solve_thread_rests': self.solves.rests}

    def status(self) -> dict[str, Any]:
        """Return the status as diagnostic fields: the hardware's, the loop's, this process's."""
        values: dict[str, Any] = {
            'process': f'real-time process {os.getpid()}',
            'rclpy_imported': 'rclpy' in sys.modules,
            'scheduling': self.scheduling, 'memory_lock': self.memory, 'loop_cpu': self.cpu,
            **self.loop.report(), **self.gc.report(),
            'ring_capacity': self.ring.capacity, 'ring_backlog': self.ring.backlog,
            'internals_cut': self.recorder.truncated, **self._ahead_report()}
        pairs = [(k, itf.diagnostic_value(v)) for k, v in values.items()]
        if self.rig is not None:
            from pneumatic_servo.hardware.rig import hardware_status_to_fields
            fields = hardware_status_to_fields(self.rig.status())
            fields['values'].extend(pairs)
            return fields
        loop = self.loop
        return {'level': 0, 'name': PLANT_STATUS, 'hardware_id': self.hardware_id,
                'message': f'{loop.late_updates} late update(s), {loop.overruns} overrun(s)',
                'values': pairs}


def _solving_ahead(controller: Any) -> Any:
    """Return the DVMPC (inside its hold) that solves ahead, else None."""
    inner = getattr(controller, 'inner', controller)
    settings = getattr(inner, 'settings', None)
    return inner if getattr(settings, 'solve_ahead', False) and hasattr(inner, 'solves') \
        else None


def serve(spec: RtSpec, ring_buffer: Any, beat: Any, requests: Any, events: Any) -> None:
    """Child process entry: build, report ready, run until stopped; exit with the code."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        rt = RealtimeProcess(spec, Ring(PERIOD, spec.ring_capacity, ring_buffer), beat, events)
    except Exception as exc:  # noqa: BLE001 - the host reports it and exits
        try:
            events.send(('failed', _one_line(exc)))
        except (EOFError, OSError):
            pass
        traceback.print_exc()
        sys.exit(EXIT_FAILED)
    sys.exit(rt.run(requests))


__all__ = ['EXIT_FAILED', 'EXIT_HOST_LOST', 'EXIT_STOPPED', 'HOST_TIMEOUT', 'Play',
           'RealtimeProcess', 'RtSpec', 'serve']
