"""The Kalman estimator's arithmetic (palsctl.estimation.kalman): one
predict/update and the model's discretisation, as loops over preallocated
float64 arrays, written in place -- no allocation per cycle.

One source, three ways to run it (README, "The ECU build"):
- compiled ahead of time by Cython at wheel build (pure-Python mode: the types
  are in ``kalman_kernel.pxd`` beside this file, this file stays plain Python);
  the extension module then shadows this file on import -- the daemon's path,
  which needs neither numba nor writable-executable memory;
- compiled by numba (``palsctl.compiled``) when the extension is not built and
  the caller asks for it (the batch simulator in a development checkout);
- interpreted, as written: the reference that the equivalence test compares the
  other two with (tests/test_kalman_kernel.py), ~400x slower than compiled
  (~1.2 ms a cycle: too slow for the 500 Hz loop).

Loops, not numpy calls: at 13 states the cost of the filter in numpy is its
~15 calls' overhead, not their arithmetic; compiled loops do the same
arithmetic (about 2600 multiply-adds a cycle, the zeros of F and H
skipped) in a few microseconds.
Floating-point semantics are numpy's: NaN and infinity propagate, nothing
raises (a non-positive-definite innovation covariance gives NaN, which the
caller's finiteness check turns into a reset)."""

import math

from ..control.input_kernel import imu_ax, imu_ay, load, longitudinal
from ..control.input_layout import P_STEERING_RATIO, V_ACCEL_X, V_ACCEL_Y, V_BRAKE, V_PITCH, V_ROLL, V_SPEED, \
    V_STEER, V_THROTTLE, V_YAW_RATE
from .kalman_layout import (AF, AR, AX, AX_TRANSIENT, AXM, AY_LINEAR, AYM, DR, DT_MAX, DT_MIN, DX, DY, INF,
                            MIN_SPEED, NAN, O_AX, O_AY, O_D2, P0, P_A, P_CF, P_CR, P_DT, P_B, P_IMU_LAG, P_MASS,
                            P_NIS_LIMIT, P_NIS_WINDOW, P_RELAXATION, P_SETTLE_TIME, P_YAW_INERTIA, R, RM,
                            S_HEALTHY, S_KEY_DT, S_KEY_V, S_KEYED, S_NIS, S_SETTLED_AT, S_STARTED, S_T_LAST,
                            SPEED_NOISE_PER_AX2, SPEED_STD, SPEED_STEP, TAU_X, VX, VX_NOISE_PER_VR, VY)


def spd_inverse(S, M, SI):
    """Inverse ``SI`` of the symmetric positive-definite matrix ``S`` (the
    innovation covariance, 4x4) through its Cholesky factor S = L L^T:
    S^-1 = L^-T L^-1. ``M`` (same shape) is work space: L, then L^-1 (lower
    triangles). Returns False, with ``SI`` untouched, if ``S`` is not
    positive definite (or not finite)."""
    n = S.shape[0]
    for j in range(n):                      # Cholesky factor L into M's lower triangle
        d = S[j, j]
        for k in range(j):
            d -= M[j, k] * M[j, k]
        if not d > 0.0:
            return False
        ljj = math.sqrt(d)
        M[j, j] = ljj
        for i in range(j + 1, n):
            s = S[i, j]
            for k in range(j):
                s -= M[i, k] * M[j, k]
            M[i, j] = s / ljj
    for j in range(n):                      # L^-1 in place, column by column (forward substitution)
        M[j, j] = 1.0 / M[j, j]
        for i in range(j + 1, n):
            s = 0.0
            for k in range(j, i):
                s += M[i, k] * M[k, j]
            M[i, j] = -s / M[i, i]
    for i in range(n):                      # SI = (L^-1)^T L^-1, symmetric
        for j in range(i + 1):
            s = 0.0
            for k in range(i, n):
                s += M[k, i] * M[k, j]
            SI[i, j] = s
            SI[j, i] = s
    return True


