# Cython's types for input_kernel.py (pure-Python mode: this file augments the
# .py, which stays plain Python; setup.py compiles the pair at wheel build).
# Arrays: C-contiguous float64 memoryviews; the layout's indices (palsctl.control.input_layout):
# C constants here, imported once. The Kalman kernel cimports the scalar functions.
import cython
cimport libc.math as math       # math.exp, sin, cos: C's, not a Python call

cdef double G
cdef Py_ssize_t O_AX, O_AY, P_AY_MAX, P_BRAKE_ACCEL_MAX, P_DRAG, P_DRIVE_ACCEL_MAX, P_DRIVE_POWER
cdef Py_ssize_t P_LATERAL_LAG, P_ROLLING, P_STEERING_RATIO, P_UNDERSTEER, P_UNDERSTEER_CUBIC, P_WHEELBASE
cdef Py_ssize_t S_AY, S_STARTED, S_T, V_ACCEL_X, V_ACCEL_Y, V_BRAKE, V_PITCH, V_ROLL, V_SPEED, V_STEER, V_THROTTLE
cdef Py_ssize_t V_YAW_RATE

@cython.locals(delta=double, v=double, k1=double, k3=double, ay=double, r=double, d=double, lim=double, c=double,
               out=double)
cpdef double lateral(double steering_wheel_angle, double speed, double[::1] p) noexcept

@cython.locals(v=double, drive=double, power=double, resist=double, ax=double)
cpdef double longitudinal(double throttle, double brake, double speed, double[::1] p) noexcept

cpdef double imu_ax(double accel_x, double pitch) noexcept

cpdef double imu_ay(double accel_y, double roll, double pitch) noexcept

cpdef void load(object m, double[::1] v) except *

@cython.locals(target=double, lag=double, dt=double)
cpdef void update(double t, double[::1] v, double[::1] p, double[::1] s, double[::1] out) noexcept

cpdef void reset(double[::1] s) noexcept

cdef class Bound:
    cdef double[::1] p, s, out, v
    cpdef void load(self, object m) except *
    cpdef tuple update(self, double t)
    cpdef void reset(self) noexcept
