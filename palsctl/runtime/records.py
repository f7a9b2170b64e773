"""What the daemon says about each cycle of the control step, kept out of the
step itself: ``Controller_Status`` on its own grid of the DBC period (fault bits
latched since the last one, so a one-cycle fault is on the bus), the telemetry
records (events, status on change and at 1 Hz, and on the telemetry grid the
estimate, torque and loop records; the I/O side adds what it measured to the
``telemetry/loop`` record) and the status the zenoh queryable answers.

Pure like the step: it reads the step's outputs and counters, no clock, no I/O.
"""

from __future__ import annotations

import math

from ..config import Config
from ..contract import Contract
from ..safety import Decision, fault_names
from ..telemetry.schemas import to_ns
from .step import GRID_EPS, ControlStep, StepInputs, StepOutput


def _next_on_grid(due: float, t: float, period: float) -> float:
    """The first time of the grid ``due + k * period`` after ``t`` [s] (a record
    due at ``due`` went out at ``t``; cycles skipped meanwhile skip grid points)."""
    return due + period * (math.floor((t - due + GRID_EPS) / period) + 1)


class StepRecords:
    def __init__(self, config: Config, contract: Contract, step: ControlStep):
        self.contract = contract
        self.step = step
        self._status_period = contract.codec.spec("Controller_Status").period
        self._next_status: float | None = None
        self._latched = 0                     # fault bits since the last Controller_Status
        self._tel_period = 1.0 / config.telemetry.rate_hz
        self._next_tel = 0.0
        self._next_status_tel = 0.0
        self._last_status_key = None

    def status_due(self, t: float, d: Decision) -> dict | None:
        """Controller_Status on its own grid (t0 + k * period): the values when one
        is due, with every fault bit seen since the last one (call once a cycle)."""
        self._latched |= int(d.faults)
        if self._next_status is None:
            self._next_status = t
        if t < self._next_status - GRID_EPS:
            return None
        self._next_status = _next_on_grid(self._next_status, t, self._status_period)
        faults, self._latched = self._latched, 0
        sup = self.step.supervisor
        mode = d.mode if d.scale > 0 or d.mode == "OFF" else sup.requested
        return {"Mode": self.contract.mode_values[mode], "State": int(d.state), "Faults": faults,
                "Overruns": min(self.step.overruns, 65535), "LostCorners": sup.corners.mask}

    def telemetry(self, inputs: StepInputs, out: StepOutput) -> tuple:
        """((key, payload), ...) for the telemetry sink after the cycle of ``inputs``."""
        t, m, d = inputs.t, inputs.m, out.decision
        records = []
        for e in d.events:
            records.append(("events", {"t_ns": to_ns(e.t), "level": e.level, "message": e.message,
                                       "name": "palsctl"}))
        key = (d.state, d.mode, d.faults)
        if key != self._last_status_key or t >= self._next_status_tel:      # on change and at 1 Hz
            self._last_status_key = key
            self._next_status_tel = t + 1.0
            records.append(("status", self.status()))
        if t + GRID_EPS < self._next_tel:
            return tuple(records)
        # on a grid of the period: t + period drifted (788 of 889 samples at 100 Hz in an 8.88 s bench run)
        self._next_tel = _next_on_grid(self._next_tel, t, self._tel_period)
        t_ns = to_ns(t)
        o = out.law
        records.append(("telemetry/estimate", {
            "t_ns": t_ns, "ax_meas": m.accel_x, "ay_meas": m.accel_y,
            "ax_est": o.ax if o else math.nan, "ay_est": o.ay if o else math.nan,
            "roll": m.roll, "pitch": m.pitch, "roll_rate": m.roll_rate, "pitch_rate": m.pitch_rate,
            "yaw_rate": m.yaw_rate, "speed": m.vehicle_speed,
            "ride_height": [m.height_fl, m.height_fr, m.height_rl, m.height_rr]}))
        records.append(("telemetry/torque", {
            "t_ns": t_ns, "ff": list(o.ff) if o else [0.0] * 4, "pid": list(o.pid) if o else [0.0] * 4,
            "arb": list(o.arb) if o else [0.0] * 4,
            "commanded": list(out.torque),
            "measured": [m.meas_torque_fl, m.meas_torque_fr, m.meas_torque_rl, m.meas_torque_rr]}))
        h = inputs.health      # the I/O side adds its own figures (compute time, wake latency, bus counters)
        records.append(("telemetry/loop", {
            "t_ns": t_ns, "cycles": self.step.cycles, "overruns": self.step.overruns, "crc_errors": h.crc_errors,
            "counter_errors": h.counter_errors, "range_errors": h.range_errors, "unknown_ids": h.unknown_ids}))
        return tuple(records)

    def status(self) -> dict:
        """The daemon's status at the last cycle (the zenoh status key and queryable)."""
        step = self.step
        d = step.decision
        return {"t_ns": to_ns(step.t), "state": d.state.name if d else "INIT",
                "mode": d.mode if d else "OFF", "requested_mode": step.supervisor.requested,
                "faults": fault_names(d.faults) if d else [], "scale": d.scale if d else 0.0,
                "overruns": step.overruns, "cycles": step.cycles}
