"""What the controller reads each cycle: the sensor values as the bus delivers
them, converted once to SI. Field names are the plant simulator's
``Measurements`` (a test pins the two together), so the batch simulator hands
its samples straight in."""

from __future__ import annotations

import math
from typing import NamedTuple

from .input_kernel import imu_ax, imu_ay


class ControllerInputs(NamedTuple):
    accel_x: float            # specific force, body x [m/s^2]
    accel_y: float            # specific force, body y (left) [m/s^2]
    accel_z: float            # specific force, body z (up) [m/s^2]
    roll_rate: float          # [rad/s]
    pitch_rate: float         # nose up + [rad/s]
    yaw_rate: float           # [rad/s]
    roll: float               # right side down + [rad]
    pitch: float              # nose up + [rad]
    height_fl: float          # suspension compression from design height [m]
    height_fr: float
    height_rl: float
    height_rr: float
    steering_wheel_angle: float   # [rad], left +
    steering_wheel_rate: float    # [rad/s]
    throttle: float           # 0..1
    brake: float              # 0..1
    vehicle_speed: float      # [m/s]
    meas_torque_fl: float     # measured LSS torque [N m]
    meas_torque_fr: float
    meas_torque_rl: float
    meas_torque_rr: float


FIELDS = ControllerInputs._fields


def all_finite(m) -> bool:
    """True when every field of ``m`` is a finite number (a NaN or an infinity
    anywhere makes the sum non-finite; tuples sum in C)."""
    if isinstance(m, tuple):
        return math.isfinite(sum(m))
    return all(math.isfinite(getattr(m, f)) for f in FIELDS)


def kinematic_accelerations(m) -> tuple[float, float]:
    """(ax, ay) [m/s^2] of the body from the IMU's specific force with gravity
    removed using the AHRS attitude (pitch nose up +, roll right side down +):
    ``input_kernel``'s arithmetic, which the Kalman kernel runs over the input vector."""
    return imu_ax(m.accel_x, m.pitch), imu_ay(m.accel_y, m.roll, m.pitch)
