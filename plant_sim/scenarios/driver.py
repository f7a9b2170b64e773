"""The robot driver: a speed PI on the pedals and steering programs.

A driver sees the plant's truth (a test robot has its own instruments); it never
sees the controller. Each manoeuvre (``manoeuvres``) hands the runner a small
``DriverProgram`` whose ``command(t, obs)`` returns the steering-wheel angle
[rad] and the pedals (0..1).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from ..vehicle.params import Vehicle


class Observation(NamedTuple):
    """What the robot driver measures (truth), SI units. A named tuple: one
    is built every control period."""

    speed: float        # forward speed [m/s]
    yaw_rate: float     # [rad/s]
    roll_rate: float    # [rad/s]
    lateral_acceleration: float  # [m/s^2]


class DriverCommand(NamedTuple):
    """The robot driver's command for one control period."""

    steer: float        # steering-wheel angle [rad]
    throttle: float     # 0..1
    brake: float        # 0..1


class SpeedController:
    """PI on speed with reference feed-forward, split into throttle and brake.

    The acceleration demand is mapped to the pedals with the car's nominal
    full-pedal accelerations (a driver knows their car to that extent); the
    integral is clamped so a saturated pedal cannot wind it up.
    """

    def __init__(self, vehicle: Vehicle, kp: float = 1.5, ki: float = 0.6):
        m = vehicle.total_mass
        r = vehicle.front.wheel_radius
        self.a_drive = vehicle.powertrain.drive_torque_max / (r * m)
        self.a_brake = 2 * (vehicle.front.brake_torque_max + vehicle.rear.brake_torque_max) / (r * m)
        self.drag = 0.5 * vehicle.aero.air_density * vehicle.aero.drag_coefficient * vehicle.aero.frontal_area / m
        self.rr = vehicle.tyre.rolling_resistance * 9.81
        self.kp, self.ki = kp, ki
        self.integral = 0.0

    def command(self, v_ref: float, a_ref: float, speed: float, dt: float) -> tuple[float, float]:
        """(throttle, brake) for a speed reference and its derivative."""
        err = v_ref - speed
        resist = self.drag * speed * speed + (self.rr if speed > 0.5 else 0.0)
        a_dem = a_ref + resist + self.kp * err + self.integral
        if -self.a_brake < a_dem < self.a_drive:
            self.integral += self.ki * err * dt
        if a_dem >= 0.0:
            return min(a_dem / self.a_drive, 1.0), 0.0
        return 0.0, min(-a_dem / self.a_brake, 1.0)


class DriverProgram:
    """Base of the manoeuvres' driver programs; ``dt`` is the driver's sample time."""

    def __init__(self, vehicle: Vehicle, dt: float):
        self.vehicle = vehicle
        self.dt = dt
        self.speed = SpeedController(vehicle)

    def command(self, t: float, obs: Observation) -> DriverCommand:  # pragma: no cover
        raise NotImplementedError


class SteeringAtSpeed(DriverProgram):
    """Hold ``speed`` with the pedals and steer by ``steer_at(t)`` [rad]: the driver
    program of every open-loop constant-speed manoeuvre."""

    def __init__(self, vehicle: Vehicle, dt: float, speed: float, steer_at):
        super().__init__(vehicle, dt)
        self.target_speed = speed
        self.steer_at = steer_at

    def command(self, t: float, obs: Observation) -> DriverCommand:
        th, br = self.speed.command(self.target_speed, 0.0, obs.speed, self.dt)
        return DriverCommand(self.steer_at(t), th, br)


def ramp_to(t: float, t0: float, rate: float, target: float) -> float:
    """0 before t0, then a ramp at ``rate`` [unit/s] that holds at ``target``."""
    if t <= t0:
        return 0.0
    v = rate * (t - t0)
    return min(v, target) if target >= 0 else max(-v, target)


def deg(x: float) -> float:
    return math.radians(x)
