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
The `realtime` executable's publishing process: every period's topics, in their own interpreter.

rclpy publishes with the interpreter's lock held (message conversion, serialisation and the DDS
write, which blocks while a reliable reader lags): in the host that would hold up its executor
(parameters, services). So the host's ring reader only sends each batch of periods into a pipe
(`loop.recording.Forwarder`), and this process, started by the host with `multiprocessing`'s
spawn (a fresh interpreter: no fork of a process with DDS threads), publishes `sample`,
`truth` (simulation), `valve_command`, `controller_state` and `reference` from its node
`loop_publisher`. What it publishes is what the loop did: a sample each period, the command and
the controller's state for each period the controller answered, the reference for each period
of the play (the recorded run `evaluate` scores). It publishes each message as its CDR bytes
(`wire.bag.CdrEncoder`, the bytes a bag stores): no message object is built or converted, which
costs about a quarter of what building and converting it does (measured with rclpy at 1 kHz:
about 70 against 260 us a period on a loaded 2-core machine), so the process keeps up with the
loop where it used to fall behind and stall the run.

It runs at normal priority (publishing is not real-time work; it does not inherit a host
thread's SCHED_FIFO) and ignores SIGINT and SIGTERM (a terminal's Ctrl-C, or a service
manager's SIGTERM, reaches every process of the group, and the host must first make its nodes
safe and hand over the last periods): it ends when the host closes the pipe or dies, once its
readers have acknowledged what was published (up to `ACK_WAIT`). The host kills it at exit if
it is still there (so multiprocessing's own exit handler, which joins daemon children after a
SIGTERM, cannot wait for ever). A period it cannot encode is skipped, counted and the first
error logged; the host ends the run when this process exits or a send to it stays blocked for
`STALL_LIMIT` of this process's own time (the time it waited for a CPU on a loaded machine does
not count; `nodes.realtime`).
"""

from __future__ import annotations

import atexit
import multiprocessing
from multiprocessing.connection import Connection, wait
import os
import signal
import time
from typing import Any, Optional, Sequence

#: Name of the publishing node.
NODE_NAME = 'loop_publisher'
#: Longest wait for the publishing process to start and create its publishers (s).
START_TIMEOUT = 60.0
#: Longest wait, at the end, for the readers to acknowledge the last messages (s, in all).
ACK_WAIT = 2.0
#: Longest wait for the process to end after the pipe was closed (s).
END_TIMEOUT = 5.0


def serve(conn: Connection, args: Sequence[str]) -> None:
    """Child process: publish every batch received on `conn` until it is closed."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError):
        pass   # not Linux, or already normal
    import rclpy
    from rclpy.duration import Duration
    from rclpy.signals import SignalHandlerOptions

    from pneumatic_servo.nodes.messages import MESSAGES, QOS_DATA
    from pneumatic_servo.wire import interface as itf
    from pneumatic_servo.wire.bag import CdrEncoder

    rclpy.init(args=list(args), signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(NODE_NAME)
    m = MESSAGES
    topics = (itf.TOPIC_SAMPLE, itf.TOPIC_TRUTH, itf.TOPIC_VALVE_COMMAND,
              itf.TOPIC_CONTROLLER_STATE, itf.TOPIC_REFERENCE)
    pubs: dict[str, Any] = {}
    cdr = CdrEncoder()
    log = node.get_logger()
    bad = 0
    try:
        pubs = {t: node.create_publisher(m.DynamicJointState, t, QOS_DATA) for t in topics}
        sample, truth, command, state, reference = (pubs[t].publish for t in topics)
        conn.send('ready')
        while True:
            try:
                batch = conn.recv()
            except (EOFError, OSError):
                break
            for s, ref, u, internals, tr, controller, in_play in batch:
                try:
                    if s.y == s.y:   # a failed rig read (NaN) is not published
                        sample(cdr.sample(s))
                    if tr is not None:
                        truth(cdr.truth(tr))
                    if ref is not None:
                        command(cdr.command(s.t, u))
                        state(cdr.controller_state(s.t, controller, internals))
                        if in_play:
                            reference(cdr.reference(ref.t, ref))
                except Exception as exc:  # noqa: BLE001 - one bad period must not end the run
                    bad += 1
                    if bad == 1:
                        log.error(f'period t = {s.t!r} s not published: '
                                  f'{type(exc).__name__}: {exc}')
    finally:
        if bad:
            log.error(f'{bad} periods could not be published')
        end = time.monotonic() + ACK_WAIT
        for pub in pubs.values():
            pub.wait_for_all_acked(Duration(seconds=max(0.0, end - time.monotonic())))
        node.destroy_node()
        rclpy.try_shutdown()


class PublisherProcess:
    """The host's side: start the publishing process, send it batches, end it."""

    def __init__(self, args: Sequence[str]):
        """`args`: the host's command line, whose ROS arguments (remaps, domain) apply here."""
        self._args = list(args)
        self._conn: Optional[Connection] = None
        self._process: Optional[multiprocessing.process.BaseProcess] = None

    def start(self, timeout: float = START_TIMEOUT) -> None:
        """Start the process and wait until its publishers exist; RuntimeError if it cannot."""
        ctx = multiprocessing.get_context('spawn')
        ours, theirs = ctx.Pipe()
        process = self._process = ctx.Process(target=serve, args=(theirs, self._args),
                                              name=NODE_NAME, daemon=True)
        process.start()
        atexit.register(self.kill)   # runs before multiprocessing's join of daemon children
        theirs.close()
        self._conn = ours
        wait([ours, process.sentinel], timeout)   # the first of: ready, exited, timeout
        if not (ours.poll() and self._ready(ours)):
            code = process.exitcode
            self.close(0.0)
            why = (f'exited with code {code}' if code is not None
                   else f'did not start within {timeout:g} s')
            raise RuntimeError(f'{NODE_NAME}: the publishing process {why}')

    @staticmethod
    def _ready(conn: Connection) -> bool:
        try:
            return conn.recv() == 'ready'
        except (EOFError, OSError):
            return False

    @property
    def pid(self) -> Optional[int]:
        """Return the process's pid, None before start."""
        return None if self._process is None else self._process.pid

    @property
    def exitcode(self) -> Optional[int]:
        """Return the process's exit code, None while it runs (or before start)."""
        return None if self._process is None else self._process.exitcode

    def kill(self) -> None:
        """Kill the process (a hung one: a send blocked on it then fails)."""
        if self._process is not None and self._process.is_alive():
            self._process.kill()

    def send(self, batch: list) -> None:
        """Send one batch (blocks while the pipe is full); OSError/EOFError once it is gone."""
        conn = self._conn
        if conn is None:
            raise EOFError(f'{NODE_NAME}: not running')
        conn.send(batch)

    def close(self, timeout: float = END_TIMEOUT) -> bool:
        """
        Close the pipe (the process publishes what it has, then ends) and wait for it.

        Call it only once no thread sends any more (a Connection is not thread-safe). Returns
        False if the process had to be killed after `timeout` s (what it had not published yet
        is lost).
        """
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        process = self._process
        if process is None:
            return True
        process.join(timeout)
        if not process.is_alive():
            return True
        process.kill()
        process.join(1.0)
        return False
