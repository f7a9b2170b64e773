"""Batch runner: ``simulate(vehicle, manoeuvre, controller=None) -> Result``.

The loop owns time. Every control period it asks the manoeuvre's driver program
for steering and pedals, samples the sensors, asks the controller (any object
with ``update(measurements, t)`` returning four LSS torques [N m], or an object
with a ``total`` attribute holding them; one with ``update_vector(v, t)``, the
daemon's step in ``palsctl.runtime.batch``, reads the sensors' array in place
and returns its gated torques) and advances the compiled plant by whole plant
steps. With ``controller=None`` the actuators get zero torque.

Per period the driver program and the controller run as Python, the sensors as
one compiled call, and the plant's inputs, the log row, the rollover check and
the plant's sub-steps as another (``_period``); the machine code of both is
loaded before the run's clock starts (``wall_time``: the loop alone).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from palsctl.contract import contract as default_contract

from .vehicle import layout as L
from .scenarios.driver import Observation
from .compiled import load
from .errors import DivergenceError, InputError
from .vehicle.events import Interval, RolloverDetector, lift_events, rolls_over
from .vehicle.faults import HEALTHY, ActuatorSetup
from .vehicle.health_report import ActuatorHealthReport
from .vehicle.model import advance
from .vehicle.params import Vehicle
from .vehicle.plant import PLANT_DT, Plant, apply_inputs
from .vehicle.sensors import SensorModel

_C4 = [c.lower() for c in L.CORNERS]
# per corner: tyre forces, travel, wheel lift, LSS torque commanded / delivered /
# limit [N m], power at the rocker delivered (p_mech), commanded (p_cmd: the
# command times the rocker rate) and absorbed from the suspension when back-driven
# (p_abs = max(0, -p_mech)), electrical power from the link (p_elec), copper loss
# (p_loss) [W], winding temperature, wheel spin, inverter mode in force (INV_*)
_CORNER_CHANNELS = ("fz", "fx", "fy", "s", "lift", "t_cmd", "t_lss", "t_lim", "p_mech", "p_elec", "temp",
                    "omega", "p_cmd", "p_abs", "p_loss", "mode")
LOG_CHANNELS = (
    ["t", "x", "y", "psi", "vx", "vy", "yaw_rate", "roll", "pitch", "roll_rate", "pitch_rate",
     "z", "ax", "ay", "az", "delta", "steer", "throttle", "brake"]
    + [f"{q}_{c}" for q in _CORNER_CHANNELS for c in _C4]
)
_COL = {name: k for k, name in enumerate(LOG_CHANNELS)}
_Q4 = {q: _COL[f"{q}_fl"] for q in _CORNER_CHANNELS}
_FZ, _FX, _FY, _S, _LIFT, _TCMD, _TLSS, _TLIM, _PM, _PE, _TEMP, _OM, _PC, _PA, _PL, _MODE = (
    _Q4[q] for q in _CORNER_CHANNELS)


@njit(cache=True, error_model="numpy")
def _fill_row(row, t, x, aux, act, p, u, t_cmd):
    row[0] = t
    row[1] = x[L.X]
    row[2] = x[L.Y]
    row[3] = x[L.PSI]
    row[4] = x[L.VX]
    row[5] = x[L.VY]
    row[6] = x[L.R]
    row[7] = x[L.PHI]
    row[8] = x[L.THETA]
    row[9] = x[L.DPHI]
    row[10] = x[L.DTHETA]
    row[11] = x[L.Z]
    row[12] = aux[L.O_AX]
    row[13] = aux[L.O_AY]
    row[14] = aux[L.O_AZ]
    row[15] = aux[L.O_DELTA]
    row[16] = u[L.U_STEER]
    row[17] = u[L.U_THROTTLE]
    row[18] = u[L.U_BRAKE]
    for i in range(4):
        row[_FZ + i] = aux[L.O_FZ + i]
        row[_FX + i] = aux[L.O_FX + i]
        row[_FY + i] = aux[L.O_FY + i]
        row[_S + i] = aux[L.O_S + i]
        row[_LIFT + i] = x[L.ZU + i] - p[L.C_R0 + i]
        row[_TCMD + i] = t_cmd[i]
        row[_TLSS + i] = aux[L.O_TLSS + i]
        row[_TLIM + i] = aux[L.O_TLIM + i]
        row[_PM + i] = aux[L.O_PMECH + i]
        row[_PE + i] = aux[L.O_PELEC + i]
        row[_TEMP + i] = act[i, L.A_TEMP]
        row[_OM + i] = x[L.OMEGA + i]
        row[_PC + i] = t_cmd[i] * aux[L.O_ROCKER_RATE + i]
        row[_PA + i] = max(0.0, -aux[L.O_PMECH + i])
        row[_PL + i] = aux[L.O_PLOSS + i]
        row[_MODE + i] = aux[L.O_MODE + i]


@njit(cache=True, error_model="numpy")
def _period(x, act, p, u, t_cmd, aux, data, k, t, steer, throttle, brake, t0, t1, t2, t3, limits, dt,
            n_steps):
    """One control period of ``simulate`` after the driver and the controller,
    compiled: the plant's inputs (``apply_inputs``), the log row ``data[k]`` at
    time ``t`` [s], the rollover check (``limits``: the RolloverDetector's), then
    ``n_steps`` plant steps of ``dt`` [s] (the caller asks for none after the
    last row; after a rollover that ends the run it drops them). Returns
    (inputs accepted, rolled over, steps done, and the robot driver's next
    observation: vx [m/s], yaw rate [rad/s], roll rate [rad/s], lateral
    acceleration [m/s^2]); refused inputs change nothing."""
    if not apply_inputs(u, t_cmd, steer, throttle, brake, t0, t1, t2, t3):
        return False, False, 0, 0.0, 0.0, 0.0, 0.0
    _fill_row(data[k], t, x, aux, act, p, u, t_cmd)
    lifted = (aux[L.O_FZ] <= 0 and aux[L.O_FZ + 2] <= 0) or (aux[L.O_FZ + 1] <= 0 and aux[L.O_FZ + 3] <= 0)
    rolled = rolls_over(limits, x[L.PHI], x[L.DPHI], lifted)
    done = advance(x, act, p, u, t_cmd, dt, n_steps, aux) if n_steps > 0 else 0
    return True, rolled, done, x[L.VX], x[L.R], x[L.DPHI], aux[L.O_AY]


@dataclass
class Result:
    """A run: time series (``result["roll"]``, ``result.t``), events, metadata."""

    vehicle: Vehicle
    manoeuvre: object
    controller: str
    data: np.ndarray                       # [n, len(LOG_CHANNELS)]
    events: list[Interval]
    rolled_over: bool
    rollover_time: float | None
    wall_time: float
    meta: dict = field(default_factory=dict)

    @property
    def t(self) -> np.ndarray:
        return self.data[:, 0]

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in _COL:
            raise KeyError(f"unknown channel {name!r}; known: {', '.join(LOG_CHANNELS)}")
        return self.data[:, _COL[name]]

    def corners(self, quantity: str) -> np.ndarray:
        """[n, 4] array of a per-corner quantity (fz, fx, fy, s, lift, t_cmd, ...)."""
        k = _Q4[quantity]
        return self.data[:, k:k + 4]

    @property
    def channels(self) -> dict[str, np.ndarray]:
        return {name: self.data[:, k] for name, k in _COL.items()}

    @property
    def realtime_factor(self) -> float:
        return float(self.t[-1] / self.wall_time) if self.wall_time > 0 else float("inf")

    def save_npz(self, path) -> None:
        """Every channel as a named array (events and summary go to summary.json)."""
        np.savez_compressed(path, **self.channels)

    def save_csv(self, path) -> None:
        np.savetxt(path, self.data, delimiter=",", header=",".join(LOG_CHANNELS), comments="")


def _torques(out) -> tuple:
    total = getattr(out, "total", out)
    vals = tuple(map(float, total))
    if len(vals) != 4:
        raise InputError(f"controller returned {len(vals)} torques, expected 4")
    t0, t1, t2, t3 = vals
    if not (math.isfinite(t0) and math.isfinite(t1) and math.isfinite(t2) and math.isfinite(t3)):
        raise InputError(f"controller returned a non-finite torque command {vals}")
    return vals


class MeasurementLog:
    """A controller for ``simulate`` that keeps every ``(t, measurements)`` it is
    given -- what a controller saw, for replaying through estimators and
    benchmarks -- and passes them on to ``controller`` (zero torque without one)."""

    def __init__(self, controller=None):
        self.controller = controller
        self.samples: list = []

    def update(self, m, t: float):
        self.samples.append((t, m))
        return self.controller.update(m, t) if self.controller is not None else (0.0, 0.0, 0.0, 0.0)


def _control_period(controller, given: float | None) -> float:
    """The loop period [s] of a run: the controller's configured one, else
    ``given``, else the shipped configuration's; a ``given`` that contradicts
    the controller's is refused."""
    own = getattr(controller, "period", None)
    if own is not None and given is not None and abs(own - given) > 1e-12:
        raise InputError(f"control_period: {given} s, but the controller is configured for {own} s")
    if own is not None:
        return own
    if given is not None:
        return given
    from palsctl.config import default_period
    return default_period()


def simulate(vehicle: Vehicle, manoeuvre, controller=None, *, dt: float = PLANT_DT,
             control_period: float | None = None, actuator_model: str = "pmsm",
             sensors: bool = True, seed: int = 0, stop_on_rollover: bool = True,
             actuators: ActuatorSetup = HEALTHY, progress=None) -> Result:
    """Run ``manoeuvre`` on ``vehicle`` with ``controller`` (None: zero torque).

    ``sensors=False`` gives the controller noise-free, undelayed measurements.
    ``actuators`` injects actuator faults and per-corner fail-safes (see
    ``plant_sim.vehicle.faults``).
    ``progress``, if given, is called with the fraction done (0..1) now and then.
    ``control_period`` [s]: None takes the controller's own (``controller.period``,
    the daemon's configured loop period) or, without one, the shipped
    configuration's (``palsctl.config.LoopConfig.period``).
    A diverging state raises DivergenceError; a non-finite controller output
    raises InputError.
    """
    control_period = _control_period(controller, control_period)
    n_sub = int(round(control_period / dt))
    if n_sub < 1 or abs(n_sub * dt - control_period) > 1e-9:
        raise InputError(f"control_period: {control_period} s is not a whole number of plant steps of {dt} s")
    plant = Plant(vehicle, dt, actuator_model, speed=manoeuvre.initial_speed, actuators=actuators)
    program = manoeuvre.driver(vehicle, control_period)
    sense = SensorModel(vehicle.sensors, control_period, seed, enabled=sensors) if controller else None
    rollover = RolloverDetector(vehicle)
    if controller is not None and hasattr(controller, "health_source"):   # the daemon's step: it hears the drives
        controller.health_source = ActuatorHealthReport(plant, default_contract())
    vector = hasattr(controller, "update_vector")
    n = int(math.ceil(manoeuvre.duration / control_period)) + 1
    data = np.zeros((n, len(LOG_CHANNELS)))
    zero = (0.0, 0.0, 0.0, 0.0)
    x, aux = plant.x, plant.aux
    rolled, t_roll, k_end = False, None, n
    meta = {"dt": dt, "control_period": control_period, "actuator_model": actuator_model,
            "seed": seed, "sensors": sensors, "actuators": actuators}
    obs = Observation(float(x[L.VX]), float(x[L.R]), float(x[L.DPHI]), float(aux[L.O_AY]))
    act, p, u, t_cmd, limits = plant.act, plant.p, plant.u, plant.t_cmd, rollover.limits
    load(_period, x, act, p, u, t_cmd, aux, data, 0, 0.0, *(0.0,) * 7, limits, dt, n_sub)
    if sense is not None:
        sense.load(plant)
    wall0 = time.perf_counter()
    for k in range(n):
        t = k * control_period
        cmd = program.command(t, obs)
        steer, throttle, brake = cmd.steer, cmd.throttle, cmd.brake
        torque = zero
        if vector:            # the daemon's step: the sample vector in place, its gated (finite) torques
            torque = controller.update_vector(sense.sample_vector(plant, steer, throttle, brake), t)
        elif controller is not None:
            torque = _torques(controller.update(sense.sample(plant, steer, throttle, brake), t))
        n_steps = 0 if k == n - 1 else n_sub
        if n_steps:
            plant.start_due_faults()
        ok, rolled_now, done, *next_obs = _period(x, act, p, u, t_cmd, aux, data, k, t, steer, throttle, brake,
                                                  *torque, limits, dt, n_steps)
        if not ok:
            plant.refuse_inputs(steer, throttle, brake, torque)
        if rolled_now:
            rolled, t_roll = True, t
            if stop_on_rollover:
                k_end = k + 1
                break
        if not n_steps:
            break
        try:
            plant.advanced(done, n_steps)
        except DivergenceError as exc:
            partial = _result(vehicle, manoeuvre, controller, data[:k + 1], rolled, t_roll, wall0,
                              dict(meta, diverged_at=exc.t))
            raise DivergenceError(f"{manoeuvre.name}: {exc}", exc.t, result=partial) from None
        obs = Observation(*next_obs)
        if progress is not None and k % 500 == 0:
            progress(k / n)
    if progress is not None:
        progress(1.0)
    return _result(vehicle, manoeuvre, controller, data[:k_end], rolled, t_roll, wall0, meta)


def _result(vehicle, manoeuvre, controller, data, rolled, t_roll, wall0, meta) -> Result:
    """The run's Result from its logged rows (events found in them)."""
    name = type(controller).__name__ if controller is not None else "none"
    events = lift_events(data[:, 0], data[:, _FZ:_FZ + 4], data[:, _LIFT:_LIFT + 4])
    return Result(vehicle, manoeuvre, name, data, events, rolled, t_roll, time.perf_counter() - wall0, meta=meta)
