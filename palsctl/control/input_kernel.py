"""The driver-input model's arithmetic (palsctl.control.input_model): the
understeer curve solved for the lateral acceleration, its first-order lag, the
pedal maps' longitudinal acceleration, and the IMU's gravity-free
accelerations -- scalar functions and one update over the cycle's input
vector (``input_layout``'s V_* indices), writing into preallocated float64
arrays: no allocation, no Python object per cycle.

One source, three ways to run it (as palsctl.estimation.kalman_kernel): the
wheel's Cython extension (types in ``input_kernel.pxd``; the daemon's path),
numba's compilation of the same functions (``palsctl.compiled``; the Kalman
kernel's numba build calls ``longitudinal`` and the gravity-free
accelerations from here), or interpreted, the reference
tests/test_input_kernel.py holds the other two to. This module is the one home
of the pedal map (the driver-input model and the Kalman filter both call
``longitudinal``) and of the gravity removal (``control.inputs``'
``kinematic_accelerations`` calls ``imu_ax``/``imu_ay``).

Comparisons are written out where Python's ``min``/``max`` were, with the
same NaN behaviour (``max(a, b)`` is ``b if b > a else a``)."""

import math

import numpy as np

from .input_layout import (G, O_AX, O_AY, P_AY_MAX, P_BRAKE_ACCEL_MAX, P_DRAG, P_DRIVE_ACCEL_MAX,
                           P_DRIVE_POWER, P_LATERAL_LAG, P_ROLLING, P_STEERING_RATIO, P_UNDERSTEER,
                           P_UNDERSTEER_CUBIC, P_WHEELBASE, S_AY, S_STARTED, S_T, V_ACCEL_X, V_ACCEL_Y, V_BRAKE,
                           V_PITCH, V_ROLL, V_SPEED, V_STEER, V_THROTTLE, V_YAW_RATE)


def lateral(steering_wheel_angle, speed, p):
    """The steady-state lateral acceleration [m/s^2] at steering-wheel angle
    [rad] and speed [m/s]: the understeer curve (L / v^2 + K) ay + K3 ay^3 =
    angle / ratio solved by four Newton steps from the linear solution, capped
    at +-ay_max (parameters ``p``: input_layout's P_*)."""
    delta = steering_wheel_angle / p[P_STEERING_RATIO]
    v = abs(speed)
    if 1.0 > v:                             # max(|speed|, 1)
        v = 1.0
    k1 = p[P_WHEELBASE] / (v * v) + p[P_UNDERSTEER]
    k3 = p[P_UNDERSTEER_CUBIC]
    ay = delta / k1 if k1 > 0 else 0.0
    for _ in range(4):                      # Newton on k1 ay + K3 ay^3 = delta
        r = k1 * ay + k3 * ay**3 - delta
        d = k1 + 3.0 * k3 * ay * ay
        if d <= 0.0:
            break
        ay -= r / d
    lim = p[P_AY_MAX]
    c = lim                                 # max(-lim, min(lim, ay))
    if ay < c:
        c = ay
    out = -lim
    if c > out:
        out = c
    return out


def longitudinal(throttle, brake, speed, p):
    """The pedal maps' longitudinal acceleration [m/s^2] at throttle and brake
    (0..1) and speed [m/s]: torque- then power-limited drive, brake capped at
    the ABS-limited deceleration, less drag and rolling resistance; zero for a
    stopped car that is not driven (it does not decelerate)."""
    v = abs(speed)
    drive = throttle * p[P_DRIVE_ACCEL_MAX]
    if v > 1.0:
        power = throttle * p[P_DRIVE_POWER] / v
        if power < drive:                   # min(drive, power)
            drive = power
    resist = p[P_DRAG] * v * v + (p[P_ROLLING] * G if v > 0.5 else 0.0)
    ax = drive - brake * p[P_BRAKE_ACCEL_MAX] - (resist if v > 0.5 else 0.0)
    return ax if v > 0.2 or ax > 0.0 else 0.0


def imu_ax(accel_x, pitch):
    """The body's longitudinal acceleration [m/s^2] from the IMU's specific
    force [m/s^2] with gravity removed at the AHRS pitch [rad] (nose up +)."""
    return (accel_x - G * math.sin(pitch)) / math.cos(pitch)


def imu_ay(accel_y, roll, pitch):
    """The body's lateral acceleration [m/s^2] from the IMU's specific force
    [m/s^2] with gravity removed at the AHRS roll (right side down +) and
    pitch [rad]."""
    return (accel_y - G * math.sin(roll) * math.cos(pitch)) / math.cos(roll)


def load(m, v):
    """The estimators' fields of ``m`` (any object with the ControllerInputs
    fields, SI) into input vector ``v`` at their V_* indices: the path of the
    estimators' ``update(m, t)`` (the step hands the vector itself)."""
    v[V_ACCEL_X] = m.accel_x
    v[V_ACCEL_Y] = m.accel_y
    v[V_YAW_RATE] = m.yaw_rate
    v[V_ROLL] = m.roll
    v[V_PITCH] = m.pitch
    v[V_STEER] = m.steering_wheel_angle
    v[V_THROTTLE] = m.throttle
    v[V_BRAKE] = m.brake
    v[V_SPEED] = m.vehicle_speed


def update(t, v, p, s, out):
    """One cycle of the driver-input model at time ``t`` [s] over the input
    vector ``v``: the lateral estimate lagged by ``lateral_lag`` towards the
    understeer curve's (the first update, or no lag, starts at it; the lag's
    step is at most 0.1 s), into ``out`` (O_AX, O_AY) [m/s^2] with the pedal
    maps' ax; the lag's state in ``s`` (S_*)."""
    target = lateral(v[V_STEER], v[V_SPEED], p)
    lag = p[P_LATERAL_LAG]
    if s[S_STARTED] == 0.0 or lag <= 0.0:
        s[S_AY] = target
    else:
        dt = t - s[S_T]
        if 0.0 > dt:                        # min(max(dt, 0), 0.1)
            dt = 0.0
        if 0.1 < dt:
            dt = 0.1
        s[S_AY] += (1.0 - math.exp(-dt / lag)) * (target - s[S_AY])
    s[S_T] = t
    s[S_STARTED] = 1.0
    out[O_AX] = longitudinal(v[V_THROTTLE], v[V_BRAKE], v[V_SPEED], p)
    out[O_AY] = s[S_AY]


def reset(s):
    """The lag's state ``s`` as before the first update."""
    s[S_AY] = 0.0
    s[S_T] = 0.0
    s[S_STARTED] = 0.0


class Bound:
    """One model's arrays bound to the kernel once (a compiled kernel handed a
    numpy array pays a buffer acquisition, ~0.6 us, per array per call):
    parameters ``p`` [NP], state ``s`` [NS] and output ``out`` [NO], the
    caller's, written in place (keep them; never rebind them), and the input
    vector, bound with ``bind``."""

    def __init__(self, p, s, out):
        self.p, self.s, self.out = p, s, out
        self.v = np.zeros(0)

    def bind(self, v):
        """Read the input vector ``v`` (float64, FIELDS order, SI) from now on."""
        self.v = v

    def load(self, m):
        """``load`` of ``m``'s fields into the bound vector."""
        load(m, self.v)

    def update(self, t):
        """``update`` over the bound vector at ``t`` [s]: (ax, ay) [m/s^2], Python floats."""
        update(t, self.v, self.p, self.s, self.out)
        return (float(self.out[O_AX]), float(self.out[O_AY]))

    def reset(self):
        reset(self.s)
