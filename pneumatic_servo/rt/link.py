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
The host's side of the real-time process: start it, feed its heartbeat, ask, read, end it.

`RtLink.start()` spawns the process (`rt.server.serve`) with the ring's shared buffer, the
heartbeat slot and two pipes (requests and their replies; events: interned names, the end),
and waits until it has built everything (`ready`), or raises with why it could not. Then:

- a heartbeat thread writes the time into the shared slot every `BEAT_PERIOD` while
  `alive()` says the host is alive (the ROS host: its executor turned recently), so that a host
  that dies, hangs or stops its executor is seen by the loop within `HOST_TIMEOUT`;
- a reader thread hands every batch of periods from the ring to `on_periods` (in order; the
  periods the ring lost because this side lagged are counted in `ring.dropped`);
- `request(kind, payload)` asks and waits for the answer (thread-safe): `(ok, value)`, where a
  dead or silent process gives `(False, why)`;
- `stop(why)` ends the loop (safe state) and the process, and returns its last status.
"""

from __future__ import annotations

import atexit
import itertools
import multiprocessing
from multiprocessing.connection import wait
import sys
import threading
import time
import types
from typing import Any, Callable, Optional

from pneumatic_servo.loop.recording import Forwarded
from pneumatic_servo.loop.reference import TrajectoryPlayer
from pneumatic_servo.rt.periods import PERIOD, PeriodReader
from pneumatic_servo.rt.ring import Ring
from pneumatic_servo.rt.server import Play, RtSpec, serve

#: How often the host's heartbeat is written (s); the process's bound is `HOST_TIMEOUT`.
BEAT_PERIOD = 0.05
#: Longest wait for the process to build everything (DVMPC compiles on a cold cache) (s).
START_TIMEOUT = 120.0
#: Longest wait for the answer to a request (s): a swap waits for its sample boundary.
REQUEST_TIMEOUT = 5.0
#: How often the reader looks at the ring (s): a batch is at most this many periods late.
READ_PERIOD = 0.01
#: Longest wait of the reader for the announcement of a name a record refers to (s): the
#: real-time process announces a name first met in its loop from another thread.
NAME_WAIT = 1.0


class RtLink:
    """One real-time process, from its start to its end."""

    def __init__(self, spec: RtSpec, on_periods: Callable[[list[Forwarded]], None],
                 on_error: Callable[[BaseException], None],
                 alive: Callable[[], bool] = lambda: True):
        self.spec = spec
        self._on_periods = on_periods
        self._on_error = on_error
        self._alive = alive
        ctx = self._ctx = multiprocessing.get_context('spawn')
        self.ring = Ring(PERIOD, spec.ring_capacity, ctx=ctx)
        self.reader = PeriodReader(self.ring, self._take_events, NAME_WAIT)
        self._beat = ctx.RawArray('d', 1)
        self._lock = threading.Lock()
        self._ids = itertools.count()
        self._process: Optional[multiprocessing.process.BaseProcess] = None
        self._requests: Any = None
        self._events: Any = None
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        #: (reason, last status) once the process said it ended; its `ready` info.
        self.ended: Optional[tuple[str, dict]] = None
        self.info: dict[str, Any] = {}
        self.periods = 0

    # -- start ---------------------------------------------------------------------------------
    def start(self, timeout: float = START_TIMEOUT) -> None:
        """
        Start the process and wait until it is built; RuntimeError with why if not.

        On any failure or interruption (Ctrl-C: KeyboardInterrupt) the process is killed
        (it has not run the loop: no valve was commanded) and the heartbeat thread ended
        before the exception leaves.
        """
        try:
            self._start(timeout)
        except BaseException:
            self._abort()
            raise

    def _start(self, timeout: float) -> None:
        ctx = self._ctx
        req_ours, req_theirs = ctx.Pipe()
        evt_ours, evt_theirs = ctx.Pipe(duplex=False)
        self._requests, self._events = req_ours, evt_ours
        self._beat[0] = time.monotonic()
        process = self._process = ctx.Process(
            target=serve, args=(self.spec, self.ring.buffer, self._beat, req_theirs,
                                evt_theirs), name=f'rt_{self.spec.hardware}', daemon=True)
        atexit.register(self.kill)   # before the spawn: an interrupted start leaves no child
        main = sys.modules['__main__']
        # a blank main module while the child is prepared: spawn would import the host's
        # (the `ros2 run` script, which imports rclpy) into the real-time process
        sys.modules['__main__'] = types.ModuleType('__main__')
        try:
            process.start()
        finally:
            sys.modules['__main__'] = main
            req_theirs.close()
            evt_theirs.close()
        beat = threading.Thread(target=self._run_beat, name='rt_heartbeat', daemon=True)
        self._threads.append(beat)
        beat.start()   # from now on: the process builds for as long as it needs
        end = time.monotonic() + timeout
        why = ''
        while not why:
            left = end - time.monotonic()
            if left <= 0.0:
                why = f'did not get ready within {timeout:g} s'
            elif wait([evt_ours, process.sentinel], left):
                message = self._recv_event()
                if message is None:
                    process.join(1.0)
                    why = f'exited with code {process.exitcode}'
                elif message[0] == 'ready':
                    self.info = message[1]
                    break
                elif message[0] == 'failed':
                    why = f'could not build: {message[1]}'
        if why:
            process.join(2.0)   # a process that failed exits by itself
            raise RuntimeError(f'the real-time process {why}')
        reader = threading.Thread(target=self._run_reader, name='rt_reader', daemon=True)
        self._threads.append(reader)
        reader.start()

    def _abort(self) -> None:
        """After a failed start: kill the process, end the heartbeat, close the pipes."""
        self.kill()
        self._stop.set()
        for thread in self._threads:
            if thread.ident is not None:
                thread.join(2.0)
        self._threads.clear()
        for conn in (self._requests, self._events):
            if conn is not None:
                conn.close()
        self._requests = self._events = None

    # -- threads -------------------------------------------------------------------------------
    def _run_beat(self) -> None:
        while not self._stop.wait(BEAT_PERIOD):
            if self._alive():
                self._beat[0] = time.monotonic()

    def _recv_event(self) -> Optional[tuple]:
        try:
            message = self._events.recv()
        except (EOFError, OSError):
            return None
        if message[0] == 'name':
            self.reader.names[message[1]] = message[2]
        elif message[0] == 'ended':
            self.ended = (message[1], message[2])
        return message

    def _take_events(self, timeout: float = 0.0) -> None:
        """Take every event already sent, waiting up to `timeout` (s) for the first one."""
        events = self._events
        if events is None:
            return
        while events.poll(timeout) and self._recv_event() is not None:
            timeout = 0.0

    def _run_reader(self) -> None:
        process = self._process
        done = False
        while not done:
            ready = wait([self._events, process.sentinel], READ_PERIOD)
            if self._events in ready:
                self._take_events()
            done = self._stop.is_set() or process.sentinel in ready
            self._drain()

    def _drain(self) -> None:
        try:
            batch = self.reader.read()
        except Exception as exc:  # noqa: BLE001 - reported; the ring's next records go on
            self._on_error(exc)
            return
        if batch:
            self.periods += len(batch)
            try:
                self._on_periods(batch)
            except Exception as exc:  # noqa: BLE001 - a bad consumer is reported, not fatal
                self._on_error(exc)

    # -- requests ------------------------------------------------------------------------------
    def request(self, kind: str, payload: Any = None, timeout: float = REQUEST_TIMEOUT
                ) -> tuple[bool | None, Any]:
        """
        Ask the process; return (ok, value): its answer, or (None, why) if it gave none.

        None (falsy like a refusal) says that the process is gone or did not answer in time,
        so whether it acted on the request is unknown.
        """
        with self._lock:
            conn, process = self._requests, self._process
            if conn is None or process is None:
                return False, 'the real-time process is not running'
            rid = next(self._ids)
            try:
                conn.send((rid, kind, payload))
            except (EOFError, OSError) as exc:
                return None, self._gone(exc)
            end = time.monotonic() + timeout
            while True:
                left = end - time.monotonic()
                if left <= 0.0:
                    return None, f'the real-time process did not answer {kind} within ' \
                                 f'{timeout:g} s'
                if conn.poll(min(left, 0.05)):
                    try:
                        got, ok, value = conn.recv()
                    except (EOFError, OSError) as exc:
                        return None, self._gone(exc)
                    if got == rid:
                        return ok, value
                elif not process.is_alive():
                    return None, (f'the real-time process exited with code '
                                  f'{process.exitcode}')

    def _gone(self, exc: BaseException) -> str:
        process = self._process
        process.join(1.0)   # a broken pipe: the process is dying
        if process.exitcode is not None:
            return f'the real-time process exited with code {process.exitcode}'
        return f'the real-time process is gone ({exc})'

    # -- the end -------------------------------------------------------------------------------
    @property
    def pid(self) -> Optional[int]:
        """Return the process id (None before start)."""
        return None if self._process is None else self._process.pid

    @property
    def exitcode(self) -> Optional[int]:
        """Return the process's exit code, None while it runs (or before start)."""
        return None if self._process is None else self._process.exitcode

    def stop(self, why: str, timeout: float = 5.0) -> Optional[dict]:
        """End the loop (safe state) and the process; return its last status (None if lost)."""
        status = None
        if self._process is not None and self._process.is_alive():
            ok, value = self.request('stop', why, timeout)
            status = value if ok else None
            self._process.join(timeout)
        self.kill()
        self._stop.set()
        busy = False
        for thread in self._threads:
            if thread is not threading.current_thread():
                thread.join(2.0)
                busy = busy or thread.is_alive()
        if not busy:   # the reader has ended (a consumer blocked in a send: it still reads)
            self._threads.clear()
            self._drain()   # the last periods
        if status is None and self.ended is not None:
            status = self.ended[1]
        return status

    def kill(self) -> None:
        """Kill the process if it still runs (the card's watchdog then makes the rig safe)."""
        process = self._process
        if process is not None and process.is_alive():
            process.kill()
            process.join(1.0)


class ForwardingPlayer(TrajectoryPlayer):
    """
    The host's copy of the loop's trajectory player: a play goes to the loop's first.

    Once `link` is set (the real-time process runs), a play is scheduled here only after the
    real-time process accepted it: a refusal, or no answer, leaves this copy as it was (and
    raises), so the host never reports a play its loop does not run.
    """

    def __init__(self, dt: float):
        super().__init__(dt)
        self.link: Optional[RtLink] = None

    def schedule(self, trajectory, start_ns: int, params: str = '',
                 generation: Optional[int] = None) -> None:
        """Schedule in the real-time process (once it runs), then here."""
        if self.link is not None:
            number = self.generation + 1 if generation is None else int(generation)
            ok, why = self.link.request('play', Play(trajectory, int(start_ns), params, number))
            if not ok:
                raise RuntimeError(f'the play did not reach the real-time process: {why}')
            generation = number
        super().schedule(trajectory, start_ns, params, generation)

    @property
    def play(self) -> Play:
        """Return the current play as the real-time process takes it."""
        status = self.status()
        return Play(self.trajectory, status.start_ns, status.params, status.generation)
