"""Sensor models: what the ECU would see, before the bus quantizes it.

Every channel is truth + constant bias (drawn once per run) + white noise, then a
first-order output filter, then a transport delay -- seeded, so a run is
reproducible. Conventions (the product's, used on the bus too): x forward, y
left, z up; roll positive right side down, pitch positive nose up; roll rate is
about x, pitch rate nose-up positive, yaw rate about z. Accelerometers give
specific force (gravity included: +9.81 m/s^2 on z at rest). The per-sample
work is compiled (numba): the plant runs as a 1 kHz node.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from . import layout as L
from ..compiled import load
from .params import Sensors

G = 9.81


class Measurements(NamedTuple):
    """One sample of every sensor, SI units (m/s^2, rad, rad/s, m, 0..1, m/s, N m)."""

    accel_x: float
    accel_y: float
    accel_z: float
    roll_rate: float
    pitch_rate: float
    yaw_rate: float
    roll: float
    pitch: float
    height_fl: float      # suspension compression from design height [m]
    height_fr: float
    height_rl: float
    height_rr: float
    steering_wheel_angle: float
    steering_wheel_rate: float
    throttle: float
    brake: float
    vehicle_speed: float
    meas_torque_fl: float
    meas_torque_fr: float
    meas_torque_rl: float
    meas_torque_rr: float


CHANNELS = Measurements._fields
_IDX = {name: k for k, name in enumerate(CHANNELS)}
N_CHANNELS = len(CHANNELS)


@njit(cache=True, error_model="numpy")
def specific_force(ax, ay, az, roll, pitch):
    """Specific force in body axes from the CG's acceleration in yaw-frame axes:
    f_body = R^T (a + g e_z) with R = Ry(-pitch) Rx(roll) (pitch nose up +)."""
    fz_w = az + G
    a = -pitch
    ca, sa = math.cos(a), math.sin(a)
    x1 = ca * ax - sa * fz_w
    z1 = sa * ax + ca * fz_w
    cr, sr = math.cos(roll), math.sin(roll)
    return x1, cr * ay + sr * z1, -sr * ay + cr * z1


@njit(cache=True, error_model="numpy")
def body_rates(roll, pitch, roll_rate, pitch_rate, yaw_rate):
    """Gyro rates (roll rate, nose-up pitch rate, yaw rate) from Euler-angle rates
    (ZYX sequence with the ISO pitch angle = -pitch)."""
    a, da = -pitch, -pitch_rate
    p = roll_rate - yaw_rate * math.sin(a)
    q = da * math.cos(roll) + yaw_rate * math.cos(a) * math.sin(roll)
    r = -da * math.sin(roll) + yaw_rate * math.cos(a) * math.cos(roll)
    return p, -q, r


@njit(cache=True, error_model="numpy")
def _truth(x, aux, p, steer, steer_rate, throttle, brake, y):
    roll, pitch = x[L.PHI], x[L.THETA]
    y[0], y[1], y[2] = specific_force(aux[L.O_AX], aux[L.O_AY], aux[L.O_AZ], roll, pitch)
    y[3], y[4], y[5] = body_rates(roll, pitch, x[L.DPHI], x[L.DTHETA], x[L.R])
    y[6] = roll
    y[7] = pitch
    speed = 0.0
    for i in range(4):
        y[8 + i] = aux[L.O_S + i]
        y[17 + i] = aux[L.O_TLSS + i]
        speed += 0.25 * x[L.OMEGA + i] * p[L.C_RW + i]
    y[12] = steer
    y[13] = steer_rate
    y[14] = throttle
    y[15] = brake
    y[16] = abs(speed)


@njit(cache=True, error_model="numpy")
def _sample(x, aux, p, steer, steer_rate, throttle, brake, y, draw, bias, noise, alpha, filtered, buffer, head,
            delay, out):
    """One sample: the truth from the plant's state into ``y``, then through the
    sensors (``_update``) into ``out``; one compiled call a control period."""
    _truth(x, aux, p, steer, steer_rate, throttle, brake, y)
    _update(y, draw, bias, noise, alpha, filtered, buffer, head, delay, out)


@njit(cache=True, error_model="numpy")
def _update(y, draw, bias, noise, alpha, filtered, buffer, head, delay, out):
    n = y.shape[0]
    depth = buffer.shape[0]
    for k in range(n):
        v = y[k] + bias[k] + noise[k] * draw[k]
        filtered[k] += alpha[k] * (v - filtered[k])
        buffer[head, k] = filtered[k]
        out[k] = buffer[(head - delay[k]) % depth, k]


class SensorModel:
    """Samples the plant every ``dt`` [s] and returns ``Measurements``."""

    _BLOCK = 4096   # noise draws generated per refill

    def __init__(self, params: Sensors, dt: float, seed: int = 0, enabled: bool = True):
        self.dt = dt
        n = N_CHANNELS
        self._rng = np.random.default_rng(seed)
        noise, bias = np.zeros(n), np.zeros(n)
        cutoff, delay = np.full(n, np.inf), np.zeros(n)
        groups = {
            ("accel_x", "accel_y", "accel_z"): (params.accel_noise, params.accel_bias,
                                                 params.imu_filter_cutoff, params.imu_delay),
            ("roll_rate", "pitch_rate", "yaw_rate"): (params.gyro_noise, params.gyro_bias,
                                                      params.imu_filter_cutoff, params.imu_delay),
            ("roll", "pitch"): (params.attitude_noise, 0.0, params.attitude_filter_cutoff,
                                params.attitude_delay),
            ("height_fl", "height_fr", "height_rl", "height_rr"): (
                params.ride_height_noise, 0.0, params.ride_height_filter_cutoff, 0.0),
            ("steering_wheel_angle",): (params.steering_noise, 0.0, np.inf, params.steering_delay),
            ("steering_wheel_rate",): (0.0, 0.0, np.inf, params.steering_delay),
            ("throttle", "brake"): (0.0, 0.0, np.inf, params.pedal_delay),
            ("vehicle_speed",): (params.speed_noise, 0.0, np.inf, 0.0),
            ("meas_torque_fl", "meas_torque_fr", "meas_torque_rl", "meas_torque_rr"): (
                params.torque_noise, 0.0, np.inf, 0.0),
        }
        for names, (nz, bs, fc, dl) in groups.items():
            for name in names:
                k = _IDX[name]
                noise[k], cutoff[k], delay[k] = nz, fc, dl
                bias[k] = self._rng.normal(0.0, bs) if bs > 0 else 0.0
        if not enabled:
            noise[:] = 0.0
            bias[:] = 0.0
            delay[:] = 0.0
            cutoff[:] = np.inf
        self.noise, self.bias = noise, bias
        self.alpha = np.where(np.isinf(cutoff), 1.0, 1.0 - np.exp(-2 * np.pi * cutoff * dt))
        self.delay = np.round(delay / dt).astype(np.int64)
        self.buffer = np.zeros((int(self.delay.max()) + 1, n))
        self.head = 0
        self.filtered = None
        self._truth = np.zeros(n)
        self._out = np.zeros(n)
        self._draws = self._rng.standard_normal((self._BLOCK, n))
        self._k = 0
        self._prev_steer = None

    def load(self, plant) -> None:
        """Load the compiled sample for ``plant``'s arrays before a timed run
        (``plant_sim.compiled.load``)."""
        load(_sample, plant.x, plant.aux, plant.p, 0.0, 0.0, 0.0, 0.0, self._truth, self._draws[0], self.bias,
             self.noise, self.alpha, self._truth, self.buffer, 0, self.delay, self._out)

    def sample(self, plant, steer: float, throttle: float, brake: float) -> Measurements:
        """One sample of every sensor."""
        return Measurements._make(self.sample_vector(plant, steer, throttle, brake).tolist())

    def sample_vector(self, plant, steer: float, throttle: float, brake: float) -> np.ndarray:
        """``sample`` as the float64 array of the Measurements fields (the same
        array each call, overwritten by the next: a controller reading vectors,
        ``BatchController.update_vector``, takes it without a copy)."""
        rate = 0.0 if self._prev_steer is None else (steer - self._prev_steer) / self.dt
        self._prev_steer = steer
        if self.filtered is None:               # start the filters and delays settled
            _truth(plant.x, plant.aux, plant.p, steer, rate, throttle, brake, self._truth)
            self.filtered = self._truth + self.bias
            self.buffer[:] = self.filtered
        if self._k == self._BLOCK:
            self._draws = self._rng.standard_normal((self._BLOCK, N_CHANNELS))
            self._k = 0
        self.head = (self.head + 1) % self.buffer.shape[0]
        _sample(plant.x, plant.aux, plant.p, steer, rate, throttle, brake, self._truth, self._draws[self._k],
                self.bias, self.noise, self.alpha, self.filtered, self.buffer, self.head, self.delay, self._out)
        self._k += 1
        return self._out
