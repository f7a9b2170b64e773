"""Accelerations from the driver's inputs, for the feedforward (paper section II-A:
"the vehicle's longitudinal and lateral acceleration ... are estimated according
to the steering wheel angle, longitudinal speed, gas pedal and brake pedal
position").

Lateral: the steady-state single-track gain with a fitted understeer curve,
    delta = (L / v^2 + K) ay + K3 ay^3,    delta = steering-wheel angle / ratio,
solved for ay (Newton), capped at the car's lateral limit, then passed through
the first-order lag ``lateral_lag`` fitted on the plant (how far the car's
lateral acceleration trails the steady-state gain; ~0.3 s here). Without it the
feedforward leads the chassis at every frequency and the sinusoid's roll rose
to 200-500 % of passive at 0.6-1 Hz; with it, 5-44 % (measured).
Longitudinal: the pedal maps of the drivetrain (torque- then power-limited
drive, brake torque capped at the ABS-limited deceleration) less drag and
rolling resistance.

Why not the IMU: the IMU sits at the chassis mass centre, which swings when the
actuators roll the body, so feedforward from the measured specific force closes a
fast loop through the actuators (measured on the plant: the sinusoid roll RMS
rose to 160-190 % of passive at 10 deg amplitude). Driver inputs lead the
chassis instead of following it, which is the point of the feedforward.

The arithmetic is ``control.input_kernel``'s (compiled in the wheel; the one
home of the pedal map, which the Kalman filter calls too);
``DriverInputModel`` is its thin Python side: ``update_inputs(v, t)`` over the
cycle's input vector (the step's), ``update(m, t)`` over any object with the
ControllerInputs fields (tests, offline tools).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import input_kernel
from .input_layout import N_VECTOR, NO, NS, PARAMS, check_vector


@dataclass(frozen=True)
class InputModelFacts:
    steering_ratio: float          # steering-wheel / road-wheel angle
    wheelbase: float               # [m]
    understeer: float              # K [rad per m/s^2]
    understeer_cubic: float        # K3 [rad per (m/s^2)^3]
    ay_max: float                  # [m/s^2] lateral limit used as a cap
    drive_accel_max: float         # [m/s^2] full throttle, torque-limited
    drive_power_per_mass: float    # [W/kg] full throttle, power-limited
    brake_accel_max: float         # [m/s^2] full pedal, ABS-limited
    drag_per_mass: float           # 0.5 rho Cd A / m [1/m]
    rolling_resistance: float      # [-]
    lateral_lag: float             # [s] first-order lag of the lateral estimate

    def array(self) -> np.ndarray:
        """The facts as the kernels' parameter array (``input_layout.PARAMS`` order, SI)."""
        return np.array([float(getattr(self, name)) for name in PARAMS])


class VectorInputs:
    """An estimator's two entries over a kernel binding (``_kernel``: ``bind``,
    ``load``; ``_own``: its own input vector; ``_v``: the vector bound):
    ``update_inputs(v, t)`` over the cycle's input vector, and ``update(m, t)``
    over the fields of ``m`` (any object with the ControllerInputs fields),
    loaded into ``_own``."""

    def _read(self, v: np.ndarray) -> None:
        """Bind ``v`` to the kernel (checked once: the kernels read it without bounds checks)."""
        if v is not self._v:
            check_vector(v)
            self._kernel.bind(v)
            self._v = v

    def update(self, m, t: float) -> tuple[float, float]:
        """``update_inputs`` over the fields of ``m``."""
        self._read(self._own)
        self._kernel.load(m)
        return self.update_inputs(self._own, t)


class DriverInputModel(VectorInputs):
    """Stateful (the lag): give each controller its own with ``fresh()``."""

    healthy = True            # open loop: nothing to check it against

    def __init__(self, f: InputModelFacts):
        self.f = f
        self._p = f.array()
        self._s, self._out = np.zeros(NS), np.zeros(NO)
        self._own = np.zeros(N_VECTOR)                       # update(m, t)'s vector
        self._kernel = input_kernel.Bound(self._p, self._s, self._out)
        self._v = None                                       # the vector bound to the kernel
        self.reset()

    def fresh(self) -> "DriverInputModel":
        return DriverInputModel(self.f)

    def reset(self) -> None:
        self._kernel.reset()

    def lateral(self, steering_wheel_angle: float, speed: float) -> float:
        """The understeer curve's steady-state lateral acceleration [m/s^2] (no lag)."""
        return input_kernel.lateral(steering_wheel_angle, speed, self._p)

    def longitudinal(self, throttle: float, brake: float, speed: float) -> float:
        """The pedal maps' longitudinal acceleration [m/s^2]."""
        return input_kernel.longitudinal(throttle, brake, speed, self._p)

    def update_inputs(self, v: np.ndarray, t: float) -> tuple[float, float]:
        """One cycle at ``t`` [s] over the input vector ``v`` (float64, FIELDS
        order, SI; bound to the kernel on first use, so hand the same array
        every cycle): (ax, ay) [m/s^2]."""
        self._read(v)
        return self._kernel.update(t)
