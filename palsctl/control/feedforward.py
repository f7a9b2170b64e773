"""Feedforward compensation of the vertical tyre-force increments (paper section II).

Both models give the four tyre-load increments dF_i [N] (FL, FR, RL, RR) that
longitudinal and lateral acceleration (and aero downforce) cause; the actuators
supply them in advance, converted to rocker torque through the leverage
beta_i(z_H) = dF_tz / dT_RC at the measured suspension compression:
    T_FF,i = dF_i / beta(s_i),   beta(s) = beta0 + beta1 s + beta2 s^2.

* ``SteadyStateModel`` -- eqs. (1)-(5) from the vehicle parameters (OCD 57/43).
  Signs: braking (ax < 0) loads the front, a left turn (ay > 0) loads the right.
* ``FittedModel`` -- the paper's nonlinear-simulation fit: a third-order
  polynomial in ay and a first-order one in ax per corner, fitted on the plant.

Everything vehicle-specific comes from the calibration file that ``plant-sim fit``
writes from the one vehicle parameter source; ``load_calibration`` refuses a file
that is missing, of another format version, for another vehicle, or non-finite.

The models' and beta's arithmetic is ``law_kernel``'s (``delta_fz``,
``leverage``): the laws run it compiled; the models here pack their
coefficients into a law's parameter array (``pack``) and evaluate it for the
offline tools (``delta_fz``).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..contract import contract
from ..errors import PalsError
from ..estimation.facts import EstimatorFacts
from . import law_kernel
from .input_model import DriverInputModel, InputModelFacts

FORMAT = "pals-calibration"
VERSION = 3          # 2: adds the estimator section; 3: the passive car's anti-roll bars


class CalibrationError(PalsError):
    """The calibration file cannot be used; feedforward modes must not start."""


@dataclass(frozen=True)
class VehicleFacts:
    """What eqs. (1)-(5) and the beta conversion need, SI units."""

    sprung_mass: float
    cg_height: float
    unsprung_mass_front: float
    unsprung_mass_rear: float
    wheel_radius_front: float
    wheel_radius_rear: float
    a_front: float
    b_rear: float
    track_front: float
    track_rear: float
    ocd_rear: float
    downforce_front: float
    downforce_rear: float
    beta0: float
    beta1: float
    beta2: float
    torque_continuous: tuple[float, float, float, float]
    torque_peak: tuple[float, float, float, float]
    anti_roll_bar_front: float          # the passive car's bar roll stiffness [N m/rad] (virtual bar)
    anti_roll_bar_rear: float

    def beta(self, s: float) -> float:
        """Leverage [N per N m] at compression ``s`` [m]."""
        return law_kernel.leverage(self.beta0, self.beta1, self.beta2, s)


class _Model:
    """A feedforward model's coefficients in a law's parameter array (``law_kernel``'s layout)."""

    def pack(self, p) -> None:
        """This model's coefficients and the vehicle's leverage and aero into ``p``."""
        raise NotImplementedError

    def _bind(self) -> None:
        self._p, self._out = law_kernel.params(), np.zeros(4)
        self.pack(self._p)

    def delta_fz(self, ax: float, ay: float, speed: float) -> tuple[float, float, float, float]:
        """The tyre-load increments [N] (FL, FR, RL, RR) at ``ax``, ``ay`` [m/s^2] and ``speed`` [m/s]."""
        law_kernel.delta_fz(self._p, ax, ay, speed, self._out, 0)
        return tuple(self._out.tolist())


class SteadyStateModel(_Model):
    """Eqs. (1)-(5). Signs: braking (ax < 0) loads the front, a left turn (ay > 0) the right."""

    def __init__(self, v: VehicleFacts):
        self.v = v
        moment = v.sprung_mass * v.cg_height + 2.0 * (
            v.unsprung_mass_front * v.wheel_radius_front + v.unsprung_mass_rear * v.wheel_radius_rear)
        self.kx = moment / (2.0 * (v.a_front + v.b_rear))      # eq. (3) [N per m/s^2]
        self.ky_front = (1.0 - v.ocd_rear) * moment / v.track_front   # eq. (4)
        self.ky_rear = v.ocd_rear * moment / v.track_rear
        self._bind()

    def pack(self, p) -> None:
        law_kernel.pack_facts(p, self.v)
        law_kernel.pack_steady_state(p, self.kx, self.ky_front, self.ky_rear)


@dataclass(frozen=True)
class CornerFit:
    ay: tuple[float, float, float]      # c1, c2, c3 of dF = c1 ay + c2 ay^2 + c3 ay^3
    ax: float                           # dF = k ax


class FittedModel(_Model):
    """The nonlinear-simulation fit (third order in ay, first order in ax, per
    corner) plus the aero term of eq. (5). The fit is made turning left
    (ay >= 0); a right turn uses the mirror image (left and right corners
    swapped). Beyond the fitted range the cubic continues along its end
    tangent (a cubic extrapolated far would run away)."""

    def __init__(self, v: VehicleFacts, corners: tuple[CornerFit, CornerFit, CornerFit, CornerFit],
                 ay_range: tuple[float, float], ax_range: tuple[float, float]):
        self.v = v
        self.corners = corners
        self.ay_range = ay_range
        self.ax_range = ax_range
        self._bind()

    def pack(self, p) -> None:
        law_kernel.pack_facts(p, self.v)
        law_kernel.pack_fitted(p, self.corners, self.ay_range[1])


@dataclass(frozen=True)
class Calibration:
    vehicle_id: str
    facts: VehicleFacts
    fitted: FittedModel
    steady_state: SteadyStateModel
    inputs: DriverInputModel
    estimator: EstimatorFacts
    source: dict


def _finite(name: str, x) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise CalibrationError(f"{name}: expected a number, got {x!r}") from None
    if not math.isfinite(v):
        raise CalibrationError(f"{name}: non-finite value {x!r}")
    return v


def parse_calibration(doc: dict, vehicle_id: str, where: str = "calibration") -> Calibration:
    """Validate a calibration document (see ``plant-sim fit``)."""
    if doc.get("format") != FORMAT:
        raise CalibrationError(f"{where}: not a {FORMAT} file")
    if doc.get("version") != VERSION:
        raise CalibrationError(f"{where}: version {doc.get('version')!r}, this palsctl reads version {VERSION}")
    vid = doc.get("vehicle", {}).get("id")
    if vid != vehicle_id:
        raise CalibrationError(f"{where}: fitted for vehicle {vid!r}, this controller is configured for {vehicle_id!r}")
    try:
        f = doc["vehicle"]["facts"]
        facts = VehicleFacts(**{k: (tuple(_finite(f"{where}: vehicle.facts.{k}[{j}]", e) for j, e in enumerate(f[k]))
                                    if isinstance(f[k], list) else _finite(f"{where}: vehicle.facts.{k}", f[k]))
                                for k in VehicleFacts.__dataclass_fields__})
        fit = doc["fit"]
        corners = []
        for i, name in enumerate(contract().corners):
            ay = tuple(_finite(f"{where}: fit.ay.{name}[{j}]", c) for j, c in enumerate(fit["ay"]["coefficients"][name]))
            if len(ay) != 3:
                raise CalibrationError(f"{where}: fit.ay.{name}: expected 3 coefficients (ay, ay^2, ay^3)")
            corners.append(CornerFit(ay, _finite(f"{where}: fit.ax.{name}", fit["ax"]["coefficients"][name])))
        im = doc["input_model"]
        inputs = InputModelFacts(**{k: _finite(f"{where}: input_model.{k}", im[k])
                                    for k in InputModelFacts.__dataclass_fields__})
        est = doc["estimator"]
        estimator = EstimatorFacts(**{k: _finite(f"{where}: estimator.{k}", est[k])
                                      for k in EstimatorFacts.__dataclass_fields__})
        ay_range = tuple(_finite(f"{where}: fit.ay.valid_range", x) for x in fit["ay"]["valid_range"])
        ax_range = tuple(_finite(f"{where}: fit.ax.valid_range", x) for x in fit["ax"]["valid_range"])
    except KeyError as exc:
        raise CalibrationError(f"{where}: missing field {exc.args[0]!r}") from None
    except TypeError as exc:
        raise CalibrationError(f"{where}: malformed: {exc}") from None
    if facts.beta(0.0) <= 0.0:
        raise CalibrationError(f"{where}: vehicle.facts.beta0 must be positive")
    if facts.anti_roll_bar_front < 0.0 or facts.anti_roll_bar_rear < 0.0:
        raise CalibrationError(f"{where}: vehicle.facts.anti_roll_bar_front/rear must not be negative")
    if inputs.steering_ratio <= 0 or inputs.wheelbase <= 0 or inputs.ay_max <= 0:
        raise CalibrationError(f"{where}: input_model: steering_ratio, wheelbase and ay_max must be positive")
    for k in EstimatorFacts.__dataclass_fields__:
        if getattr(estimator, k) <= 0:
            raise CalibrationError(f"{where}: estimator.{k} must be positive")
    return Calibration(vid, facts, FittedModel(facts, tuple(corners), ay_range, ax_range),
                       SteadyStateModel(facts), DriverInputModel(inputs), estimator, doc)


def load_calibration(path: str | Path, vehicle_id: str) -> Calibration:
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise CalibrationError(f"calibration file {path} not found") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise CalibrationError(f"{path}: unreadable: {exc}") from None
    return parse_calibration(doc, vehicle_id, str(path))


def default_calibration_path() -> Path:
    return Path(__file__).resolve().parent.parent / "data" / "calibration.json"


class ActuatorRatings(NamedTuple):
    """The actuators' LSS torque ratings [N m] per corner (FL, FR, RL, RR)."""

    peak: tuple[float, float, float, float]
    continuous: tuple[float, float, float, float]


@lru_cache(maxsize=None)
def actuator_ratings(path: str = "") -> ActuatorRatings:
    """The ratings in the calibration at ``path`` (empty: the packaged one), which
    ``plant-sim fit`` writes from the vehicle's parameter file, their one home:
    the daemon's torque limits and the monitor's scale come from here, never
    from a literal."""
    where = path or str(default_calibration_path())
    try:
        facts = json.loads(Path(where).read_text())["vehicle"]["facts"]
        peak, cont = (tuple(_finite(f"{where}: vehicle.facts.{k}", x) for x in facts[k])
                      for k in ("torque_peak", "torque_continuous"))
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise CalibrationError(f"{where}: no actuator ratings (vehicle.facts.torque_peak/continuous): {exc}") from None
    if len(peak) != 4 or len(cont) != 4 or not all(0.0 < c <= p for p, c in zip(peak, cont)):
        raise CalibrationError(f"{where}: actuator ratings need 4 corners with 0 < continuous <= peak")
    return ActuatorRatings(peak, cont)
