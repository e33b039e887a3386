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
The `realtime` executable: the rig's (or real-time simulation's) nodes, the loop elsewhere.

    ros2 run pneumatic_servo realtime daq   --ros-args --params-file config/rig_params.yaml
    ros2 run pneumatic_servo realtime plant --ros-args --params-file config/sim_params.yaml

This ROS host process keeps the four nodes, with their names, parameters, services and
refusals (`daq` or `plant`, `trajectory`, `controller`, `metrics`), and starts two processes:

- the real-time process (`pneumatic_servo.rt.server`, through `rt.link.RtLink`), which never
  imports rclpy: the hardware (the simulated plant, or the DAQ backend with its supervisor,
  homing and card watchdog), the trajectory player, the controller core and `ControlLoop`, at
  SCHED_FIFO `loop_priority` with its memory locked and optionally pinned to `loop_cpu`. The
  hardware node is a managed node (`nodes.managed`): configure starts this process (it builds
  and checks the hardware, outputs safe), activate starts its loop once the graph is connected
  (`go`), deactivate stops it in the safe state and starts a new one configured, cleanup and
  shutdown stop it (`autostart`, the default, configures and activates at start); a validated
  parameter change of the controller, a play of the trajectory node and the daq services are
  forwarded to it and answered by it (a change succeeds only once the new controller has taken
  over); its periods come back through a shared-memory ring that the loop never waits on;
- the publishing process (`pneumatic_servo.nodes.publisher`), which publishes every period's
  topics; the ring's reader thread hands each batch to it and to the metrics node's scorer.

