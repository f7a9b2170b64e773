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

import numpy as np

# state indices (kalman.py's model)
VY, R, AF, AR, DY, DR, AYM, RM, AX, DX, AXM, VX, BAX = range(13)
VX_NOISE_PER_VR = 0.1     # extra vx noise density per m/s^2 of v r (unknown vy r)
AX_TRANSIENT = 0.1        # [m/s^2] pedal-map step above which ax's process noise grows, tuned
AY_LINEAR = 2.0           # [m/s^2] scale of the model-error noise's growth with |ay|, tuned
NAN = float("nan")        # (compiled, ``math`` is C's libm, which has sqrt but no nan)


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


def cycle(v, dt, cf, cr, mass, x, P, F, G, u, q_density, meas_cov, H, z, xp, Pp, FP, PHT, S, M, SI, K, y):
    """One predict/update of state ``x`` [13] and covariance ``P`` [13x13], in
    place, at speed ``v`` [m/s] and period ``dt`` [s], with front and rear
    cornering stiffness ``cf``, ``cr`` [N/rad] and ``mass`` [kg], the
    discretised model ``F`` [13x13], ``G`` [13x2], inputs ``u`` = (road-wheel
    angle [rad], pedal-map ax [m/s^2]), base process noise ``q_density`` [13]
    (Q per second, diagonal), measurement covariance ``meas_cov`` [4x4],
    measurement matrix ``H`` [4x13] and measurements ``z`` [4]. ``xp`` [13],
    ``Pp``, ``FP`` [13x13], ``PHT``, ``K`` [13x4], ``S``, ``M``, ``SI`` [4x4],
    ``y`` [4]: work space. Returns the normalised innovation squared (NaN, and
    a NaN state, if the innovation covariance is not positive definite)."""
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
    # entries, 5 of H's 52): products with them skip their zeros
    for i in range(n):                      # FP = F P, row by row
        for j in range(n):
            FP[i, j] = 0.0
        for k in range(n):
            f = F[i, k]
            if f != 0.0:
                for j in range(n):
                    FP[i, j] += f * P[k, j]
    for i in range(n):                      # Pp = FP F^T
        for j in range(n):
            s = 0.0
            for k in range(n):
                f = F[j, k]
                if f != 0.0:
                    s += FP[i, k] * f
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
            for k in range(n):
                f = H[j, k]
                if f != 0.0:
                    s += Pp[i, k] * f
            PHT[i, j] = s
    for i in range(nz):                     # S = H PHT + R
        for j in range(nz):
            s = meas_cov[i, j]
            for k in range(n):
                f = H[i, k]
                if f != 0.0:
                    s += f * PHT[k, j]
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


class Bound:
    """One filter's arrays, bound to the kernels once: ``cycle`` and
    ``discretise`` take only scalars, because handing a compiled kernel a numpy
    array costs a buffer acquisition (~0.6 us each on this machine, 19 of them
    a cycle) and a bound array costs nothing. The arrays are the caller's and
    written in place (keep them; never rebind them): state ``x``, ``P``, model
    ``A``, ``B`` (continuous) and ``F``, ``G`` (discretised), ``u``,
    ``q_density``, ``meas_cov``, ``H``, ``z`` as in ``cycle``; the work space
    is allocated here."""

    def __init__(self, x, P, A, B, F, G, u, q_density, meas_cov, H, z, cf, cr, mass):
        n, nz = x.shape[0], z.shape[0]
        self.x, self.P, self.A, self.B, self.F, self.G = x, P, A, B, F, G
        self.u, self.q_density, self.meas_cov, self.H, self.z = u, q_density, meas_cov, H, z
        self.cf, self.cr, self.mass = cf, cr, mass
        self.xp, self.Pp, self.FP, self.T = np.zeros(n), np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
        self.PHT, self.K, self.y = np.zeros((n, nz)), np.zeros((n, nz)), np.zeros(nz)
        self.S, self.M, self.SI = np.zeros((nz, nz)), np.zeros((nz, nz)), np.zeros((nz, nz))

    def arrays(self):
        """``cycle``'s array arguments in order (to call another compilation of it)."""
        return (self.x, self.P, self.F, self.G, self.u, self.q_density, self.meas_cov, self.H, self.z,
                self.xp, self.Pp, self.FP, self.PHT, self.S, self.M, self.SI, self.K, self.y)

    def cycle(self, v, dt):
        """``cycle`` at speed ``v`` [m/s] and period ``dt`` [s]; the normalised innovation squared."""
        return cycle(v, dt, self.cf, self.cr, self.mass, self.x, self.P, self.F, self.G, self.u, self.q_density,
                     self.meas_cov, self.H, self.z, self.xp, self.Pp, self.FP, self.PHT, self.S, self.M, self.SI,
                     self.K, self.y)

    def discretise(self, dt):
        """``F``, ``G`` from ``A``, ``B`` at period ``dt`` [s] (``FP`` and ``T`` as work space)."""
        discretise(dt, self.A, self.B, self.F, self.G, self.FP, self.T)
