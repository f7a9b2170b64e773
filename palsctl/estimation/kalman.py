"""Kalman estimate of ax, ay (and vx) for the feedforward.

One linear filter, 13 states, predicted at the loop rate:

Lateral -- a single-track (bicycle) model with tyre relaxation, driven by the
road-wheel angle from the steering-wheel sensor at the measured speed v:
    vy' = (Cf af + Cr ar) / m + dy - v r          lateral velocity [m/s]
    r'  = (a Cf af - b Cr ar) / Iz + dr            yaw rate [rad/s]
    af' = (v / sigma) (delta - (vy + a r) / v - af) front slip angle [rad]
    ar' = (v / sigma) (-(vy - b r) / v - ar)        rear slip angle [rad]
    dy, dr: random walks for what the linear tyres miss (saturation, load
    transfer, roll steer) [m/s^2, rad/s^2];
so ay = (Cf af + Cr ar) / m + dy moves as soon as the wheel turns.
Longitudinal -- a first-order lag towards the pedal maps plus a random-walk
correction: ax' = (ax_pedals + dx - ax) / tau_x; vx' = ax + vy r.

Sensor dynamics are states too: the IMU's output filter and transport delay are
one first-order lag ``imu_lag`` [s], so the filter compares the gyro and the
accelerometers with *lagged* copies of r, ay and ax (r_m, ay_m, ax_m) and its
r, ay, ax run ahead of the IMU by that lag -- the lead the feedforward needs.
The accelerometer's x bias b_ax is a state, observable through the wheel-speed
vx on the straight; in a turn vy r is uncertain (the linear model's vy is not
the real sideslip), so vx's process noise grows with |v r| and the bias freezes.

Measurements z = [gyro yaw rate, IMU ay, IMU ax (gravity removed with the AHRS
attitude), wheel speed].

Model facts (mass, yaw inertia, axle positions, axle cornering stiffnesses at
static load, relaxation length, IMU lag) come from the calibration file's
``estimator`` section (``plant-sim fit`` copies them from the one parameter
source). Q and R were tuned on closed-loop FF-PID-non runs of the step steer and
the 35 mph fishhook replayed through the filter (benchmarks/estimator_quality.py):
RMSE to the true CG acceleration and the lead on the ay rise over the raw IMU
are printed there.

Health: the filter is ``healthy`` while its state is finite and the normalised
innovation squared (NIS, the innovation's squared Mahalanobis distance), smoothed over
``nis_window`` seconds, stays under ``nis_limit`` (chi-square with 4 degrees of
freedom has mean 4; the default limit, 200, is ~3x the peak that the benchmark's
manoeuvres produce -- 61 in the launch and emergency stop). Inconsistent sensors
(an accelerometer that jumps while the gyro and the steering say nothing
happened) trip it; a non-finite state resets the filter, which then reports
unhealthy for ``settle_time`` while it converges again. So does a car the
single-track model cannot describe: after the 55 mph fishhook's second turn the
car yaws at 0.8 rad/s at 0.4 m/s (a spin-out, NIS up to 729, mostly the gyro's
innovation), and the supervisor's ladder runs PALS-PID instead (``make bench``'s
events show it; the roll peak came seconds before).

Numerics: one predict/update per cycle (``kalman_kernel.cycle``: the standard
linear Kalman equations, P = (I - K H) P, and a 4x4 Cholesky inverse of the
innovation covariance) as loops over preallocated arrays -- no filterpy or scipy
at run time, so the daemon's install stays small, and nothing allocated per
cycle. The wheel compiles kalman_kernel with Cython (the daemon's path: no JIT
under MemoryDenyWriteExecute); the batch simulator asks for ``compiled=True``,
which without the extension compiles the same source with numba
(``palsctl.compiled``). filterpy's ``KalmanFilter`` is the test oracle:
tests/test_estimation.py replays closed-loop runs through both and requires
agreement to 1e-9; tests/test_kalman_kernel.py holds compiled and interpreted
to each other.
"""

from __future__ import annotations

import math
import types

import numpy as np

from ..compiled import compiled as compile_kernel
from ..control.input_model import DriverInputModel
from ..control.inputs import kinematic_accelerations
from . import kalman_kernel
from .facts import EstimatorFacts
from .kalman_kernel import (AF, AR, AX, AX_TRANSIENT, AXM, AY_LINEAR, AYM, BAX, DR, DX, DY, RM, VX,  # noqa: F401
                            VX_NOISE_PER_VR, VY, R)

