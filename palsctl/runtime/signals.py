"""Bus values (DBC engineering units) to the controller's SI inputs, in one place."""

from __future__ import annotations

import math

from ..control.inputs import ControllerInputs

D2R = math.pi / 180.0

# ControllerInputs field -> (message, signal, factor to SI)
INPUT_MAP = {
    "accel_x": ("IMU_Accel", "AccelX", 1.0),
    "accel_y": ("IMU_Accel", "AccelY", 1.0),
    "accel_z": ("IMU_Accel", "AccelZ", 1.0),
    "roll_rate": ("IMU_Rate", "RollRate", D2R),
    "pitch_rate": ("IMU_Rate", "PitchRate", D2R),
    "yaw_rate": ("IMU_Rate", "YawRate", D2R),
    "roll": ("IMU_Attitude", "Roll", D2R),
    "pitch": ("IMU_Attitude", "Pitch", D2R),
    "height_fl": ("Ride_Height", "HeightFL", 1e-3),
    "height_fr": ("Ride_Height", "HeightFR", 1e-3),
    "height_rl": ("Ride_Height", "HeightRL", 1e-3),
    "height_rr": ("Ride_Height", "HeightRR", 1e-3),
    "steering_wheel_angle": ("Steering", "SteeringWheelAngle", D2R),
    "steering_wheel_rate": ("Steering", "SteeringWheelRate", D2R),
    "throttle": ("Driver_Pedals", "Throttle", 0.01),
    "brake": ("Driver_Pedals", "Brake", 0.01),
    "vehicle_speed": ("Driver_Pedals", "VehicleSpeed", 1.0 / 3.6),
    "meas_torque_fl": ("Actuator_Status", "MeasTorqueFL", 1.0),
    "meas_torque_fr": ("Actuator_Status", "MeasTorqueFR", 1.0),
    "meas_torque_rl": ("Actuator_Status", "MeasTorqueRL", 1.0),
    "meas_torque_rr": ("Actuator_Status", "MeasTorqueRR", 1.0),
}
assert tuple(INPUT_MAP) == ControllerInputs._fields


def controller_inputs(values_of) -> ControllerInputs:
    """Build the inputs from ``values_of(message) -> dict | None``; a message never
    received gives NaN for its fields (the controller treats the cycle as invalid)."""
    cache = {}
    out = []
    for msg, sig, k in INPUT_MAP.values():
        if msg not in cache:
            cache[msg] = values_of(msg)
        vals = cache[msg]
        out.append(vals[sig] * k if vals is not None else math.nan)
    return ControllerInputs._make(out)


def inputs_to_bus(m) -> dict:
    """The inverse, for peers that send the sensor set (plant node, tests):
    {message: {signal: value in DBC units}}."""
    out: dict = {}
    for field, (msg, sig, k) in INPUT_MAP.items():
        out.setdefault(msg, {})[sig] = getattr(m, field) / k
    return out
