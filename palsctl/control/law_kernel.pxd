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
cdef Py_ssize_t S_RUNG, S_MASK, S_FADE, S_FROM, S_LAW_T, S_STEP, S_OUT, S_OUT_VALID, S_OUT_AX, S_OUT_AY, S_PERIOD
cdef Py_ssize_t S_RAMP, S_TIMEOUT, S_FADE_STEP, S_KIND, S_MAX_STEP
cdef Py_ssize_t V_PITCH, V_ROLL, V_PITCH_RATE, V_ROLL_RATE, V_HEIGHT, V_SPEED, N_FIELDS
cdef long GATED_OK, REALLOCATE, RAN
cdef double NO_MODEL, FITTED, STEADY_STATE, TWO_PI, MAX_FLOAT, NAN, LAW_NONE, LAW_PID, LAW_FF, LAW_BAR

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

cpdef double faded(double w, double new, double old) noexcept

@cython.locals(i=Py_ssize_t)
cpdef void crossfade(double[::1] g, double w, object new, object old) except *

@cython.locals(i=Py_ssize_t)
cpdef void reset(double[::1] x) noexcept

@cython.locals(i=Py_ssize_t, kind=double, fade=double, gap=double, w=double, law_dt=double, law_t=double,
               cap=double, usable=bint, total=double)
cpdef bint law_intent(double[::1] s, double[:, ::1] P, double[:, ::1] X, double[::1] io, double[::1] g,
                      double[::1] v, double t, double dt, Py_ssize_t rung, long mask, bint inputs_finite,
                      double ax, double ay) noexcept

@cython.locals(i=Py_ssize_t, w=double)
cpdef void propose(double[::1] s, double[::1] g, double[::1] io) noexcept

@cython.locals(i=Py_ssize_t, step=double)
cpdef bint finish(double[::1] s, double[::1] g, double dt, double scale) noexcept

@cython.locals(code=long)
cpdef long step(double[::1] s, double[:, ::1] P, double[:, ::1] X, double[::1] io, double[::1] g, double[::1] v,
                double t, double dt, bint running, Py_ssize_t rung, long mask, bint inputs_finite, double ax,
                double ay, bint reallocate, double scale) noexcept

cdef class BoundLaw:
    cdef double[::1] p, x, io
    cdef Py_ssize_t f_pitch, f_roll, f_pitch_rate, f_roll_rate, f_height, f_speed, n_fields
    @cython.locals(t=tuple, s=double, v=double, i=Py_ssize_t)
    cpdef bint controller(self, object m, double ax, double ay, double dt, object saturated) except? False
    @cython.locals(t=tuple, i=Py_ssize_t)
    cpdef bint bar(self, object m) except? False
    cpdef tuple parts(self)
    cpdef tuple total(self)

cdef class BoundStep:
    cdef double[::1] s, io, g, v
    cdef double[:, ::1] P, X
    @cython.locals(values=tuple, i=Py_ssize_t)
    cpdef long cycle(self, object m, double t, double dt, bint running, Py_ssize_t rung, long mask,
                     bint inputs_finite, double ax, double ay, bint reallocate, double scale) except? -1
    @cython.locals(w=double, i=Py_ssize_t)
    cpdef void propose(self, object new) except *
    cpdef bint finish(self, double dt, double scale) noexcept
    cpdef tuple torque(self)
    cpdef tuple intent(self)
    cpdef tuple output(self)

cdef class BoundGate:
    cdef double[::1] g
    cpdef void propose(self, double w, object new, object old) except *
    cpdef tuple run(self, double scale, double max_step)
    @cython.locals(i=Py_ssize_t)
    cpdef void clear(self) noexcept
