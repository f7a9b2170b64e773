# Cython's types for cycle_kernel.py (pure-Python mode: this file augments the
# .py, which stays plain Python; setup.py compiles the pair at wheel build).
# The four kernels' functions and binding classes are cimported: C calls and
# C-level attribute reads, no Python between the kernels. The layouts' numbers
# are C constants here, set once at import from the Python-visible layouts.
import cython
from palsctl.bus.rx_kernel cimport Receive, health, inputs
from palsctl.control.input_kernel cimport Bound as DriverBound, imu_ax, imu_ay, update as driver_update
from palsctl.control.law_kernel cimport BoundStep, step as law_step
from palsctl.estimation.kalman_kernel cimport Bound as KalmanBound, update as kalman_update
from palsctl.safety_kernel cimport Bound as SafetyBound, cycle as supervise, inputs_valid, note_command

cdef double NAN, INF
cdef Py_ssize_t H_FLAGS, HM_N, HM_ACCEPTED, G_LAST, KALMAN_AX, KALMAN_AY, S_HEALTHY
cdef Py_ssize_t DRIVER_AX, DRIVER_AY, V_ACCEL_X, V_ACCEL_Y, V_PITCH, V_ROLL
cdef Py_ssize_t C_DERATED, C_FAULTS, C_LOST, F_SCALE, G_MEAS, I_RUNG, I_ST_ACTIVE, I_ST_DEGRADED, I_STATE
cdef long EV_CORNER, IN_ESTIMATOR_OK, IN_FAULTS, IN_MEASURED, IN_MEASURED_NEW, IN_TORQUE_VALID, IN_VALID
cdef long GATED_OK, REALLOCATE, RAN, EST_NONE, EST_KALMAN, EST_DRIVER, EST_IMU, SHIFT, CONTINUE, LAW

cdef class Cycle:
    cdef Receive rx
    cdef SafetyBound sb
    cdef BoundStep ls
    cdef KalmanBound kf
    cdef DriverBound dm
    cdef long est
    cdef Py_ssize_t ah, ah0, ah1, ah2, ah3, status, meas
    cdef long long[::1] seen
    cdef public double ax, ay
    cdef public bint finite, valid
    @cython.locals(rx=Receive, sb=SafetyBound, ls=BoundStep, kf=KalmanBound, dm=DriverBound,
                   mask=cython.longlong, s=double, i=Py_ssize_t, finite=bint, valid=bint, act=long,
                   f0=long, f1=long, f2=long, f3=long, n=cython.longlong, ax=double, ay=double, ok=bint,
                   r=long, running=bint, rung=Py_ssize_t, code=long)
    cpdef long run(self, double t, double dt, long flags, long foreign, long overruns, bint torque_valid) noexcept