N = 13
# process noise densities (sqrt of Q per second), in the units of each state per sqrt(s)
Q_DENSITY = {VY: 0.05, R: 0.02, AF: 0.002, AR: 0.002, DY: 0.3, DR: 0.15,
             AX: 0.3, DX: 0.2, VX: 0.01, BAX: 0.002}
# measurement noise (standard deviations): gyro, IMU ay, IMU ax [rad/s, m/s^2], speed [m/s]
R_STD = (0.01, 0.02, 0.03, 0.03)
TAU_X = 0.10              # [s] lag of ax behind the pedal maps (drive and brake build-up), tuned
SPEED_NOISE_PER_AX2 = 0.1 # [m/s per (m/s^2)^2] wheel slip under drive and braking (ABS) biases the wheel speed
SPEED_STEP = 0.05          # [m/s] speed change that re-evaluates the discretised model
MIN_SPEED = 3.0           # [m/s] below it the single-track model is evaluated at this speed


class AccelerationKF:
    def __init__(self, facts: EstimatorFacts, inputs: DriverInputModel, dt: float | None = None,
                 nis_limit: float = 200.0, nis_window: float = 0.2, settle_time: float = 0.2,
                 compiled: bool = False):
        """``compiled``: the batch simulator's request for speed. The kernels
        (kalman_kernel) run compiled ahead of time wherever the wheel's Cython
        extension is installed (the daemon's path); without it, ``compiled``
        runs them through numba when it is installed, else they run
        interpreted."""
        self.f = facts
        self.inputs = inputs
        if dt is None:                      # the configuration's period (imported late: config imports the laws)
            from ..config import default_period
            dt = default_period()
        self.dt = dt
        self.nis_limit = nis_limit
        self.nis_window = nis_window
        self.settle_time = settle_time
        self.meas_cov = np.diag(np.square(R_STD))
        H = np.zeros((4, N))
        H[0, RM] = H[1, AYM] = H[2, AXM] = H[2, BAX] = H[3, VX] = 1.0
        self.H = H
        self._q = np.zeros(N)
        for k, q in Q_DENSITY.items():
            self._q[k] = q * q
        # every array allocated once and written in place (the kernels hold them): state, the
        # continuous and the discretised model, the cycle's inputs and measurements
        self.x, self.P = np.zeros(N), np.zeros((N, N))
        self._A, self._B, self._F, self._G = np.zeros((N, N)), np.zeros((N, 2)), np.zeros((N, N)), np.zeros((N, 2))
        self._u, self._z = np.zeros(2), np.zeros(4)
        self._kernel = kalman_kernel.Bound(self.x, self.P, self._A, self._B, self._F, self._G, self._u, self._q,
                                           self.meas_cov, self.H, self._z, facts.cornering_stiffness_front,
                                           facts.cornering_stiffness_rear, facts.mass)
        self._cycle, self._discretise = self._kernel.cycle, self._kernel.discretise
        # the kernels as the interpreter runs them (numpy scalars: an overflow warns, so update() silences it)
        self._interpreted = isinstance(kalman_kernel.cycle, types.FunctionType)
        if compiled:        # numba's compilation of the same kernels over the same arrays (none if the extension is built)
            cycle = compile_kernel(kalman_kernel.cycle, (kalman_kernel.spd_inverse,))
            if cycle is not kalman_kernel.cycle:
                k, arrays = self._kernel, self._kernel.arrays()
                discretise = compile_kernel(kalman_kernel.discretise)
                self._cycle = lambda v, dt: cycle(v, dt, k.cf, k.cr, k.mass, *arrays)
                self._discretise = lambda dt: discretise(dt, k.A, k.B, k.F, k.G, k.FP, k.T)
                self._interpreted = False
        self._key = None
        self.reset()

    def reset(self) -> None:
        self.x.fill(0.0)
        self.P.fill(0.0)
        self.P.ravel()[::N + 1] = 0.01
        self.t_last = None
        self.nis = 0.0
        self.healthy = True
        self._settled_at = -math.inf

    def _continuous(self, v: float) -> None:
        """A, B (inputs: road-wheel angle [rad], pedal-map ax [m/s^2]) at speed v >= MIN_SPEED,
        written into the preallocated ``_A``, ``_B``."""
        f = self.f
        m, iz, a, b = f.mass, f.yaw_inertia, f.a_front, f.b_rear
        cf, cr, tau, k = f.cornering_stiffness_front, f.cornering_stiffness_rear, f.imu_lag, v / f.relaxation_length
        A, B = self._A, self._B
        A.fill(0.0)
        B.fill(0.0)
        A[VY, R], A[VY, AF], A[VY, AR], A[VY, DY] = -v, cf / m, cr / m, 1.0
        A[R, AF], A[R, AR], A[R, DR] = a * cf / iz, -b * cr / iz, 1.0
        A[AF, VY], A[AF, R], A[AF, AF], B[AF, 0] = -k / v, -k * a / v, -k, k
        A[AR, VY], A[AR, R], A[AR, AR] = -k / v, k * b / v, -k
        A[AYM, AF], A[AYM, AR], A[AYM, DY], A[AYM, AYM] = cf / m / tau, cr / m / tau, 1.0 / tau, -1.0 / tau
        A[RM, R], A[RM, RM] = 1.0 / tau, -1.0 / tau
        A[AX, AX], A[AX, DX], B[AX, 1] = -1.0 / TAU_X, 1.0 / TAU_X, 1.0 / TAU_X
        A[AXM, AX], A[AXM, AXM] = 1.0 / tau, -1.0 / tau
        A[VX, AX] = 1.0

    def _discrete(self, v: float, dt: float) -> None:
        """F and G at speed v (into ``_F``, ``_G``), reused while the speed stays within SPEED_STEP of
        the speed they were made for (hysteresis: a noisy speed must not
        re-evaluate them every cycle) and dt is the same."""
        v = max(v, MIN_SPEED)
        dt = round(dt, 5)
        if self._key is None or dt != self._key[1] or abs(v - self._key[0]) > SPEED_STEP:
            self._continuous(v)
            self._discretise(dt)
            self._key = (v, dt)

    def lateral(self) -> float:
        """The estimated lateral acceleration ay [m/s^2] (a Python float)."""
        x, f = self.x, self.f
        return (f.cornering_stiffness_front * x.item(AF) + f.cornering_stiffness_rear * x.item(AR)) / f.mass \
            + x.item(DY)

    def update(self, m, t: float) -> tuple[float, float]:
        """One predict/update with the cycle's inputs; returns (ax, ay) [m/s^2]
        (NaN, and a reset, if the filter diverged: absurd inputs such as a car on
        its roof overflow it, which is reported through ``healthy``, not warnings).
        Compiled, the kernels' arithmetic is C's (nothing warns) and this side
        reads Python floats; interpreted, numpy's scalar warnings are silenced."""
        if self._interpreted:
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                return self._update(m, t)
        return self._update(m, t)

    def _update(self, m, t: float) -> tuple[float, float]:
        dt = self.dt if self.t_last is None else min(max(t - self.t_last, 1e-4), 0.05)
        first = self.t_last is None
        self.t_last = t
        v = m.vehicle_speed
        ax_imu, ay_imu = kinematic_accelerations(m)
        x = self.x
        if first:                       # start at the measured speed and longitudinal acceleration
            x[VX] = v
            x[AX] = x[AXM] = ax_imu
        self._discrete(v, dt)
        u, z = self._u, self._z
        u[0] = m.steering_wheel_angle / self.inputs.f.steering_ratio
        u[1] = self.inputs.longitudinal(m.throttle, m.brake, v)
        z[0], z[1], z[2], z[3] = m.yaw_rate, ay_imu, ax_imu, v
        e = R_STD[3] + SPEED_NOISE_PER_AX2 * ax_imu * ax_imu
        self.meas_cov[3, 3] = e * e          # (a product: a float's ** raises OverflowError where * gives inf)
        d2 = self._cycle(v, dt)
        ax, ay = x.item(AX), self.lateral()     # Python floats: numpy scalars slow the callers
        if not (math.isfinite(ax) and math.isfinite(ay) and math.isfinite(d2)):
            self.reset()
            self._settled_at = t + self.settle_time
            self.healthy = False
            return math.nan, math.nan
        w = min(1.0, dt / self.nis_window)
        self.nis += w * (d2 - self.nis)
        self.healthy = self.nis < self.nis_limit and t >= self._settled_at
        return ax, ay


def from_calibration(cal, dt: float | None = None, compiled: bool = False) -> AccelerationKF:
    """The filter of calibration ``cal`` at period ``dt`` [s] (None: the configuration's)."""
    return AccelerationKF(cal.estimator, cal.inputs.fresh(), dt, compiled=compiled)
