"""The control step bound to its I/O: a bus port, a telemetry sink, the journal.

``ControlNode.cycle(t, dt, overruns, requests)`` reads the step's inputs
(``InputReader``: the receive states, the port's CAN state and foreign-frame
count, what the loop passes), runs the pure ``ControlStep`` and writes what it
decided: ``Rocker_Torque_Cmd`` every cycle, ``Controller_Status`` when its grid
says one is due (``StepRecords``), telemetry into the non-blocking sink, events
and bus trouble into the journal (rate-limited). ``drain(t)`` feeds the waiting
frames into the receive states. Time comes from the caller (the daemon's loop,
or a test's lockstep clock).
"""

from __future__ import annotations

import logging
import time
from collections import deque

from ..bus.port import BusPort
from ..config import Config
from ..contract import Contract
from ..control.feedforward import Calibration
from .journal import EVENT_LEVELS
from .ratelimit import RateLimitedLog
from .records import StepRecords
from .step import ControlStep, InputReader

log = logging.getLogger("palsctl")
BUS_TROUBLE = ("receive_errors", "extended", "error_frames", "error_passive", "bus_off", "remote_frames",
               "tx_errors")


class ControlNode:
    def __init__(self, config: Config, port: BusPort, sink, calibration: Calibration | None,
                 contract: Contract | None = None):
        self.step = ControlStep(config, calibration, contract)
        self.contract = self.step.contract
        self.reader = InputReader(config, self.contract)
        self.records = StepRecords(config, self.contract, self.step)
        self.port = port
        self.sink = sink
        self.journal = RateLimitedLog(log)
        self.events: deque = deque(maxlen=1000)      # the latest events (bounded: a daemon runs for months)
        self.compute_ns = 0
        self.wake_latency_ns = 0
        self._trouble = (0,) * len(BUS_TROUBLE)     # the port's BUS_TROUBLE counters last journalled
        self._range_errors = 0

    # --- what tests and the daemon look at ----------------------------------------------
    @property
    def torque(self) -> tuple:
        return self.step.torque

    @property
    def decision(self):
        return self.step.decision

    @property
    def supervisor(self):
        return self.step.supervisor

    @property
    def rx(self):
        return self.reader.rx

    @property
    def cycles(self) -> int:
        return self.step.cycles

    @property
    def overruns(self) -> int:
        return self.step.overruns

    # --- I/O ---------------------------------------------------------------------------
    def drain(self, t: float) -> int:
        return self.port.drain(self.reader.rx, t)

    def cycle(self, t: float, dt: float, overruns: int = 0, requests: tuple = ()) -> tuple:
        """One cycle at ``t`` [s], ``dt`` [s] after the last; ``overruns``: periods
        the loop skipped before it; ``requests``: ((mode, source), ...) from the
        loop's other channels (zenoh)."""
        t0 = time.perf_counter_ns()
        step = self.step
        out = step.cycle(self.reader, t, dt, self.port.can.state, self.port.foreign, overruns, requests)
        inputs = step.inputs
        self.port.send("Rocker_Torque_Cmd", out.torque)       # the contract's corner order: the signals' order
        status = self.records.status_due(t, out.decision)
        if status is not None:
            self.port.send("Controller_Status", status)
        telemetry = self.records.telemetry(inputs, out)
        self.compute_ns = time.perf_counter_ns() - t0
        for e in out.decision.events:
            self.events.append(e)
            self.journal.log(e.kind, EVENT_LEVELS[e.level], e.message, t)
        self._journal_bus_trouble(t)
        for key, payload in telemetry:
            if key == "telemetry/loop":
                payload.update(compute_us=self.compute_ns / 1000, wake_latency_us=self.wake_latency_ns / 1000,
                               telemetry_dropped=self.sink.dropped,
                               **{k: getattr(self.port, k) for k in BUS_TROUBLE})
            self.sink.offer(key, payload)
        return out.torque

    def _journal_bus_trouble(self, t: float) -> None:
        port = self.port
        can = port.can
        now = (port.receive_errors, port.extended, can.error_frames, can.error_passive, can.bus_off,
               port.remote_frames, port.tx_errors)             # BUS_TROUBLE's order: one compare a cycle
        if now != self._trouble:
            for k, n, seen in zip(BUS_TROUBLE, now, self._trouble):
                if n != seen:
                    detail = f": {port.last_receive_error}" if k == "receive_errors" else ""
                    self.journal.log(k, logging.WARNING, f"bus: {k.replace('_', ' ')} {n} so far{detail}", t)
            self._trouble = now
        inputs = self.step.inputs
        if inputs is not None and inputs.range_errors != self._range_errors:
            h = inputs.health
            self._range_errors = h.range_errors
            bad = ", ".join(n for n, m in h.messages.items() if m.range_errors)
            self.journal.log("range_errors", logging.WARNING,
                             f"bus: {h.range_errors} frames with values out of range so far ({bad})", t)

    def status(self) -> dict:
        return self.records.status()
