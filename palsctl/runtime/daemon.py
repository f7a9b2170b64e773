"""The daemon: the fixed-rate loop around ``ControlNode.cycle``, and its one
shutdown path.

* ``clock = "timer"``: absolute monotonic deadlines; a late wake-up skips the
  missed periods (no catch-up burst) and counts them as overruns.
* ``clock = "frame"``: one cycle per received trigger frame (the contract's
  ``FrameTrigger``, the last sensor frame of each period, unless
  ``loop.trigger`` names another), as sensor-synchronous ECUs do. Time then
  advances by one period per trigger (the sensors' time base), so a lockstep
  bench is deterministic however loaded the machine is. The clock starts at 0
  with the first trigger frame (a lockstep plant's t = 0: the daemon's
  telemetry, events and the plant's truth share the simulated time); without a trigger for
  ``trigger_timeout_s`` (10 ms) wall time takes over, so a dead sensor node still
  goes stale. A lockstep bench sets it above the plant's longest stall (a cycle
  on wall time would answer a step twice and break the lockstep).
* sd_notify from the loop itself: READY=1 once the bus is open, WATCHDOG=1 at
  most every half watchdog period (so a stuck loop stops the pings), STATUS=
  once a second, STOPPING=1 on the way out.
* One shutdown path: whatever ends the loop -- SIGTERM/SIGINT, the cycle limit,
  the bench's idle exit, a fatal receive error or any exception in a cycle --
  the torque ramps to zero on the bus (``_ramp_out``: linear from the last
  command, zero within ``safety.ramp_time_s`` <= 50 ms, time continuing on the
  loop's clock), the cause is logged, then the bus and zenoh close. A stop that
  was asked for exits 0; a failure exits 1, so systemd restarts the unit.
* Start-up errors (configuration, calibration, bus, zenoh, a required real-time
  setting refused) raise before the loop starts, after closing whatever was already open, so the process exits at once
  (non-zero); SIGTERM before the loop runs, or after it, ends the process.
"""

from __future__ import annotations

import logging
import math
import os
import signal
import threading
import time

from ..bus.port import MAX_DRAIN, BusPort
from ..bus.transport import make_bus
from ..config import Config
from ..contract import contract as default_contract
from ..errors import BusFatalError, RealtimeError
from ..safety import State
from ..telemetry.schemas import to_ns
from ..telemetry.sink import NullSink, QueueSink
from . import realtime
from .node import ControlNode
from .sdnotify import Notifier, watchdog_period
from .step import load_calibration_for

log = logging.getLogger("palsctl")

STOP_POLL_S = 0.05      # [s] the frame clock's wait for a trigger checks for a stop this often

__all__ = ["Daemon", "load_calibration_for"]


