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

import numpy as np

from ..config import Config
from ..contract import contract as default_contract
from ..bus import rx_kernel as K
from ..control.feedforward import Calibration
from ..control.inputs import FIELDS
from .step import GRID_EPS, ControlStep, InputReader, load_calibration_for

AMBIENT_C = 25.0
WITHHELD = K.OFFER_TIME_COLUMNS.index("withheld_from")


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
        rx = self.reader.rx
        # the plant's messages to the controller, each on its DBC cycle time from t = 0 (the receive
        # kernel's offer_due: the sensor messages' values straight from the sample vector)
        self._send = tuple(s for s in c.codec.messages if "PLANT" in s.senders and "PALSCTL" in s.receivers)
        offers = np.zeros((len(self._send), len(K.OFFER_COLUMNS)), np.int64)
        self._times = np.zeros((len(self._send), len(K.OFFER_TIME_COLUMNS)))
        field, factor = np.zeros(len(rx.val), np.int64), np.ones(len(rx.val))
        for j, spec in enumerate(self._send):
            plan = {signal: (FIELDS.index(f), k) for signal, f, k in c.bus_fields(spec.name)}
            if plan and set(plan) != set(spec.signals):
                raise ValueError(f"{spec.name}: signals {sorted(set(spec.signals) - set(plan))} carry no input")
            offers[j] = rx.index(spec.name), bool(plan)
            self._times[j] = 0.0, spec.period, math.inf
            row = rx.states[spec.name].rows.start
            for i, signal in enumerate(spec.signals if plan else ()):
                field[row + i], factor[row + i] = plan[signal]
        self._sample = self._own = np.zeros(len(FIELDS))      # the sample vector offer_due reads; update's copy
        self.offers = (offers, self._times, field, factor, self._sample)     # offer_due's schedule, bound
        rx.kernel.bind_offers(*self.offers)
        self._offer_due = rx.kernel.offer_due
        self._health = {sig: (0 if sig.startswith("Fault") else AMBIENT_C)
                        for sig in c.codec.spec("Actuator_Health").signals}
        self._t_prev = None
        self._withheld: dict[str, float] = {}
        self.reports: dict[str, tuple[float, int]] = {}
        self.health_source = None        # () -> Actuator_Health values, one call per frame (see the module doc)

    @property
    def withheld(self) -> dict[str, float]:
        """message -> the time [s] from which it is no longer delivered (set as a whole)."""
        return self._withheld

    @withheld.setter
    def withheld(self, withheld: dict[str, float]) -> None:
        self._withheld = dict(withheld)
        for j, spec in enumerate(self._send):
            self._times[j, WITHHELD] = self._withheld.get(spec.name, math.inf)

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
        the ControllerInputs fields in their order): the gated torque command
        [N m]. ``can_state``, ``overruns``, ``requests``: as the daemon's loop
        passes them (``StepInputs``; the studies' scripts)."""
        self._own[:] = m
        return self.update_vector(self._own, t, can_state, overruns, requests)

    def update_vector(self, v: np.ndarray, t: float, can_state: str = "error-active", overruns: int = 0,
                      requests: tuple = ()) -> tuple:
        """``update`` of the sample vector ``v`` (float64, the ControllerInputs
        fields' order; read in place: ``SensorModel.sample_vector``'s array)."""
        if v is not self._sample:
            self._bind_sample(v)
        python = self._offer_due(t, GRID_EPS)
        if python:
            if python < 0:
                raise ValueError(f"a NaN among the sensor values at t = {t} s: {v.tolist()}")
            for j, spec in enumerate(self._send):
                if python >> j & 1:
                    self.reader.rx.on_values(spec.name, self._actuator_health(t), t, quantise=True)
        dt = self.step.period if self._t_prev is None else t - self._t_prev
        self._t_prev = t
        return self.step.cycle(self.reader, t, dt, can_state, 0, overruns, requests).torque

    def _bind_sample(self, v: np.ndarray) -> None:
        """Read the sensor values from ``v`` from now on (offer_due's sample vector)."""
        if v.dtype != np.float64 or v.shape != (len(FIELDS),) or not v.flags.c_contiguous:
            raise ValueError(f"a sample vector is {len(FIELDS)} contiguous float64, got {v.dtype} {v.shape}")
        offers, times, field, factor, _ = self.offers
        self.offers = (offers, times, field, factor, v)
        self.reader.rx.kernel.bind_offers(*self.offers)
        self._sample = v
