"""``BatchController``: the daemon's ``ControlStep`` without a bus, for the batch
simulator (``plant_sim.sim.simulate``) and the studies built on it.

``update(measurements, t) -> 4 torques`` [N m]. Every input goes the way it goes
on the bench: each sensor message at its DBC cycle time, saturated and quantised
to its DBC resolution (``Receiver.on_values(..., quantise=True)``, in the
receive kernel: the values decoding its frame would give, as
``BusCodec.quantise_spec`` gives them, without packing bytes that cannot be
corrupted here) into the receive states, range checks included, so the step sees
what the daemon would see; then the same ControlStep runs: supervisor (INIT
window, ramps), mode handover, the shared estimator, the gate. A test pins the
torques to those of frames sent through the E2E checks.

With no configuration it runs the shipped defaults (``palsctl.config``, which a
test pins to ``systemd/palsctl.toml``: limits, gains, acceleration source,
safety). ``mode`` overrides ``control.mode``; ``gains``, a gain set, the
configuration's gains (the study's gain-set comparisons). Without a calibration
given it loads the configured one exactly as the daemon does
(``load_calibration_for``), in every mode: PID's torque does not depend on it,
but its degradation ladder does (the virtual anti-roll bar, a lost corner's
re-allocation; without one a lost corner is FAULT, zero torque on all four), so
a PID run without it would not be the daemon's. ``health_source``, if set (the
batch simulator sets it from the plant: ``plant_sim.vehicle.health_report``,
the bench node's rule), is called once per ``Actuator_Health`` frame for its
values, so the batch's daemon sees the drives' over-current trips and derating
as the bench's does; without it ``Actuator_Health`` goes out as "no fault"
(winding temperature 25 degC).
``withheld`` maps a message to the time [s] from which it is no longer
delivered (a lost sensor: the degradation ladder's studies and tests). ``reports``
maps a corner to (time [s], Actuator_Health fault bits) the actuator reports
from then on (an OVERCURRENT or SENSOR report: the fault tables' studies and
tests; lost corners are re-allocated through the calibration).

The estimator's kernels run compiled (numba, installed with the ``sim``
extra): the same functions the daemon interprets, to 1e-9 of each other
(tests/test_estimation.py).
"""

from __future__ import annotations

import dataclasses
import math

from ..config import Config
from ..contract import contract as default_contract
from ..control.feedforward import Calibration
from .step import GRID_EPS, ControlStep, InputReader, load_calibration_for

AMBIENT_C = 25.0


class BatchController:
    def __init__(self, config: Config | None = None, calibration: Calibration | None = None,
                 mode: str | None = None, gains: dict | None = None):
        config = config or Config()
        if mode is not None:
            config = dataclasses.replace(config, control=dataclasses.replace(config.control, mode=mode))
        self.config = config
        self.contract = c = default_contract()
        if calibration is None:
            calibration = load_calibration_for(config)
        self.step = ControlStep(config, calibration, c, compiled=True, gains=gains)
        self.reader = InputReader(config, c)
        codec = c.codec
        self._send = tuple(s for s in codec.messages if "PLANT" in s.senders and "PALSCTL" in s.receivers)
        self._due = [0.0] * len(self._send)     # per message of _send: the next frame's time [s]
        self._health = {sig: (0 if sig.startswith("Fault") else AMBIENT_C)
                        for sig in codec.spec("Actuator_Health").signals}
        self._t_prev = None
        self.withheld: dict[str, float] = {}
        self.reports: dict[str, tuple[float, int]] = {}
        self.health_source = None        # () -> Actuator_Health values, one call per frame (see the module doc)

    def _actuator_health(self, t: float) -> dict:
        """This Actuator_Health frame's values: the plant's report (or "no fault"),
        with the fault bits of ``reports`` in force at ``t`` added."""
        out = dict(self.health_source() if self.health_source is not None else self._health)
        for corner, (start, bits) in self.reports.items():
            if t >= start:
                out[f"Fault{corner}"] = int(out[f"Fault{corner}"]) | bits
        return out

    @property
    def period(self) -> float:
        """The configured control period [s] (``loop.rate_hz``), the simulator's too."""
        return self.step.period

    @property
    def mode(self) -> str:
        return self.config.control.mode

    def update(self, m, t: float, can_state: str = "error-active", overruns: int = 0,
               requests: tuple = ()) -> tuple:
        """One control period at time ``t`` [s] with the sensor sample ``m`` (SI,
        the ControllerInputs fields): the gated torque command [N m].
        ``can_state``, ``overruns``, ``requests``: as the daemon's loop passes
        them (``StepInputs``; the studies' scripts)."""
        c = self.contract
        rx = self.reader.rx
        due = self._due
        for i, spec in enumerate(self._send):
            if t + GRID_EPS >= due[i]:
                while due[i] <= t + GRID_EPS:
                    due[i] += spec.period
                name = spec.name
                values = self._actuator_health(t) if name == "Actuator_Health" else c.message_to_bus(name, m)
                if t < self.withheld.get(name, math.inf):
                    rx.on_values(name, values, t, quantise=True)
        dt = self.step.period if self._t_prev is None else t - self._t_prev
        self._t_prev = t
        return self.step(self.reader.read(t, dt, can_state, 0, overruns, requests)).torque
