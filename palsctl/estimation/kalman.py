"""Kalman estimate of ax and ay for the feedforward (filterpy).

Lateral: a linear single-track (bicycle) model, state [vy, r] (lateral velocity,
yaw rate), driven by the road-wheel angle from the steering-wheel sensor at the
measured speed:
    m (vy' + v r) = Fyf + Fyr,   Iz r' = a Fyf - b Fyr,
    Fyf = Cf (delta - (vy + a r) / v),   Fyr = -Cr (vy - b r) / v,
so ay = (Fyf + Fyr) / m moves as soon as the wheel turns -- before the chassis
does. Measurements: the gyro's yaw rate (clean) and the IMU's lateral specific
force with gravity removed (contaminated by the chassis mass centre's swing when
the body rolls, hence a large R). Longitudinal: a first-order lag towards the
pedal maps, corrected by the IMU.

Axle cornering stiffnesses Cf, Cr come from the calibration (the fitted
understeer gradient at the fitted speed); mass, yaw inertia and axle positions
from its vehicle facts.

Tuning measured on plant runs (benchmarks/estimator_quality.py, measurements
recorded in closed-loop FF-PID-non runs and replayed): R = diag(0.002 rad/s,
0.15, 0.05 m/s^2)^2, Q = diag(0.3 m/s, 0.05 rad/s, 0.5 m/s^2)^2 dt. Against
the raw IMU it is only marginally better on ay (RMSE 0.059 vs 0.064 m/s^2 in
the step steer, 0.068 vs 0.070 in the 35 mph fishhook), worse on ax (0.046 vs
0.041) and leads the IMU's 50 % ay rise by 0-2 ms: the steering sensor's own
5 ms delay and the model error leave little to gain. Selectable
(``control.accel_source = "kalman"``), not the default.
"""

from __future__ import annotations


import numpy as np
from filterpy.kalman import KalmanFilter

from ..control.input_model import DriverInputModel
from ..control.inputs import kinematic_accelerations


class AccelerationKF:
    def __init__(self, inputs: DriverInputModel, mass: float, yaw_inertia: float, a: float, b: float,
                 c_front: float, c_rear: float, dt: float = 0.002, tau_x: float = 0.10,
                 q=(0.3, 0.05, 0.5), r=(0.002, 0.15, 0.05)):
        self.inputs = inputs
        self.m, self.iz, self.a, self.b = mass, yaw_inertia, a, b
        self.cf, self.cr = c_front, c_rear
        self.tau_x = tau_x
        kf = KalmanFilter(dim_x=3, dim_z=3)          # x = [vy, r, ax]; z = [r_gyro, ay_imu, ax_imu]
        kf.R = np.diag(np.square(r))
        self._q = np.square(np.asarray(q, dtype=float))
        self.kf = kf
        self.dt = dt
        self.reset()

    def reset(self) -> None:
        self.kf.x = np.zeros((3, 1))
        self.kf.P = np.diag([1.0, 0.01, 1.0])
        self.t_last = None

    def _matrices(self, v: float, dt: float):
        v = max(v, 3.0)
        m, iz, a, b, cf, cr = self.m, self.iz, self.a, self.b, self.cf, self.cr
        # continuous A for [vy, r]
        a11 = -(cf + cr) / (m * v)
        a12 = -v + (cr * b - cf * a) / (m * v)
        a21 = (cr * b - cf * a) / (iz * v)
        a22 = -(cf * a * a + cr * b * b) / (iz * v)
        A = np.array([[a11, a12, 0.0], [a21, a22, 0.0], [0.0, 0.0, -1.0 / self.tau_x]])
        Bd = np.array([cf / m, cf * a / iz, 1.0 / self.tau_x])   # input: delta (rows 0, 1), ax_target (row 2)
        F = np.eye(3) + A * dt
        # ay = vy' + v r = a11 vy + (a12 + v) r + cf/m delta
        H = np.array([[0.0, 1.0, 0.0], [a11, a12 + v, 0.0], [0.0, 0.0, 1.0]])
        return F, Bd * dt, H, a11, a12 + v, cf / m

    def update(self, m, t: float) -> tuple[float, float]:
        dt = self.dt if self.t_last is None else min(max(t - self.t_last, 1e-4), 0.05)
        self.t_last = t
        v = m.vehicle_speed
        delta = m.steering_wheel_angle / self.inputs.f.steering_ratio
        ax_target = self.inputs.longitudinal(m.throttle, m.brake, v)
        F, Bd, H, h_vy, h_r, h_d = self._matrices(v, dt)
        kf = self.kf
        kf.F = F
        kf.Q = np.diag(self._q * dt)
        u_term = np.array([[Bd[0] * delta], [Bd[1] * delta], [Bd[2] * ax_target]])
        kf.x = F @ kf.x + u_term
        kf.P = F @ kf.P @ F.T + kf.Q
        ax_imu, ay_imu = kinematic_accelerations(m)
        # the delta feedthrough of ay is known: subtract it from the measurement
        z = np.array([[m.yaw_rate], [ay_imu - h_d * delta], [ax_imu]])
        kf.H = H
        kf.update(z)
        x = kf.x
        ay = h_vy * x[0, 0] + h_r * x[1, 0] + h_d * delta
        return float(x[2, 0]), float(ay)


def from_calibration(cal, dt: float = 0.002) -> AccelerationKF:
    """Cf, Cr from the fitted understeer K at 27.8 m/s: for a single-track model
    K = m (b Cr - a Cf) / (L Cf Cr); with Cf + Cr fixed by the tyre data that the
    calibration does not carry, we take the ratio from K and the total from a
    nominal 2 x 2 x 100 kN/rad, documented as the estimator's model error."""
    f, im = cal.facts, cal.inputs.f
    mass = f.sprung_mass + 2 * (f.unsprung_mass_front + f.unsprung_mass_rear)
    a, b = f.a_front, f.b_rear
    L = a + b
    total = 4.0e5
    k = im.understeer
    # solve m (b Cr - a Cf) = K L Cf Cr with Cf + Cr = total
    best = None
    for frac in np.linspace(0.2, 0.8, 6001):
        cf = frac * total
        cr = total - cf
        err = abs(mass * (b * cr - a * cf) - k * L * cf * cr)
        if best is None or err < best[0]:
            best = (err, cf, cr)
    _, cf, cr = best
    iz = mass * (0.43 * L) ** 2          # as the parameter file's yaw inertia source
    return AccelerationKF(cal.inputs, mass, iz, a, b, cf, cr, dt)