def nonzeros(A, NZ):
    """The columns of ``A``'s entries that are not zero (NaN counts: it is
    not zero), row by row in column order, into ``NZ`` [rows x (cols + 1)]:
    NZ[i, 0] of them in NZ[i, 1:]. A product that skips zeros then visits
    exactly the entries, in exactly the order, that a test of each entry
    would."""
    for i in range(A.shape[0]):
        c = 0
        for k in range(A.shape[1]):
            if A[i, k] != 0.0:
                c += 1
                NZ[i, c] = k
        NZ[i, 0] = c


def cycle(v, dt, cf, cr, mass, x, P, F, G, u, q_density, meas_cov, H, z, xp, Pp, FP, PHT, S, M, SI, K, y, NF, NH):
    """One predict/update of state ``x`` [13] and covariance ``P`` [13x13], in
    place, at speed ``v`` [m/s] and period ``dt`` [s], with front and rear
    cornering stiffness ``cf``, ``cr`` [N/rad] and ``mass`` [kg], the
    discretised model ``F`` [13x13], ``G`` [13x2], inputs ``u`` = (road-wheel
    angle [rad], pedal-map ax [m/s^2]), base process noise ``q_density`` [13]
    (Q per second, diagonal), measurement covariance ``meas_cov`` [4x4],
    measurement matrix ``H`` [4x13] and measurements ``z`` [4]. ``xp`` [13],
    ``Pp``, ``FP`` [13x13], ``PHT``, ``K`` [13x4], ``S``, ``M``, ``SI`` [4x4],
    ``y`` [4], ``NF`` [13x14], ``NH`` [4x14] (int64: F's and H's non-zeros,
    ``nonzeros``): work space. Returns the normalised innovation squared (NaN,
    and a NaN state, if the innovation covariance is not positive definite)."""
    n = x.shape[0]
    nu = u.shape[0]
    nz = z.shape[0]
    vyr = x[VY] * x[R]
    for i in range(n):                      # xp = F x + G u
        s = 0.0
        for k in range(n):
            s += F[i, k] * x[k]
        for k in range(nu):
            s += G[i, k] * u[k]
        xp[i] = s
    xp[VX] += vyr * dt
    # Pp = F P F^T. F and H are sparse (the 13-state model: 49 of F's 169
    # entries, 5 of H's 52): products with them run over their non-zeros only
    nonzeros(F, NF)
    nonzeros(H, NH)
    for i in range(n):                      # FP = F P, row by row
        for j in range(n):
            FP[i, j] = 0.0
        for c in range(1, NF[i, 0] + 1):
            k = NF[i, c]
            f = F[i, k]
            for j in range(n):
                FP[i, j] += f * P[k, j]
    for i in range(n):                      # Pp = FP F^T
        for j in range(n):
            s = 0.0
            for c in range(1, NF[j, 0] + 1):
                k = NF[j, c]
                s += FP[i, k] * F[j, k]
            Pp[i, j] = s
    # process noise for this step: the model's known weak spots grow with the state
    for i in range(n):
        qi = q_density[i]
        if i == VX:                         # the unknown vy r: grows with |v r|
            e = math.sqrt(qi) + VX_NOISE_PER_VR * abs(xp[R] * v)
            qi = e * e
        elif i == DY:                       # the linear tyres' error: grows with |ay|
            e = ((cf * xp[AF] + cr * xp[AR]) / mass + xp[DY]) / AY_LINEAR
            qi *= 1.0 + e * e
        elif i == AX:                       # pedal-map transients
            e = (u[1] + xp[DX] - xp[AX]) / AX_TRANSIENT
            qi *= 1.0 + e * e
        Pp[i, i] += qi * dt
    # measurement update; P = (I - K H) Pp, which for the optimal gain equals
    # filterpy's Joseph form (I - K H) Pp (I - K H)' + K R K' at a fifth of its cost
    for i in range(nz):                     # y = z - H xp
        s = z[i]
        for k in range(n):
            s -= H[i, k] * xp[k]
        y[i] = s
    for i in range(n):                      # PHT = Pp H^T
        for j in range(nz):
            s = 0.0
            for c in range(1, NH[j, 0] + 1):
                k = NH[j, c]
                s += Pp[i, k] * H[j, k]
            PHT[i, j] = s
    for i in range(nz):                     # S = H PHT + R
        for j in range(nz):
            s = meas_cov[i, j]
            for c in range(1, NH[i, 0] + 1):
                k = NH[i, c]
                s += H[i, k] * PHT[k, j]
            S[i, j] = s
    if not spd_inverse(S, M, SI):
        for i in range(n):
            x[i] = NAN
        return NAN
    for i in range(n):                      # K = PHT SI; x = xp + K y
        s = xp[i]
        for j in range(nz):
            kij = 0.0
            for k in range(nz):
                kij += PHT[i, k] * SI[k, j]
            K[i, j] = kij
            s += kij * y[j]
        x[i] = s
    for i in range(n):                      # P = Pp - K PHT^T
        for j in range(n):
            s = Pp[i, j]
            for k in range(nz):
                s -= K[i, k] * PHT[j, k]
            P[i, j] = s
    d2 = 0.0                                # y^T SI y
    for i in range(nz):
        s = 0.0
        for j in range(nz):
            s += SI[i, j] * y[j]
        d2 += y[i] * s
    return d2