Failure: should the real-time process exit (seen within `WATCH_PERIOD`), the run ends: the
nodes are made safe and this process exits with 1. Should this process die or its executor
stop turning for `EXECUTOR_STALL`, the heartbeat stops and the real-time process puts the
hardware in its safe state and exits within its `HOST_TIMEOUT`. Should the publishing process
exit, or a send to it stay blocked for `STALL_LIMIT` of its own time (it is then killed), the
run ends too (a run that is no longer recorded is not carried on).
"""

from __future__ import annotations

import sys
import time
from typing import Any, Callable, Optional, Sequence

from rclpy.clock import Clock, ClockType
from rclpy.utilities import remove_ros_args
from std_srvs.srv import Trigger

from pneumatic_servo.graph.lockstep import StartGate
from pneumatic_servo.graph.node_params import (
    build_daq_config,
    build_plant_config,
    ControllerConfig,
    daq_specs,
    plant_specs,
)
from pneumatic_servo.loop.recording import Forwarder
from pneumatic_servo.model.params import load_cylinder
from pneumatic_servo.nodes.controller import ControllerNode
from pneumatic_servo.nodes.managed import ManagedHardwareNode
from pneumatic_servo.nodes.metrics import MetricsNode
from pneumatic_servo.nodes.publisher import END_TIMEOUT, PublisherProcess
from pneumatic_servo.nodes.runtime import run, Stoppable
from pneumatic_servo.nodes.trajectory import TrajectoryNode
from pneumatic_servo.rt.link import ForwardingPlayer, RtLink
from pneumatic_servo.rt.scheduling import OwnStall
from pneumatic_servo.rt.server import RtSpec
from pneumatic_servo.wire import interface as itf

HARDWARE = ('daq', 'plant')
#: A send to the publishing process blocked this long of that process's own time (the wall
#: time less what it waited for a CPU: a loaded machine starves it, which is not a hang) means
#: it hangs (s).
STALL_LIMIT = 2.0
#: How often the executor checks the two processes (s).
WATCH_PERIOD = 0.1
#: The executor not turning for this long (s) stops the heartbeat: the host counts as hung
#: (longer than any request it waits for: a swap, a DVMPC build on a loaded machine).
EXECUTOR_STALL = 10.0
#: Period of the plant's status on /diagnostics (s; the daq's is `status_period_ms`).
PLANT_STATUS_PERIOD = 1.0


class HostedHardware(ManagedHardwareNode):
    """
    The hosted `daq` or `plant` node: its parameters, lifecycle, services, start gate, status.

    The hardware itself is in the real-time process: configure starts it (`open_link`: it
    builds everything, opens and checks the card, outputs safe), activate sends `go` once
    `expected_subscribers` follow the samples (and, for the plant, `start_delay_ms` later),
    deactivate stops it in the safe state (`close_link`) and starts a new one configured, cleanup
    and shutdown stop it. `~/reset_safety` and `~/home` (daq) are forwarded to it, and its status
    goes to /diagnostics with the host's own figures (periods the ring lost).
    """

    def __init__(self, hardware: str, open_link: Callable[[], RtLink],
                 close_link: Callable[[str], Optional[dict]], **kwargs: Any):
        self.hardware = hardware
        specs, build = (daq_specs(), build_daq_config) if hardware == 'daq' \
            else (plant_specs(), build_plant_config)
        self.STATUS_NAME = f'{itf.PREFIX}/{hardware}'
        super().__init__(hardware, specs, build, **kwargs)
        self.link: Optional[RtLink] = None
        self._open_link, self._close_link = open_link, close_link
        self._final: Optional[dict] = None
        cfg = self.params.config
        if hardware == 'daq':
            self.create_service(Trigger, '~/reset_safety',
                                lambda req, res: self._forward('reset_safety', res))
            self.create_service(Trigger, '~/home', lambda req, res: self._forward('home', res))
            what = f'rig {cfg.rig}'
        else:
            if cfg.lockstep:
                raise ValueError('lockstep = true: a hosted (real-time) plant cannot run in '
                                 'lockstep; set lockstep false or start the distributed graph')
            what = (f'{cfg.run.cylinder} with {cfg.run.mass:g} kg, seed {cfg.run.seed}, '
                    f'{cfg.run.trajectory}')
        self.get_logger().info(f'{what}; once active the loop runs in the real-time process '
                               f'with {self.lifecycle.gate.describe()}')

    def make_gate(self, config: Any) -> StartGate:
        """Wait for the sample subscribers (the controller is in the loop: no publisher)."""
        delay = 0.0 if self.hardware == 'daq' else config.start_delay_ms * 1e-3
        return StartGate(config.expected_subscribers, delay, publishers=0)

    def status_period(self, config: Any) -> float:
        """Return the daq's `status_period_ms`, the plant's `PLANT_STATUS_PERIOD` (s)."""
        return config.status_period_ms * 1e-3 if self.hardware == 'daq' \
            else PLANT_STATUS_PERIOD

    # -- the lifecycle's steps -------------------------------------------------------------------
    def configure(self) -> str:
        """Start the real-time process: it builds, opens and checks the hardware, outputs safe."""
        link = self.link = self._open_link()
        self._final = None
        return f'real-time process {link.pid} ready: {link.info.get("configured", "")}'

    def start(self) -> str:
        """Send `go`: the real-time process starts the rig (its card's watchdog) and the loop."""
        ok, why = self.link.request('go')
        if not ok:
            raise RuntimeError(why)
        return f'the loop runs (real-time process {self.link.pid})'

    def release(self, why: str) -> None:
        """Stop the real-time process: it writes the safe state and ends; keep its last status."""
        link = self.link
        if link is None:
            return
        self.link = None
        final = self._close_link(why)
        if final is not None:
            self._final = self._with_ring(final, link)
            self.get_logger().info(f'{why}: {final["message"]}; the real-time process ended '
                                   f'(exit code {link.exitcode})')
        else:
            self.get_logger().error(f'{why}: the real-time process was gone (exit code '
                                    f'{link.exitcode}); no last status')

    # -- services and status ---------------------------------------------------------------------
    def _forward(self, kind: str, response):
        link = self.link
        ok, message = (False, f'the {self.hardware} is {self.lifecycle.state.value}: no '
                       'real-time process') if link is None else link.request(kind)
        response.success, response.message = bool(ok), str(message)
        self.get_logger().info(f'{kind}: {response.message}')
        return response

    @staticmethod
    def _with_ring(fields: dict, link: RtLink) -> dict:
        fields['values'] = [*fields['values'], ('ring_dropped', str(link.ring.dropped)),
                            ('periods_received', str(link.periods))]
        return fields

    def status_fields(self) -> Optional[dict]:
        """Return the real-time process's status with the ring's counts (or its last one)."""
        link = self.link
        if link is None or link.exitcode is not None:
            return None if self._final is None else dict(self._final)
        ok, fields = link.request('status', timeout=1.0)
        return self._with_ring(fields, link) if ok else None


class _Host:
    """Builds the nodes and both processes, wires them, and ends them after the nodes."""

    def __init__(self, hardware: str, args: Sequence[str]):
        """`args`: the command line; its ROS arguments also go to the publishing process."""
        self.hardware = hardware
        self.publisher = PublisherProcess(args)
        self.forwarder: Optional[Forwarder] = None
        #: The newest real-time process (kept once stopped, for its counts).
        self.link: Optional[RtLink] = None
        self.node: Optional[HostedHardware] = None
        self.controller: Optional[ControllerNode] = None
        self.metrics: Optional[MetricsNode] = None
        self.player: Optional[ForwardingPlayer] = None
        self._turn: Optional[float] = None
        self._stall: Optional[OwnStall] = None
        self._stopping = False
        #: The real-time process's answer to each controller change (when it took over).
        self.swaps: list[dict] = []

    def build(self) -> Sequence[Stoppable]:
        self.publisher.start()   # before the nodes: a host that cannot publish never runs
        self._stall = OwnStall(self.publisher.pid)
        node = self.node = HostedHardware(self.hardware, self.open_link, self.close_link)
        controller = self.controller = ControllerNode(forward=self._swap)
        config: ControllerConfig = controller.params.config
        player = self.player = ForwardingPlayer(load_cylinder(config.cylinder).dt)
        trajectory = TrajectoryNode(player=player)
        metrics = self.metrics = MetricsNode(hosted=True)
        self.forwarder = Forwarder(self.publisher.send,
                                   lambda exc: self._end_run('the publishing process is gone '
                                                             f'({type(exc).__name__}: {exc})'))
        node.create_timer(WATCH_PERIOD, self._watch, clock=Clock(clock_type=ClockType.STEADY_TIME))
        node.get_logger().info(f'{self.hardware}, trajectory, controller and metrics in this '
                               'process; the loop in a real-time process (started by configure), '
                               'the topics published by another')
        node.autostart()
        return [node, trajectory, controller, metrics]

    def open_link(self) -> RtLink:
        """Start a real-time process with the nodes' present configuration (configure)."""
        node = self.node
        log = node.get_logger()
        spec = RtSpec(self.hardware, self.controller.params.config,
                      play=self.player.play if self.player.trajectory else None,
                      **{self.hardware: node.params.config})
        link = RtLink(spec, self._on_periods,
                      lambda exc: log.error(f'recording: {type(exc).__name__}: {exc}'),
                      alive=self._executor_alive)
        self._turn = None   # the executor is busy with this transition, not hung
        link.start()
        self.link = self.player.link = link
        return link

    def close_link(self, why: str) -> Optional[dict]:
        """Stop the real-time process (safe state); return its last status (None if lost)."""
        self.player.link = None
        return self.link.stop(why)

    # -- the ring's reader thread ----------------------------------------------------------------
    def _on_periods(self, batch: list) -> None:
        last = batch[-1][0]
        self.player.answer(itf.to_nanoseconds(last.t), last.t)   # the copy's newest sample
        self.metrics.consume(batch)
        self.forwarder(batch)

    # -- the executor ----------------------------------------------------------------------------
    def _swap(self, config: ControllerConfig) -> str:
        """Apply a validated change in the real-time process; return when it took over."""
        link = self.node.link
        if link is None:   # not configured: the next real-time process starts with it
            return f'{config.controller} runs from the next configure'
        ok, value = link.request('controller', config)
        if ok is None:   # no answer: the process may still swap, the parameter cannot say
            self._end_run(f'controller change to {config.controller}: {value}')
            raise ValueError(f'{value}; the run ends, since which controller runs is unknown')
        if not ok:
            raise ValueError(value)
        self.swaps.append(value)
        if value['pending']:
            return f'{value["controller"]} takes over at the next sample it answers'
        return (f'now running {value["controller"]} (zoh {config.zoh_ms} ms) from the sample '
                f'at t = {value["t"]:.3f} s; it observed {value["warmup_samples"]} samples '
                'before taking over')

    def _executor_alive(self) -> bool:
        """Heartbeat thread: True until the executor has not turned for EXECUTOR_STALL."""
        return self._turn is None or time.monotonic() - self._turn < EXECUTOR_STALL

    def _watch(self) -> None:
        """Executor: note the turn; end the run if either process is gone or hangs."""
        self._turn = time.monotonic()
        link = self.node.link   # None while the node has no real-time process (not configured)
        code = None if link is None else link.exitcode
        if code is not None:
            ended = link.ended
            self._end_run(f'the real-time process exited with code {code}'
                          + (f' ({ended[0]})' if ended else ''))
        elif self.publisher.exitcode is not None:
            self._end_run(f'the publishing process exited with code {self.publisher.exitcode}')
        elif self._stall.update(self.forwarder.blocked_for()) > STALL_LIMIT:
            self._end_run(f'the publishing process took nothing for '
                          f'{self.forwarder.blocked_for():.1f} s (over {STALL_LIMIT:g} s of its '
                          'own time); killed')
            self.publisher.kill()   # the blocked send then fails

    def _end_run(self, why: str) -> None:
        """End the run (runtime.run makes every node safe, then exits with 1)."""
        node = self.node
        if self._stopping or node is None or node.done:
            return
        node.get_logger().error(f'{why}: ending the run')
        node.exit_code, node.done = 1, True

    def stop_recording(self) -> None:
        """After the nodes are safe: the last periods, then the publishing process."""
        self._stopping = True
        if self.link is not None:
            self.link.stop('host ending')   # already stopped by the hardware node: the rest
        if self.forwarder is not None and self.forwarder.blocked_for() > 0.0:
            self.publisher.kill()
        complete = self.publisher.close()
        if self.node is None:
            return
        log = self.node.get_logger()
        if not complete:
            log.error(f'the publishing process was killed (not ended within {END_TIMEOUT:g} s):'
                      ' its last periods may not have been published')
        if self.forwarder is not None and self.forwarder.lost:
            log.error(f'{self.forwarder.lost} periods were not published (the publishing '
                      'process was gone)')
        if self.link is not None and self.link.ring.dropped:
            log.error(f'{self.link.ring.dropped} periods were lost from the ring (the host '
                      'read too slowly: not published, not scored)')


def main(args=None) -> int:
    """Entry point of `ros2 run pneumatic_servo realtime {daq,plant}`."""
    argv = remove_ros_args(list(sys.argv if args is None else args))[1:]
    if len(argv) != 1 or argv[0] not in HARDWARE:
        print(f'usage: realtime {{{",".join(HARDWARE)}}} [--ros-args ...]: got {argv!r}',
              file=sys.stderr)
        return 2
    host = _Host(argv[0], sys.argv if args is None else args)
    return run(host.build, args, after_safe=host.stop_recording)
