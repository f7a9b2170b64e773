# Cython's types for kalman_kernel.py (pure-Python mode: this file augments the
# .py, which stays plain Python; setup.py compiles the pair at wheel build).
# Arrays: C-contiguous float64 memoryviews; indices and sums: C scalars. The
# layouts' numbers (palsctl.estimation.kalman_layout, palsctl.control.input_layout)
# are C constants here, imported once; the driver-input kernel's scalar functions
# are cimported (C calls, no Python between the kernels).
import cython
cimport libc.math as math       # math.sqrt, floor, isfinite: C's, not a Python call
from palsctl.control.input_kernel cimport imu_ax, imu_ay, load, longitudinal

cdef Py_ssize_t VY, R, AF, AR, DY, DR, AYM, RM, AX, DX, AXM, VX
cdef double VX_NOISE_PER_VR, AX_TRANSIENT, AY_LINEAR, SPEED_STD, TAU_X, SPEED_NOISE_PER_AX2, SPEED_STEP
cdef double MIN_SPEED, DT_MIN, DT_MAX, P0, NAN, INF
cdef Py_ssize_t P_MASS, P_YAW_INERTIA, P_A, P_B, P_CF, P_CR, P_RELAXATION, P_IMU_LAG, P_DT, P_NIS_LIMIT
cdef Py_ssize_t P_NIS_WINDOW, P_SETTLE_TIME
cdef Py_ssize_t S_STARTED, S_T_LAST, S_NIS, S_HEALTHY, S_SETTLED_AT, S_KEYED, S_KEY_V, S_KEY_DT, O_AX, O_AY, O_D2
cdef Py_ssize_t P_STEERING_RATIO, V_ACCEL_X, V_ACCEL_Y, V_BRAKE, V_PITCH, V_ROLL, V_SPEED, V_STEER, V_THROTTLE
cdef Py_ssize_t V_YAW_RATE

@cython.locals(n=Py_ssize_t, i=Py_ssize_t, j=Py_ssize_t, k=Py_ssize_t, d=double, s=double, ljj=double)
cpdef bint spd_inverse(double[:, ::1] S, double[:, ::1] M, double[:, ::1] SI) noexcept

@cython.locals(i=Py_ssize_t, k=Py_ssize_t, c=Py_ssize_t)
cpdef void nonzeros(double[:, ::1] A, long[:, ::1] NZ) noexcept

@cython.locals(n=Py_ssize_t, nu=Py_ssize_t, nz=Py_ssize_t, i=Py_ssize_t, j=Py_ssize_t, k=Py_ssize_t, c=Py_ssize_t,
               s=double, e=double, f=double, qi=double, kij=double, vyr=double, d2=double)
cpdef double cycle(double v, double dt, double cf, double cr, double mass,
                   double[::1] x, double[:, ::1] P, double[:, ::1] F, double[:, ::1] G, double[::1] u,
                   double[::1] q_density, double[:, ::1] meas_cov, double[:, ::1] H, double[::1] z,
                   double[::1] xp, double[:, ::1] Pp, double[:, ::1] FP, double[:, ::1] PHT,
                   double[:, ::1] S, double[:, ::1] M, double[:, ::1] SI, double[:, ::1] K, double[::1] y,
                   long[:, ::1] NF, long[:, ::1] NH) noexcept

@cython.locals(n=Py_ssize_t, m=Py_ssize_t, i=Py_ssize_t, j=Py_ssize_t, k=Py_ssize_t, s=double)
cpdef void discretise(double dt, double[:, ::1] A, double[:, ::1] B, double[:, ::1] F, double[:, ::1] G,
                      double[:, ::1] T1, double[:, ::1] T2) noexcept

@cython.locals(i=Py_ssize_t, j=Py_ssize_t, m=double, iz=double, a=double, b=double, cf=double, cr=double,
               tau=double, k=double)
cpdef void continuous(double v, double[::1] p, double[:, ::1] A, double[:, ::1] B) noexcept

@cython.locals(y=double, r=double, d=double)
cpdef double round5(double dt) noexcept

@cython.locals(n=Py_ssize_t, i=Py_ssize_t, j=Py_ssize_t)
cpdef void reset(double[::1] x, double[:, ::1] P, double[::1] s) noexcept

@cython.locals(first=bint, dt=double, v=double, ax_imu=double, ay_imu=double, vm=double, dtk=double, e=double,
               cf=double, cr=double, mass=double, d2=double, ax=double, ay=double, w=double, r=double,
               healthy=bint)
cpdef bint update(double t, double[::1] vec, double[::1] p, double[::1] pi, double[::1] s, double[::1] x,
                  double[:, ::1] P, double[:, ::1] A, double[:, ::1] B, double[:, ::1] F, double[:, ::1] G,
                  double[::1] u, double[::1] q_density, double[:, ::1] meas_cov, double[:, ::1] H, double[::1] z,
                  double[::1] xp, double[:, ::1] Pp, double[:, ::1] FP, double[:, ::1] T, double[:, ::1] PHT,
                  double[:, ::1] S, double[:, ::1] M, double[:, ::1] SI, double[:, ::1] K, double[::1] y,
                  long[:, ::1] NF, long[:, ::1] NH, double[::1] out) noexcept

cdef class Bound:
    cdef double[::1] p, pi, s, x, u, q_density, z, xp, y, out, vec
    cdef double[:, ::1] P, A, B, F, G, meas_cov, H, Pp, FP, T, PHT, K, S, M, SI
    cdef long[:, ::1] NF, NH
    cpdef void load(self, object m) except *
    cpdef tuple update(self, double t)
    cpdef void reset(self) noexcept