def discretise(dt, A, B, F, G, T1, T2):
    """F = exp(A dt) [n x n] and the input matrix G = int_0^dt exp(A s) ds B
    [n x m], to third order, written into ``F`` and ``G``; ``T1``, ``T2``
    [n x n]: work space. F = I + Ad (I + Ad (I/2 + Ad/6)),
    G = (I + Ad/2 + Ad Ad/6) B dt, with Ad = A dt."""
    n = A.shape[0]
    m = B.shape[1]
    for i in range(n):                      # T1 = I/2 + Ad/6
        for j in range(n):
            T1[i, j] = A[i, j] * dt / 6.0
        T1[i, i] += 0.5
    for i in range(n):                      # T2 = I + Ad T1
        for j in range(n):
            s = 0.0
            for k in range(n):
                s += A[i, k] * T1[k, j]
            T2[i, j] = s * dt
        T2[i, i] += 1.0
    for i in range(n):                      # F = I + Ad T2
        for j in range(n):
            s = 0.0
            for k in range(n):
                s += A[i, k] * T2[k, j]
            F[i, j] = s * dt
        F[i, i] += 1.0
    for i in range(n):                      # T1 = Ad Ad / 6 + Ad / 2 + I
        for j in range(n):
            s = 0.0
            for k in range(n):
                s += A[i, k] * A[k, j]
            T1[i, j] = s * dt * dt / 6.0 + 0.5 * A[i, j] * dt
        T1[i, i] += 1.0
    for i in range(n):                      # G = T1 B dt
        for j in range(m):
            s = 0.0
            for k in range(n):
                s += T1[i, k] * B[k, j]
            G[i, j] = s * dt


def continuous(v, p, A, B):
    """The single-track model's A [13x13] and B [13x2] (inputs: road-wheel
    angle [rad], pedal-map ax [m/s^2]) at speed ``v`` >= MIN_SPEED [m/s], with
    the car's facts ``p`` (P_*), written into ``A`` and ``B`` (kalman.py's
    model equations; the rest zero)."""
    for i in range(A.shape[0]):
        for j in range(A.shape[1]):
            A[i, j] = 0.0
        for j in range(B.shape[1]):
            B[i, j] = 0.0
    m, iz, a, b = p[P_MASS], p[P_YAW_INERTIA], p[P_A], p[P_B]
    cf, cr, tau, k = p[P_CF], p[P_CR], p[P_IMU_LAG], v / p[P_RELAXATION]
    A[VY, R] = -v
    A[VY, AF] = cf / m
    A[VY, AR] = cr / m
    A[VY, DY] = 1.0
    A[R, AF] = a * cf / iz
    A[R, AR] = -b * cr / iz
    A[R, DR] = 1.0
    A[AF, VY] = -k / v
    A[AF, R] = -k * a / v
    A[AF, AF] = -k
    B[AF, 0] = k
    A[AR, VY] = -k / v
    A[AR, R] = k * b / v
    A[AR, AR] = -k
    A[AYM, AF] = cf / m / tau
    A[AYM, AR] = cr / m / tau
    A[AYM, DY] = 1.0 / tau
    A[AYM, AYM] = -1.0 / tau
    A[RM, R] = 1.0 / tau
    A[RM, RM] = -1.0 / tau
    A[AX, AX] = -1.0 / TAU_X
    A[AX, DX] = 1.0 / TAU_X
    B[AX, 1] = 1.0 / TAU_X
    A[AXM, AX] = 1.0 / tau
    A[AXM, AXM] = -1.0 / tau
    A[VX, AX] = 1.0