class Daemon:
    def __init__(self, config: Config, bus=None, notifier: Notifier | None = None, telemetry: bool = True,
                 controller_hook=None, idle_exit: float | None = None):
        self.config = config
        self.contract = c = default_contract()
        self.calibration = load_calibration_for(config, log)
        self.trigger_id = c.codec.spec(config.loop.trigger).frame_id
        self.stop_event = threading.Event()
        self.controller_hook = controller_hook     # tests: called every cycle inside the loop
        self.idle_exit = idle_exit                 # bench: stop after this long without a trigger frame [s]
        self.watchdog_pings = 0
        self.exit_cause = None
        self._phase = "starting"                   # starting -> running -> ramping -> closing
        self._t = 0.0                              # the loop's clock [s] at the last cycle
        self._frame_t = 0.0
        self._last_trigger_wall = None
        self.frames_behind = 0                     # frame clock: trigger frames found waiting, not yet counted
        self.notifier = notifier if notifier is not None else Notifier()
        self._own_bus = bus is None
        self.bus = bus
        self.node = None
        self.telemetry = None
        try:
            if bus is None:
                self.bus = make_bus(config.bus, receive_ids=[s.frame_id for s in c.codec.received_by("PALSCTL")])
            self.port = BusPort.for_node(self.bus, c.codec, "PALSCTL", send_timeout=0.0)   # the loop never waits
            want_tel = telemetry and config.telemetry.enabled
            self.sink = QueueSink(config.telemetry.queue_size) if want_tel else NullSink()
            self.node = ControlNode(config, self.port, self.sink, self.calibration, c)
            if want_tel:
                from ..telemetry.zenoh_io import ZenohTelemetry
                self.telemetry = ZenohTelemetry(config.telemetry, config.vehicle_id, self.sink,
                                                self.node.status, config.public())
        except BaseException:
            self.close()
            raise

    # --- signals ------------------------------------------------------------------
    def request_stop(self, *_):
        self.stop_event.set()

    def install_signal_handlers(self) -> None:
        signal.signal(signal.SIGTERM, self._on_signal)
        signal.signal(signal.SIGINT, self._on_signal)

    def _on_signal(self, signum, _frame) -> None:
        """Running: stop through the ramp-out. Ramping: the ramp ends within 50 ms
        anyway. Before the loop or while closing: end the process now."""
        if self._phase in ("running", "ramping"):
            self.stop_event.set()
            return
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)

    # --- the loop -------------------------------------------------------------------
    def run(self, max_cycles: int | None = None) -> int:
        """Run until stopped; 0 if the stop was asked for, 1 on a failure."""
        cfg = self.config.loop
        try:
            applied = realtime.apply(cfg.realtime, cfg.priority, cfg.cpu, cfg.lock_memory)
        except RealtimeError:
            self.close()            # refused before READY=1: nothing was commanded yet
            raise
        if applied:
            log.info("real-time settings: %s", ", ".join(applied))
        rc = 0
        cause = "stop requested"
        failure = None
        self._phase = "running"
        try:
            cause = self._loop(max_cycles)
        except BusFatalError as exc:
            rc, cause = 1, f"fatal bus error: {exc}"
        except Exception as exc:     # the loop's boundary: every failure takes the one shutdown path
            rc, cause, failure = 1, f"{type(exc).__name__} in the control loop: {exc}", exc
        finally:
            self.exit_cause = cause
            self._phase = "ramping"
            try:
                self._ramp_out(cause, failed=rc != 0)      # first the torque, then the traceback
                if failure is not None:
                    log.error("%s", cause, exc_info=failure)
                node = self.node
                decoded = {n: st.accepted for n, st in node.reader.rx.states.items()}
                log.info("stopped (%s) after %d cycles, %d overruns, telemetry offered %d, dropped %d, "
                         "published %d; bus %s; decoded %s", cause, node.cycles, node.overruns, self.sink.offered,
                         self.sink.dropped, self.telemetry.published if self.telemetry is not None else 0,
                         self.port.counters(), decoded)
            finally:
                self._phase = "closing"
                self.notifier.notify("STOPPING=1")
                self.close()
        return rc

    def _loop(self, max_cycles: int | None) -> str:
        cfg = self.config.loop
        if cfg.freeze_gc:
            realtime.freeze_gc()
        period = 1.0 / cfg.rate_hz
        wd = watchdog_period() if cfg.watchdog else None
        wd_every = wd / 2.0 if wd else math.inf
        self.notifier.notify("READY=1\nSTATUS=bus open, waiting for inputs")
        log.info("palsctl running: %s on %s/%s at %.0f Hz, mode %s", cfg.clock, self.config.bus.interface,
                 self.config.bus.channel, cfg.rate_hz, self.config.control.mode)
        node = self.node
        deadline = time.monotonic() + period
        last_ping = last_status = time.monotonic()
        t_prev = None
        skipped = 0
        while not self.stop_event.is_set():
            if cfg.clock == "timer":
                now = time.monotonic()
                if deadline > now:
                    time.sleep(deadline - now)
                now = time.monotonic()
                late = now - deadline
                node.wake_latency_ns = int(late * 1e9)
                if late >= period:
                    skipped = int(late // period)
                    deadline += skipped * period
                node.drain(now)
            else:
                now = self._wait_trigger(period)
                if now is None:
                    last_ping = self._ping(last_ping, wd_every)
                    continue
                skipped, self.frames_behind = self.frames_behind, 0
                if (self.idle_exit is not None and self._last_trigger_wall is not None
                        and time.monotonic() - self._last_trigger_wall > self.idle_exit):
                    return f"no trigger frame for {self.idle_exit:.1f} s"
            dt = period if t_prev is None else now - t_prev
            t_prev = self._t = now
            requests = ()
            if self.telemetry is not None and self.telemetry.mode_requests:
                queue = self.telemetry.mode_requests
                requests = tuple((queue.popleft(), "zenoh") for _ in range(len(queue)))
            node.cycle(now, dt, skipped, requests)
            skipped = 0
            if self.controller_hook is not None:
                self.controller_hook(self, now)
            last_ping = self._ping(last_ping, wd_every)
            wall = time.monotonic()      # systemd's clock: the frame clock's time base is the sensors'
            if wall - last_status >= 1.0:
                st = node.status()
                self.notifier.notify(f"STATUS={st['state']} {st['mode']} faults={','.join(st['faults']) or '-'} "
                                     f"overruns={st['overruns']}")
                last_status = wall
            deadline += period
            if max_cycles is not None and node.cycles >= max_cycles:
                return f"{max_cycles} cycles done"
        return "stop requested"

    def _ping(self, last_ping: float, every: float) -> float:
        """WATCHDOG=1 when ``every`` seconds of wall time (systemd's clock) have
        passed since ``last_ping``; returns the time of the last ping."""
        wall = time.monotonic()
        if wall - last_ping < every:
            return last_ping
        if self.notifier.notify("WATCHDOG=1"):
            self.watchdog_pings += 1
        return wall

    def _wait_trigger(self, period):
        """Frame clock: block until the trigger frame arrives (feeding every frame
        to the receive states). Returns the frame time base: 0 at the first
        trigger frame (the sensors' first set: a lockstep plant's t = 0, so the
        daemon's t_ns is the bench's simulated time), +1 period per trigger;
        after ``trigger_timeout_s`` without one, + the wall time that passed.
        Before the first trigger frame the clock has not started: None (no
        cycle; the loop still paces the watchdog)."""
        start = time.monotonic()
        end = start + self.config.loop.trigger_timeout_s
        rx = self.node.rx
        started = self._last_trigger_wall is not None
        stamp = self._frame_t + period if started else 0.0
        while not self.stop_event.is_set():
            # in slices: a stop asked for while waiting ends the wait, not a cycle on wall time (everything stale)
            msg = self.port.recv(min(STOP_POLL_S, max(0.0, end - time.monotonic())))
            if msg is None:
                if not started:
                    return None         # no clock yet: back to the loop (stop, watchdog) every STOP_POLL_S
                if time.monotonic() < end or self.stop_event.is_set():
                    continue
                self._frame_t += time.monotonic() - start
                return self._frame_t
            rx.on_frame(msg.arbitration_id, msg.data, stamp)
            if msg.arbitration_id == self.trigger_id:
                self._frame_t = stamp
                self._last_trigger_wall = time.monotonic()
                self._drain_behind(period)
                return self._frame_t
        return None

    def _drain_behind(self, period: float) -> None:
        """Frame clock: feed the frames already waiting after the trigger frame.
        A further trigger frame among them is a period the loop fell behind by
        (a stall, a replay faster than the loop): the clock moves on one period
        for each, so it stays the sensors' time, and each counts as a skipped
        period (``frames_behind``: overruns, as the timer clock counts its late
        wakes); the newest values win. Before, they were read in one go
        without a cycle each and without a count."""
        rx = self.node.rx
        for _ in range(MAX_DRAIN):
            msg = self.port.recv(0.0, self._frame_t)
            if msg is None:
                return
            if msg.arbitration_id == self.trigger_id:
                self._frame_t += period
                self.frames_behind += 1
            rx.on_frame(msg.arbitration_id, msg.data, self._frame_t)

    # --- the one shutdown path ----------------------------------------------------------
    def _ramp_out(self, cause: str, failed: bool) -> None:
        """Torque from the last command to zero on the bus, linearly in
        ``safety.ramp_time_s``, one frame per period; Controller_Status (mode OFF,
        state STOPPING, or FAULT if latched there) every 10 ms, so the bus sees
        the shutdown for what it is. It does not run the control
        step (which may be what failed): only the port and the contract. Time
        goes on from the loop's clock; the wall clock paces the frames."""
        node, c = self.node, self.contract
        period = 1.0 / self.config.loop.rate_hz
        ramp = self.config.safety.ramp_time_s
        start = node.torque
        d = node.decision
        state = State.FAULT if d is not None and d.state == State.FAULT else State.STOPPING
        faults = int(d.faults) if d is not None else 0
        status = {"Mode": c.mode_values["OFF"], "State": int(state), "Faults": faults,
                  "Overruns": min(node.overruns, 65535), "LostCorners": node.supervisor.corners.mask}
        status_every = max(1, round(c.codec.spec("Controller_Status").period / period))
        log.log(logging.ERROR if failed else logging.INFO, "ramp-out (%s): torque %s N m -> 0 in %.0f ms", cause,
                ", ".join(f"{x:.1f}" for x in start), 1000 * ramp)
        wall0 = time.monotonic()
        t0 = self._t
        self.sink.offer("events", {"t_ns": to_ns(t0), "level": "error" if failed else "info",
                                   "message": f"ramp-out: {cause}", "name": "palsctl"})
        k = 0
        while True:
            elapsed = time.monotonic() - wall0
            scale = max(0.0, 1.0 - (elapsed + period) / ramp)
            torque = tuple(x * scale for x in start)
            node.port.send("Rocker_Torque_Cmd", c.torque_values(torque))
            if k % status_every == 0 or scale == 0.0:
                node.port.send("Controller_Status", status)
            if scale == 0.0:
                break
            k += 1
            time.sleep(max(0.0, wall0 + k * period - time.monotonic()))
        self._t = t0 + (time.monotonic() - wall0)
        self.sink.offer("status", {**node.status(), "t_ns": to_ns(self._t), "state": state.name,
                                   "mode": "OFF", "scale": 0.0})

    def close(self) -> None:
        if self.telemetry is not None:
            self.telemetry.close()
            self.telemetry = None
        if self._own_bus and self.bus is not None:
            self.bus.shutdown()
            self.bus = None
        if self.node is not None:
            self.node.journal.close()
        self.notifier.close()
