# Cython's types for law_kernel.py (pure-Python mode: this file augments the
# .py, which stays plain Python; setup.py compiles the pair at wheel build).
# Arrays: C-contiguous float64 memoryviews; indices and sums: C scalars. The
# layout's index constants are C constants here (a Python global read per index
# would cost more than the arithmetic); the array sizes stay Python objects.
import cython
cimport libc.math as math       # math.exp: C's, not a Python call

cdef Py_ssize_t KP_PITCH, KP_ROLL, SIGNS, MODEL, FIT_AY, FIT_AX, AY_HI, SS_KX, DOWNFORCE, BETA, TRACK, BAR
cdef Py_ssize_t INTEGRAL, RATE_F, STARTED
cdef Py_ssize_t IN_PITCH, IN_ROLL, IN_PITCH_RATE, IN_ROLL_RATE, IN_HEIGHT, IN_SPEED, IN_AX, IN_AY, IN_SAT
cdef Py_ssize_t OUT_TOTAL, OUT_FF, OUT_PID
cdef Py_ssize_t G_PROPOSED, G_LIMIT, G_LAST, G_SAT
cdef double NO_MODEL, FITTED, STEADY_STATE, TWO_PI, MAX_FLOAT

cpdef bint finite(double v) noexcept

cpdef double leverage(double beta0, double beta1, double beta2, double s) noexcept

cpdef double beta(double[::1] p, double s) noexcept

@cython.locals(a_pitch=double, a_roll=double, saturated=bint, blocked=bint, i=Py_ssize_t, loop=Py_ssize_t,
               axis=Py_ssize_t, g=Py_ssize_t, signs=Py_ssize_t, angle=double, push=double, u=double)
cpdef void pid(double[::1] p, double[::1] x, double[::1] io, double dt) noexcept

@cython.locals(af=double, ar=double, dx=double, df=double, dr=double, mirror=bint, a=double, hi=double,
               a_c=double, a_extra=double, i=Py_ssize_t, j=Py_ssize_t, c1=double, c2=double, c3=double,
               f=double, slope=double)
cpdef void delta_fz(double[::1] p, double ax, double ay, double speed, double[::1] out, Py_ssize_t k) noexcept

@cython.locals(ax=double, ay=double, i=Py_ssize_t)
cpdef void feedforward_pid(double[::1] p, double[::1] x, double[::1] io, double dt) noexcept

@cython.locals(s=double, i=Py_ssize_t, axle=Py_ssize_t, s_l=double, s_r=double, track=double, force=double)
cpdef bint bar(double[::1] p, double[::1] io) noexcept

@cython.locals(ok=bint, i=Py_ssize_t, v=double, lim=double, last=double)
cpdef bint gate(double[::1] g, double scale, double max_step) noexcept

@cython.locals(i=Py_ssize_t)
cpdef void crossfade(double[::1] g, double w, object new, object old) except *

cdef class BoundLaw:
    cdef double[::1] p, x, io
    cdef Py_ssize_t f_pitch, f_roll, f_pitch_rate, f_roll_rate, f_height, f_speed, n_fields
    @cython.locals(t=tuple, s=double, v=double, i=Py_ssize_t)
    cpdef bint controller(self, object m, double ax, double ay, double dt, object saturated) except? False
    @cython.locals(t=tuple, i=Py_ssize_t)
    cpdef bint bar(self, object m) except? False
    cpdef tuple parts(self)
    cpdef tuple total(self)

cdef class BoundGate:
    cdef double[::1] g
    cpdef void propose(self, double w, object new, object old) except *
    cpdef tuple run(self, double scale, double max_step)
    @cython.locals(i=Py_ssize_t)
    cpdef void clear(self) noexcept