def round5(dt):
    """``dt`` [s] rounded to 1e-5 s, half to even: Python's ``round(dt, 5)``
    wherever dt * 1e5 does not round across a half (its rounding error is
    below 1e-12 of a step for dt < 0.05 s) -- the key of the discretised
    model, so that a jittering period does not re-make it."""
    y = dt * 100000.0
    r = math.floor(y)
    d = y - r
    if d > 0.5 or (d == 0.5 and r - 2.0 * math.floor(0.5 * r) == 1.0):
        r += 1.0
    return r / 100000.0


def reset(x, P, s):
    """The filter as at its start: state ``x`` zero, covariance ``P``
    diagonal P0, the scalar state ``s`` (S_*) awaiting its first update
    (healthy, NIS zero, no settling time); the discretised model's key stays."""
    n = x.shape[0]
    for i in range(n):
        x[i] = 0.0
        for j in range(n):
            P[i, j] = 0.0
        P[i, i] = P0
    s[S_STARTED] = 0.0
    s[S_NIS] = 0.0
    s[S_HEALTHY] = 1.0
    s[S_SETTLED_AT] = -INF


def update(t, vec, p, pi, s, x, P, A, B, F, G, u, q_density, meas_cov, H, z, xp, Pp, FP, T, PHT, S, M, SI, K, y,
           NF, NH, out):
    """One cycle of the estimator at time ``t`` [s] over the cycle's input
    vector ``vec`` (control.input_layout's V_*, SI): the time step (the
    nominal P_DT at a (re)start, else since the last update, clamped to
    [DT_MIN, DT_MAX]), the start at the measured speed and ax, the discretised
    model re-made when the speed (at least MIN_SPEED) moved more than
    SPEED_STEP or the rounded period changed, the inputs (road-wheel angle,
    the driver-input model's pedal map with its parameters ``pi``), the
    measurements (gyro, the IMU's gravity-free ay and ax, wheel speed), the
    wheel speed's noise growing with ax^2, one ``cycle``, the estimate, and
    health: the NIS smoothed over P_NIS_WINDOW under P_NIS_LIMIT and past any
    settling time. A non-finite estimate or NIS resets the filter (``reset``),
    unhealthy for P_SETTLE_TIME. Writes (ax, ay) [m/s^2] (NaN after a reset)
    and the cycle's NIS into ``out`` (O_*), the scalar state into ``s``
    (S_*); returns the health. ``p``: the filter's parameters (P_*); the
    arrays as in ``cycle``, ``discretise`` (``FP``, ``T`` its work space) and
    ``continuous``."""
    first = s[S_STARTED] == 0.0
    if first:
        dt = p[P_DT]
    else:
        dt = t - s[S_T_LAST]
        if DT_MIN > dt:                     # min(max(dt, DT_MIN), DT_MAX)
            dt = DT_MIN
        if DT_MAX < dt:
            dt = DT_MAX
    s[S_STARTED] = 1.0
    s[S_T_LAST] = t
    v = vec[V_SPEED]
    ax_imu = imu_ax(vec[V_ACCEL_X], vec[V_PITCH])
    ay_imu = imu_ay(vec[V_ACCEL_Y], vec[V_ROLL], vec[V_PITCH])
    if first:                               # start at the measured speed and longitudinal acceleration
        x[VX] = v
        x[AX] = ax_imu
        x[AXM] = ax_imu
    vm = v                                  # max(v, MIN_SPEED)
    if MIN_SPEED > vm:
        vm = MIN_SPEED
    dtk = round5(dt)
    if s[S_KEYED] == 0.0 or dtk != s[S_KEY_DT] or abs(vm - s[S_KEY_V]) > SPEED_STEP:
        continuous(vm, p, A, B)
        discretise(dtk, A, B, F, G, FP, T)
        s[S_KEYED] = 1.0
        s[S_KEY_V] = vm
        s[S_KEY_DT] = dtk
    u[0] = vec[V_STEER] / pi[P_STEERING_RATIO]
    u[1] = longitudinal(vec[V_THROTTLE], vec[V_BRAKE], v, pi)
    z[0] = vec[V_YAW_RATE]
    z[1] = ay_imu
    z[2] = ax_imu
    z[3] = v
    e = SPEED_STD + SPEED_NOISE_PER_AX2 * ax_imu * ax_imu
    meas_cov[3, 3] = e * e
    cf, cr, mass = p[P_CF], p[P_CR], p[P_MASS]
    d2 = cycle(v, dt, cf, cr, mass, x, P, F, G, u, q_density, meas_cov, H, z, xp, Pp, FP, PHT, S, M, SI, K, y, NF,
               NH)
    out[O_D2] = d2
    ax = x[AX]
    ay = (cf * x[AF] + cr * x[AR]) / mass + x[DY]
    if not (math.isfinite(ax) and math.isfinite(ay) and math.isfinite(d2)):
        reset(x, P, s)
        s[S_SETTLED_AT] = t + p[P_SETTLE_TIME]
        s[S_HEALTHY] = 0.0
        out[O_AX] = NAN
        out[O_AY] = NAN
        return False
    w = 1.0                                 # min(1.0, dt / window)
    r = dt / p[P_NIS_WINDOW]
    if r < w:
        w = r
    s[S_NIS] += w * (d2 - s[S_NIS])
    healthy = s[S_NIS] < p[P_NIS_LIMIT] and t >= s[S_SETTLED_AT]
    s[S_HEALTHY] = 1.0 if healthy else 0.0
    out[O_AX] = ax
    out[O_AY] = ay
    return healthy


