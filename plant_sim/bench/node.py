"""The plant as a CAN node (``plant-sim node``): the bench side of the bus.

Every sensor message goes out at its DBC cycle time (quantized by the codec),
``Rocker_Torque_Cmd`` is applied through the actuator model, ``Actuator_Status``
and ``Actuator_Health`` report back. The node fails safe on its own side: no
valid command for ``cmd_timeout`` -> the inverters fall to their hardware
fail-safe (``actuator.fail_safe``: active short circuit by default, see
``plant_sim.vehicle.faults``) until commands return, counted and flagged
(CMD_TIMEOUT); the first valid command after it is applied at once, no ramp of
the actuator's own (the DBC's Rocker_Torque_Cmd comment: the controller ramps).
An over-current trip of a drive is reported as OVERCURRENT on the next
``Actuator_Health`` frame, even when the drive has restarted by then
(``plant_sim.vehicle.health_report``, the batch simulator's rule too).
``actuators`` injects actuator faults. Clocks:

* ``lockstep``: after sending sensor set k (``Ride_Height`` last, the
  controller's frame trigger) the node waits -- bounded -- for the command that
  answers it before integrating step k+1; a miss is counted and the last command
  held. With palsctl's ``clock = "frame"`` the pair is deterministic.
* ``realtime``: the node paces itself on the wall clock and applies whatever
  command arrived last.
"""

from __future__ import annotations

import math
import time

import numpy as np

from palsctl.bus.port import BusPort
from palsctl.bus.receive import Receiver, RxLimits
from palsctl.config import default_period
from palsctl.contract import contract

from ..vehicle import layout as L
from ..scenarios.driver import Observation
from ..vehicle.events import RolloverDetector, lift_events
from ..vehicle.faults import HEALTHY, ActuatorSetup
from ..vehicle.health_report import ActuatorHealthReport
from ..vehicle.plant import PLANT_DT, Plant
from ..vehicle.sensors import SensorModel
from ..sim import _FZ, _LIFT, LOG_CHANNELS, Result, _fill_row



TRUTH_RATE_HZ = 50.0        # plant/truth


def manoeuvre_doc(man, t_ns: int = 0, time_base: str = "simulated", rates_hz: dict | None = None) -> dict:
    """The run's start marker: what a recording needs to tell its runs apart, to
    find their steady windows again (``plant-sim fit --from``) and to know what
    it should hold (``palsctl record --check``): name, duration, windows,
    parameters, the time base of every ``t_ns`` of the run (``simulated``: a
    lockstep bench; ``monotonic``: CLOCK_MONOTONIC of the host) and the rates
    the plant publishes at [Hz]."""
    from dataclasses import fields, is_dataclass
    params = {f.name: getattr(man, f.name) for f in fields(man)} if is_dataclass(man) else {}
    return {"t_ns": t_ns, "name": man.name, "duration": float(man.duration), "time_base": time_base,
            "rates_hz": dict(rates_hz if rates_hz is not None else {"plant/truth": TRUTH_RATE_HZ}),
            "windows": {k: [float(a), float(b)] for k, (a, b) in man.windows.items()},
            "parameters": {k: v for k, v in params.items() if isinstance(v, (int, float, str, bool))}}


def zenoh_publisher(session, vehicle_id: str):
    """A ``PlantNode.publish`` that puts on ``pals/<vehicle_id>/plant/**`` the way
    the daemon publishes (wall_ns, seq per key, application/json, never blocking)."""
    from itertools import count

    from palsctl.telemetry.zenoh_io import put_json
    seq: dict = {}
    return lambda key, payload: put_json(session, f"pals/{vehicle_id}", key, payload,
                                         next(seq.setdefault(key, count())))


