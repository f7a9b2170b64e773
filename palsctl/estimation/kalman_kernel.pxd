# Cython's types for kalman_kernel.py (pure-Python mode: this file augments the
# .py, which stays plain Python; setup.py compiles the pair at wheel build).
# Arrays: C-contiguous float64 memoryviews; indices and sums: C scalars.
import cython
cimport libc.math as math       # math.sqrt: C's, not a Python call

# (the module's constants stay Python objects: kalman.py imports them)

@cython.locals(n=Py_ssize_t, i=Py_ssize_t, j=Py_ssize_t, k=Py_ssize_t, d=double, s=double, ljj=double)
cpdef bint spd_inverse(double[:, ::1] S, double[:, ::1] M, double[:, ::1] SI) noexcept

@cython.locals(n=Py_ssize_t, nu=Py_ssize_t, nz=Py_ssize_t, i=Py_ssize_t, j=Py_ssize_t, k=Py_ssize_t,
               s=double, e=double, f=double, qi=double, kij=double, vyr=double, d2=double)
cpdef double cycle(double v, double dt, double cf, double cr, double mass,
                   double[::1] x, double[:, ::1] P, double[:, ::1] F, double[:, ::1] G, double[::1] u,
                   double[::1] q_density, double[:, ::1] meas_cov, double[:, ::1] H, double[::1] z,
                   double[::1] xp, double[:, ::1] Pp, double[:, ::1] FP, double[:, ::1] PHT,
                   double[:, ::1] S, double[:, ::1] M, double[:, ::1] SI, double[:, ::1] K, double[::1] y) noexcept

@cython.locals(n=Py_ssize_t, m=Py_ssize_t, i=Py_ssize_t, j=Py_ssize_t, k=Py_ssize_t, s=double)
cpdef void discretise(double dt, double[:, ::1] A, double[:, ::1] B, double[:, ::1] F, double[:, ::1] G,
                      double[:, ::1] T1, double[:, ::1] T2) noexcept

cdef class Bound:
    cdef double[::1] x, u, q_density, z, xp, y
    cdef double[:, ::1] P, A, B, F, G, meas_cov, H, Pp, FP, T, PHT, K, S, M, SI
    cdef double cf, cr, mass
    cpdef double cycle(self, double v, double dt) noexcept
    cpdef void discretise(self, double dt) noexcept
