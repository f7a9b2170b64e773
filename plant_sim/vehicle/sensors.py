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


# The sensor model's state, one float64 array of N_CHANNELS columns (one array
# argument to the compiled sample: a numba call costs ~55 ns per array
# argument, more than the sample's arithmetic). Rows:
R_BIAS, R_NOISE, R_ALPHA, R_DELAY = 0, 1, 2, 3   # per channel: constant bias, noise std, filter gain, delay [samples]
R_FILTERED, R_TRUTH, R_OUT = 4, 5, 6             # the filters' states, the truth, the sample returned
R_SCALARS = 7                                    # the scalars below (integers held as floats)
R_BUFFER = 8                                     # then the delay ring (depth rows), then the noise block
S_DT, S_DEPTH, S_HEAD, S_K, S_PREV_STEER, S_STARTED = range(6)


@njit(cache=True, error_model="numpy")
def _sample(x, aux, p, steer, throttle, brake, m):
    """One sample into ``m[R_OUT]``: the steering rate by difference, the truth
    from the plant's state, then bias, noise (the next row of the noise block),
    filter and delay; the first sample starts the filters and delays settled.
    True when it took the noise block's last row (the caller refills the block;
    the next sample takes its first row)."""
    s = m[R_SCALARS]
    dt, depth = s[S_DT], int(s[S_DEPTH])
    started = s[S_STARTED] != 0.0
    rate = (steer - s[S_PREV_STEER]) / dt if started else 0.0
    s[S_PREV_STEER] = steer
    y, filtered, buffer = m[R_TRUTH], m[R_FILTERED], m[R_BUFFER:R_BUFFER + depth]
    _truth(x, aux, p, steer, rate, throttle, brake, y)
    if not started:
        s[S_STARTED] = 1.0
        for k in range(y.shape[0]):
            filtered[k] = y[k] + m[R_BIAS, k]
            buffer[:, k] = filtered[k]
    head = int(s[S_HEAD]) + 1
    if head == depth:
        head = 0
    s[S_HEAD] = head
    draws = m[R_BUFFER + depth:]
    row = int(s[S_K])
    _update(y, draws[row], m[R_BIAS], m[R_NOISE], m[R_ALPHA], filtered, buffer, head, m[R_DELAY], m[R_OUT])
    row += 1
    if row == draws.shape[0]:
        row = 0
    s[S_K] = row
    return row == 0


@njit(cache=True, error_model="numpy")
def _update(y, draw, bias, noise, alpha, filtered, buffer, head, delay, out):
    """Truth ``y`` + bias + noise * ``draw``, filtered, written at the ring's row
    ``head`` and read back ``delay`` samples earlier into ``out``. The ring index
    wraps by a compare, not ``%``: 21 integer divisions were 70 % of the sample."""
    n = y.shape[0]
    depth = buffer.shape[0]
    for k in range(n):
        v = y[k] + bias[k] + noise[k] * draw[k]
        filtered[k] += alpha[k] * (v - filtered[k])
        buffer[head, k] = filtered[k]
        back = head - int(delay[k])         # the ring's row delay[k] samples back (0 <= delay < depth)
        out[k] = buffer[back + depth if back < 0 else back, k]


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
        steps = np.round(delay / dt)
        depth = int(steps.max()) + 1
        m = np.zeros((R_BUFFER + depth + self._BLOCK, n))
        m[R_BIAS], m[R_NOISE], m[R_DELAY] = bias, noise, steps
        m[R_ALPHA] = np.where(np.isinf(cutoff), 1.0, 1.0 - np.exp(-2 * np.pi * cutoff * dt))
        m[R_SCALARS, S_DT], m[R_SCALARS, S_DEPTH] = dt, depth
        self._m = m
        self.bias = m[R_BIAS]           # the constant biases this seed drew (campaign summaries report them)
        self._out = m[R_OUT]
        self._draws = m[R_BUFFER + depth:]
        self._rng.standard_normal(out=self._draws)

    def load(self, plant) -> None:
        """Load the compiled sample for ``plant``'s arrays before a timed run
        (``plant_sim.compiled.load``)."""
        load(_sample, plant.x, plant.aux, plant.p, 0.0, 0.0, 0.0, self._m)

    def sample(self, plant, steer: float, throttle: float, brake: float) -> Measurements:
        """One sample of every sensor."""
        return Measurements._make(self.sample_vector(plant, steer, throttle, brake).tolist())

    def sample_vector(self, plant, steer: float, throttle: float, brake: float) -> np.ndarray:
        """``sample`` as the float64 array of the Measurements fields (the same
        array each call, overwritten by the next: a controller reading vectors,
        ``BatchController.update_vector``, takes it without a copy)."""
        if _sample(plant.x, plant.aux, plant.p, steer, throttle, brake, self._m):
            self._rng.standard_normal(out=self._draws)     # the next block, in place: the draws' order is kept
        return self._out
