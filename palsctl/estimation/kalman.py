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

Numerics: the whole cycle is one kernel call (``kalman_kernel.update`` over
the cycle's input vector: time step, start, the model re-discretised on a
speed change, inputs and measurements, one predict/update -- the standard
linear Kalman equations, P = (I - K H) P, and a 4x4 Cholesky inverse of the
innovation covariance -- the estimate, the reset and health) as loops over
preallocated arrays -- no filterpy or scipy at run time, so the daemon's
install stays small, and nothing allocated per cycle. ``AccelerationKF`` is
its thin Python side: ``update_inputs(v, t)`` over the input vector (the
step's), ``update(m, t)`` over any object with the ControllerInputs fields. The wheel compiles kalman_kernel with Cython (the daemon's path: no JIT
under MemoryDenyWriteExecute); the batch simulator asks for ``compiled=True``,
which without the extension compiles the same source with numba
(``palsctl.compiled``). filterpy's ``KalmanFilter`` is the test oracle:
tests/test_estimation.py replays closed-loop runs through both and requires
agreement to 1e-9; tests/test_kalman_kernel.py holds compiled and interpreted
to each other.
"""

from __future__ import annotations

import types

import numpy as np

from ..compiled import compiled as compile_kernel
from ..control import input_kernel
from ..control.input_model import DriverInputModel, VectorInputs
from ..control.input_layout import N_VECTOR
from . import kalman_kernel
from .facts import EstimatorFacts
from .kalman_layout import (AF, AR, AX, AXM, AYM, BAX, DR, DX, DY, N, NO, NP, NS, NU, NZ, O_AX, O_AY, P_A, P_B,
                            P_CF, P_CR, P_DT, P_IMU_LAG, P_MASS, P_NIS_LIMIT, P_NIS_WINDOW, P_RELAXATION,
                            P_SETTLE_TIME, P_YAW_INERTIA, R, R_STD, RM, S_HEALTHY, S_NIS, S_STARTED, S_T_LAST, VX,
                            VY)

# process noise densities (sqrt of Q per second), in the units of each state per sqrt(s)
Q_DENSITY = {VY: 0.05, R: 0.02, AF: 0.002, AR: 0.002, DY: 0.3, DR: 0.15,
             AX: 0.3, DX: 0.2, VX: 0.01, BAX: 0.002}
# the kernels ``update`` calls, callees first (numba compiles them with it)
HELPERS = (input_kernel.imu_ax, input_kernel.imu_ay, input_kernel.longitudinal, kalman_kernel.spd_inverse,
           kalman_kernel.nonzeros, kalman_kernel.cycle, kalman_kernel.discretise, kalman_kernel.continuous, kalman_kernel.round5,
           kalman_kernel.reset)


class AccelerationKF(VectorInputs):
    def __init__(self, facts: EstimatorFacts, inputs: DriverInputModel, dt: float | None = None,
                 nis_limit: float = 200.0, nis_window: float = 0.2, settle_time: float = 0.2,
                 compiled: bool = False):
        """``compiled``: the batch simulator's request for speed. The kernel
        (kalman_kernel) runs compiled ahead of time wherever the wheel's Cython
        extension is installed (the daemon's path); without it, ``compiled``
        runs it through numba when it is installed, else it runs
        interpreted. ``inputs``: the driver-input model whose pedal map gives
        the filter's ax input."""
        self.f = facts
        self.inputs = inputs
        if dt is None:                      # the configuration's period (imported late: config imports the laws)
            from ..config import default_period
            dt = default_period()
        self.dt = dt
        self.nis_limit = nis_limit
        self.nis_window = nis_window
        self.settle_time = settle_time
        p = np.zeros(NP)
        p[P_MASS], p[P_YAW_INERTIA], p[P_A], p[P_B] = facts.mass, facts.yaw_inertia, facts.a_front, facts.b_rear
        p[P_CF], p[P_CR] = facts.cornering_stiffness_front, facts.cornering_stiffness_rear
        p[P_RELAXATION], p[P_IMU_LAG], p[P_DT] = facts.relaxation_length, facts.imu_lag, dt
        p[P_NIS_LIMIT], p[P_NIS_WINDOW], p[P_SETTLE_TIME] = nis_limit, nis_window, settle_time
        self.meas_cov = np.diag(np.square(R_STD))
        H = np.zeros((NZ, N))
        H[0, RM] = H[1, AYM] = H[2, AXM] = H[2, BAX] = H[3, VX] = 1.0
        self.H = H
        q = np.zeros(N)
        for k, d in Q_DENSITY.items():
            q[k] = d * d
        # every array allocated once and written in place (the kernel holds them), in ``update``'s
        # order after the input vector: parameters, scalar state, state, the continuous and the
        # discretised model, the cycle's inputs and measurements, work space, the estimate
        self.x, self.P, self._s, self._out = np.zeros(N), np.zeros((N, N)), np.zeros(NS), np.zeros(NO)
        self._A, self._B, self._F, self._G = np.zeros((N, N)), np.zeros((N, NU)), np.zeros((N, N)), np.zeros((N, NU))
        self._u, self._z = np.zeros(NU), np.zeros(NZ)
        work = (np.zeros(N), np.zeros((N, N)), np.zeros((N, N)), np.zeros((N, N)), np.zeros((N, NZ)),
                np.zeros((NZ, NZ)), np.zeros((NZ, NZ)), np.zeros((NZ, NZ)), np.zeros((N, NZ)), np.zeros(NZ),
                np.zeros((N, N + 1), np.int64), np.zeros((NZ, N + 1), np.int64))
        self._p, self._q = p, q
        self._arrays = (p, inputs.f.array(), self._s, self.x, self.P, self._A, self._B, self._F, self._G,
                        self._u, q, self.meas_cov, H, self._z, *work, self._out)
        self._kernel = kalman_kernel.Bound(*self._arrays)
        self._run = self._kernel.update              # (t) -> (ax, ay, healthy)
        self._own = np.zeros(N_VECTOR)                   # update(m, t)'s input vector
        self._v = None                                   # the input vector bound to the kernel
        # the kernel as the interpreter runs it (numpy scalars: an overflow warns, so update() silences it)
        self._interpreted = isinstance(kalman_kernel.update, types.FunctionType)
        if compiled:        # numba's compilation of the same kernel over the same arrays (none if the extension is built)
            update = compile_kernel(kalman_kernel.update, HELPERS)
            if update is not kalman_kernel.update:
                self.run_kernel(update, interpreted=False)
        self.reset()

    def run_kernel(self, update, interpreted: bool) -> None:
        """Run ``update`` (a compilation of ``kalman_kernel.update``, or a
        stand-in with its signature: the tests' oracle; ``interpreted``: over
        numpy scalars, whose warnings are silenced) over this filter's arrays
        instead of the bound kernel."""
        arrays, out = self._arrays, self._out
        self._interpreted = interpreted

        def run(t: float) -> tuple[float, float, bool]:
            healthy = update(t, self._v, *arrays)
            return out.item(O_AX), out.item(O_AY), bool(healthy)
        self._run = run

    def reset(self) -> None:
        """The filter as at its start (the discretised model stays)."""
        self._kernel.reset()

    @property
    def healthy(self) -> bool:
        """The last update's health (the kernel's scalar state: the step's cycle kernel updates it too)."""
        return self._s.item(S_HEALTHY) == 1.0

    @property
    def t_last(self) -> float | None:
        """The time [s] of the last update (None: none since the start or a reset)."""
        return self._s.item(S_T_LAST) if self._s.item(S_STARTED) else None

    @property
    def nis(self) -> float:
        """The normalised innovation squared, smoothed over ``nis_window``."""
        return self._s.item(S_NIS)

    def update_inputs(self, v: np.ndarray, t: float) -> tuple[float, float]:
        """One cycle at ``t`` [s] over the input vector ``v`` (float64, FIELDS
        order, SI; bound to the kernel on first use, so hand the same array
        every cycle): (ax, ay) [m/s^2], NaN and a reset if the filter diverged
        (absurd inputs such as a car on its roof overflow it, which is
        reported through ``healthy``, not warnings). Compiled, the kernel's
        arithmetic is C's (nothing warns); interpreted, numpy's scalar
        warnings are silenced."""
        self._read(v)
        if self._interpreted:
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                ax, ay, _ = self._run(t)
        else:
            ax, ay, _ = self._run(t)
        return ax, ay


def from_calibration(cal, dt: float | None = None, compiled: bool = False) -> AccelerationKF:
    """The filter of calibration ``cal`` at period ``dt`` [s] (None: the configuration's)."""
    return AccelerationKF(cal.estimator, cal.inputs.fresh(), dt, compiled=compiled)
