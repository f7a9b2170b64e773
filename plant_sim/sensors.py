"""Sensor models: what the ECU would see, before the bus quantizes it.

Every channel is truth + constant bias (drawn once per run) + white noise, then a
first-order output filter, then a transport delay -- seeded, so a run is
reproducible. Conventions (the product's, used on the bus too): x forward, y
left, z up; roll positive right side down, pitch positive nose up; roll rate is
about x, pitch rate nose-up positive, yaw rate about z. Accelerometers give
specific force (gravity included: +9.81 m/s^2 on z at rest).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from . import layout as L
from .params import Sensors

G = 9.81


@dataclass(frozen=True)
class Measurements:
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


CHANNELS = tuple(f.name for f in fields(Measurements))
_IDX = {name: k for k, name in enumerate(CHANNELS)}


def specific_force(ax: float, ay: float, az: float, roll: float, pitch: float) -> tuple:
    """Specific force in body axes from the CG's acceleration in yaw-frame axes.

    Body attitude R = Ry(-pitch) Rx(roll) in the yaw frame (pitch nose up +);
    f_body = R^T (a + g e_z).
    """
    fx_w, fy_w, fz_w = ax, ay, az + G
    a = -pitch  # ISO pitch angle (nose down +)
    ca, sa = math.cos(a), math.sin(a)
    # Ry(a)^T
    x1 = ca * fx_w - sa * fz_w
    y1 = fy_w
    z1 = sa * fx_w + ca * fz_w
    cr, sr = math.cos(roll), math.sin(roll)
    # Rx(roll)^T
    return x1, cr * y1 + sr * z1, -sr * y1 + cr * z1


def body_rates(roll: float, pitch: float, roll_rate: float, pitch_rate: float,
               yaw_rate: float) -> tuple:
    """Gyro rates (roll rate, nose-up pitch rate, yaw rate) from Euler-angle rates
    (ZYX sequence, ISO pitch = -pitch)."""
    a, da = -pitch, -pitch_rate
    p = roll_rate - yaw_rate * math.sin(a)
    q = da * math.cos(roll) + yaw_rate * math.cos(a) * math.sin(roll)
    r = -da * math.sin(roll) + yaw_rate * math.cos(a) * math.cos(roll)
    return p, -q, r


class SensorModel:
    """Samples the plant every ``dt`` [s] and returns ``Measurements``."""

    def __init__(self, params: Sensors, dt: float, seed: int = 0, enabled: bool = True):
        self.dt = dt
        self.enabled = enabled
        n = len(CHANNELS)
        rng = np.random.default_rng(seed)
        self._rng = rng
        noise = np.zeros(n)
        bias = np.zeros(n)
        cutoff = np.full(n, np.inf)
        delay = np.zeros(n)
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
                bias[k] = rng.normal(0.0, bs) if bs > 0 else 0.0
        if not enabled:
            noise[:] = 0.0
            bias[:] = 0.0
        self.noise = noise
        self.bias = bias
        # first-order filter coefficient per sample (1 = no filter)
        self.alpha = np.where(np.isinf(cutoff), 1.0, 1.0 - np.exp(-2 * np.pi * cutoff * dt))
        self.delay_samples = np.round(delay / dt).astype(int)
        self.depth = int(self.delay_samples.max()) + 1
        self.buffer = np.zeros((self.depth, n))
        self.head = 0
        self.filtered = None
        self._prev_steer = None

    def truth(self, plant, steer_sw: float, throttle: float, brake: float) -> np.ndarray:
        """The true values of every channel, in ``CHANNELS`` order."""
        x, aux = plant.x, plant.aux
        roll, pitch = x[L.PHI], x[L.THETA]
        f = specific_force(aux[L.O_AX], aux[L.O_AY], aux[L.O_AZ], roll, pitch)
        w = body_rates(roll, pitch, x[L.DPHI], x[L.DTHETA], x[L.R])
        rate = 0.0 if self._prev_steer is None else (steer_sw - self._prev_steer) / self.dt
        self._prev_steer = steer_sw
        p = plant.p
        speed = sum(x[L.OMEGA + i] * p[L.C_RW + i] for i in range(4)) / 4.0
        s = aux[L.O_S:L.O_S + 4]
        t = aux[L.O_TLSS:L.O_TLSS + 4]
        return np.array([*f, *w, roll, pitch, *s, steer_sw, rate, throttle, brake, abs(speed), *t])

    def sample(self, plant, steer_sw: float, throttle: float, brake: float) -> Measurements:
        y = self.truth(plant, steer_sw, throttle, brake)
        y = y + self.bias + self.noise * self._rng.standard_normal(y.shape[0])
        if self.filtered is None:
            self.filtered = y.copy()
            self.buffer[:] = y
        self.filtered += self.alpha * (y - self.filtered)
        self.head = (self.head + 1) % self.depth
        self.buffer[self.head] = self.filtered
        rows = (self.head - self.delay_samples) % self.depth
        out = self.buffer[rows, np.arange(len(CHANNELS))]
        return Measurements(*out.tolist())
