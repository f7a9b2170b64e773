"""Acceleration estimation for the feedforward: one object per controller with
``update(inputs, t) -> (ax, ay)`` [m/s^2] and a ``healthy`` flag.

Sources (``control.accel_source``):
* ``kalman`` (default) -- ``kalman.AccelerationKF``: single-track model driven by
  steering, speed and pedals, fused with the IMU, sensor lag inverted;
* ``driver`` -- the calibration's ``DriverInputModel`` alone (steady-state gain
  with a fitted lag: the paper's section II-A taken literally);
* ``imu`` -- the IMU's specific force with gravity removed, as measured.

Each also has ``update_inputs(v, t)``: the same over the cycle's input vector
(the rx kernel's, ``control.inputs.FIELDS`` order, SI), the step's entry.
"""

from __future__ import annotations

from ..control.input_kernel import imu_ax, imu_ay
from ..control.input_layout import V_ACCEL_X, V_ACCEL_Y, V_PITCH, V_ROLL
from ..control.inputs import kinematic_accelerations

SOURCES = ("kalman", "driver", "imu")


class ImuAccelerations:
    """The raw IMU (gravity removed with the AHRS attitude)."""

    healthy = True

    def update(self, m, t: float) -> tuple[float, float]:
        return kinematic_accelerations(m)

    def update_inputs(self, v, t: float) -> tuple[float, float]:
        """``update`` over the input vector ``v``."""
        pitch = v.item(V_PITCH)
        return imu_ax(v.item(V_ACCEL_X), pitch), imu_ay(v.item(V_ACCEL_Y), v.item(V_ROLL), pitch)

    def reset(self) -> None:
        pass


def make_estimator(source: str, calibration, dt: float, compiled: bool = False):
    """The estimator for ``source``; ``compiled``: the Kalman filter's kernels
    through numba when installed and the wheel's Cython extension is not built
    (the batch simulator in a checkout; where the extension is built, the
    daemon and the batch both run it)."""
    if source not in SOURCES:
        raise ValueError(f"accel_source: {source!r} not one of {', '.join(SOURCES)}")
    if source == "imu":
        return ImuAccelerations()
    if source == "driver":
        return calibration.inputs.fresh()
    from .kalman import from_calibration
    return from_calibration(calibration, dt, compiled)