class Bound:
    """One filter's arrays, bound to ``update`` once: a compiled kernel handed
    a numpy array pays a buffer acquisition (~0.6 us each on this machine, 26
    of them a cycle), a bound array nothing. The arrays are the caller's, in
    ``update``'s order after the input vector, written in place (keep them;
    never rebind them); the input vector is bound with ``bind``."""

    def __init__(self, p, pi, s, x, P, A, B, F, G, u, q_density, meas_cov, H, z, xp, Pp, FP, T, PHT, S, M, SI,
                 K, y, NF, NH, out):
        self.p, self.pi, self.s, self.x, self.P, self.A, self.B, self.F, self.G = p, pi, s, x, P, A, B, F, G
        self.u, self.q_density, self.meas_cov, self.H, self.z = u, q_density, meas_cov, H, z
        self.xp, self.Pp, self.FP, self.T, self.PHT, self.S, self.M, self.SI, self.K, self.y = \
            xp, Pp, FP, T, PHT, S, M, SI, K, y
        self.NF, self.NH, self.out = NF, NH, out
        self.vec = out

    def bind(self, vec):
        """Read the input vector ``vec`` (float64, FIELDS order, SI) from now on."""
        self.vec = vec

    def load(self, m):
        """``m``'s fields (any object with the ControllerInputs fields) into
        the bound vector (control.input_kernel's ``load``)."""
        load(m, self.vec)

    def update(self, t):
        """``update`` at ``t`` [s] over the bound vector: (ax, ay) [m/s^2] and
        the health, Python floats and a bool."""
        healthy = update(t, self.vec, self.p, self.pi, self.s, self.x, self.P, self.A, self.B, self.F, self.G,
                         self.u, self.q_density, self.meas_cov, self.H, self.z, self.xp, self.Pp, self.FP, self.T,
                         self.PHT, self.S, self.M, self.SI, self.K, self.y, self.NF, self.NH, self.out)
        return (float(self.out[O_AX]), float(self.out[O_AY]), bool(healthy))

    def reset(self):
        """``reset`` of the bound state."""
        reset(self.x, self.P, self.s)