class PlantNode:
    def __init__(self, vehicle, manoeuvre, bus, clock: str = "lockstep", period: float | None = None,
                 dt: float = PLANT_DT, actuator_model: str = "pmsm", seed: int = 0, cmd_timeout: float = 0.02,
                 lockstep_wait: float = 1.0, stop_on_rollover: bool = True, max_misses_in_row: int = 5,
                 actuators: ActuatorSetup = HEALTHY, pace: bool = False):
        if clock not in ("lockstep", "realtime"):
            raise ValueError(f"clock: {clock!r} not one of lockstep, realtime")
        period = default_period() if period is None else period    # [s] the daemon's loop period by default
        self.vehicle, self.manoeuvre, self.bus, self.clock = vehicle, manoeuvre, bus, clock
        self.period, self.cmd_timeout, self.lockstep_wait = period, cmd_timeout, lockstep_wait
        self.stop_on_rollover = stop_on_rollover
        self.pace = pace                 # lockstep, but never ahead of the wall clock (a bench to watch live)
        self._stop_requested = False
        self.max_misses_in_row = max_misses_in_row
        self.contract = c = contract()
        self.codec = c.codec
        self.plant = Plant(vehicle, dt, actuator_model, speed=manoeuvre.initial_speed, actuators=actuators)
        self.n_sub = int(round(period / dt))
        self.sensors = SensorModel(vehicle.sensors, period, seed)
        self.program = manoeuvre.driver(vehicle, period)
        self.port = BusPort.for_node(bus, self.codec, "PLANT")
        self.rx = Receiver(self.codec, ("Rocker_Torque_Cmd", "Controller_Status"), RxLimits(timeout_periods=10))
        self._cmd_state = self.rx.states["Rocker_Torque_Cmd"]
        sent = self.codec.sent_by("PLANT")
        self.every = {s.name: max(1, int(round(s.period / period))) for s in sent}
        # the slow messages first, then the fast ones with the frame trigger last
        self.send_order = tuple(sorted((s.name for s in sent), key=lambda n: (self.every[n] == 1, n == c.trigger)))
        self.torque = (0.0, 0.0, 0.0, 0.0)
        self.last_valid_cmd_t = None
        self.lockstep_misses = 0
        self.timeouts = 0
        self.timed_out = False
        self._health = ActuatorHealthReport(self.plant, c)     # what Actuator_Health says (the DBC's rule)
        self.listeners = self.port.listeners     # e.g. a can.Logger for the bench's candump log
        self.publish = None          # publish(key_suffix, dict): ground truth on pals/<vid>/plant/**
        self.truth_every = max(1, int(round(1.0 / (TRUTH_RATE_HZ * period))))
        self._t0_ns = 0              # the plant's t = 0 on the published clock (realtime: CLOCK_MONOTONIC)

    def _stamp(self, t: float) -> int:
        """``t_ns`` of simulated time ``t`` [s] on the run's published clock:
        lockstep, the simulated time (the daemon's frame clock counts the same
        periods from the first sensor set); realtime, CLOCK_MONOTONIC, which the
        daemon's timer clock also reads."""
        return self._t0_ns + int(round(t * 1e9))

    def request_stop(self) -> None:
        """End the run after the current step (e.g. Ctrl-C on a live bench): the
        end-of-run marker still goes out, with the simulated time reached."""
        self._stop_requested = True

    def _poll(self, t, timeout) -> bool:
        """Read frames until a new valid torque command arrives (True) or the
        timeout passes (False)."""
        before = self._cmd_state.accepted
        end = time.monotonic() + timeout
        while True:
            remaining = end - time.monotonic()
            msg = self.port.recv(max(0.0, remaining), t)
            if msg is None:
                return self._cmd_state.accepted > before
            self.rx.on_frame(msg.arbitration_id, msg.data, t)
            if self._cmd_state.accepted > before and self.clock == "lockstep":
                return True
            if remaining <= 0:
                return self._cmd_state.accepted > before

    def run(self, progress=None) -> Result:
        man = self.manoeuvre
        n = int(math.ceil(man.duration / self.period)) + 1
        data = np.zeros((n, len(LOG_CHANNELS)))
        plant, x, aux = self.plant, self.plant.x, self.plant.aux
        rollover = RolloverDetector(self.vehicle)
        rolled, t_roll, k_end = False, None, n
        wall0 = time.perf_counter()
        deadline = time.monotonic()
        misses_in_row = 0
        if self.clock == "realtime":
            self._t0_ns = time.monotonic_ns()
        if self.publish is not None:
            self.publish("plant/manoeuvre", manoeuvre_doc(
                man, self._t0_ns, "simulated" if self.clock == "lockstep" else "monotonic",
                {"plant/truth": 1.0 / (self.truth_every * self.period)}))
        for k in range(n):
            t = k * self.period
            cmd = self.program.command(t, Observation(x[L.VX], x[L.R], x[L.DPHI], aux[L.O_AY]))
            meas = self.sensors.sample(plant, cmd.steer, cmd.throttle, cmd.brake)
            values = self.contract.to_bus(meas)
            if k % self.every["Actuator_Health"] == 0:        # built only when it goes out (100 ms)
                values["Actuator_Health"] = self._health(self.timed_out)
            for name in self.send_order:
                if k % self.every[name] == 0:
                    self.port.send(name, values[name], t)
            if self.clock == "lockstep":
                if self._poll(t, self.lockstep_wait):
                    misses_in_row = 0
                else:
                    self.lockstep_misses += 1
                    misses_in_row += 1
                    if misses_in_row >= self.max_misses_in_row:
                        raise RuntimeError(f"no torque command for {misses_in_row} steps in a row at t = {t:.3f} s: "
                                           "is the controller running on this bus?")
            else:
                deadline += self.period
                self._poll(t, max(0.0, deadline - time.monotonic()))
            vals = self.rx.values("Rocker_Torque_Cmd")
            st = self._cmd_state
            if vals is not None and st.last_valid_t is not None and t - st.last_valid_t <= self.cmd_timeout:
                self.torque = tuple(float(vals[key]) for key in self.contract.torque_signals)
                self.timed_out = False
            else:
                if not self.timed_out and any(self.torque):
                    self.timeouts += 1
                self.timed_out = True
                self.torque = (0.0, 0.0, 0.0, 0.0)
            plant.set_command_lost(self.timed_out)       # the inverters' own fail-safe
            plant.set_inputs(cmd.steer, cmd.throttle, cmd.brake, self.torque)
            _fill_row(data[k], t, x, aux, plant.act, plant.p, plant.u, plant.t_cmd)
            if self.publish is not None and k % self.truth_every == 0:
                self.publish("plant/truth", {
                    "t_ns": self._stamp(t), "roll": x[L.PHI], "pitch": x[L.THETA], "ax": aux[L.O_AX],
                    "ay": aux[L.O_AY], "vx": x[L.VX], "yaw_rate": x[L.R],
                    "fz": [float(aux[L.O_FZ + i]) for i in range(4)], "torque_applied": [float(aux[L.O_TLSS + i]) for i in range(4)],
                    "steer": cmd.steer})
            lifted = (aux[L.O_FZ] <= 0 and aux[L.O_FZ + 2] <= 0) or (aux[L.O_FZ + 1] <= 0 and aux[L.O_FZ + 3] <= 0)
            if rollover.check(x[L.PHI], x[L.DPHI], lifted):
                rolled, t_roll = True, t
                if self.stop_on_rollover:
                    k_end = k + 1
                    break
            if k == n - 1 or self._stop_requested:
                k_end = k + 1
                break
            if self.pace:
                time.sleep(max(0.0, wall0 + t - time.perf_counter()))
            plant.step(self.n_sub)
            if progress is not None and k % 250 == 0:
                progress(k / n)
        data = data[:k_end]
        events = lift_events(data[:, 0], data[:, _FZ:_FZ + 4], data[:, _LIFT:_LIFT + 4])
        health = self.rx.health(data[-1, 0])
        if self.publish is not None:
            self.publish("plant/summary", {         # the end-of-run marker (palsctl record --until-end)
                "t_ns": self._stamp(data[-1, 0]), "manoeuvre": man.name, "rolled_over": rolled,
                "duration": float(data[-1, 0]),
                "roll_rms_deg": float(np.sqrt(np.mean(data[:, 7] ** 2)) * 180 / math.pi),
                "two_wheel_lifts": [[e.side, e.start, e.end] for e in events if e.kind == "two-wheel-lift"],
                "lockstep_misses": self.lockstep_misses, "command_timeouts": self.timeouts})
        return Result(self.vehicle, man, "palsctl over CAN", data, events, rolled, t_roll,
                      time.perf_counter() - wall0,
                      meta={"clock": self.clock, "lockstep_misses": self.lockstep_misses,
                            "command_timeouts": self.timeouts, "crc_errors": health.crc_errors,
                            "counter_errors": health.counter_errors,
                            "lost": sum(m.lost for m in health.messages.values()),
                            "overcurrent_trips": [int(n) for n in plant.act[:, L.A_TRIPS]],
                            "commands": self._cmd_state.accepted})
