# Cython's types for safety_kernel.py (pure-Python mode: this file augments the
# .py, which stays plain Python; setup.py compiles the pair at wheel build).
# Arrays: C-contiguous int64 (long on LP64 Linux) and float64 memoryviews; the
# health report as the rx kernel types it (long long: rx_kernel.pxd's ``out``),
# so that a compiled caller hands the receiver's own view through;
# indices, masks and figures: C scalars.
import cython

# the layout's and the rules' numbers (palsctl.safety_layout): C constants here, imported once
cdef double NAN, INF, DISAGREE_NM, DISAGREE_S, DISAGREE_IMPULSE, REARM_CLEAR_S, FOREIGN_HOLD
cdef long ENVELOPE_FRAMES, SILENT_FRAMES, MIN_CORNERS, TIMES, N_RUNGS, N_CAUSES, B_ESTIMATOR, B_LATE, I_STATE
cdef long I_RUNG, I_REQUESTED, I_LATCHED
cdef long I_LAST_CRC, I_LAST_COUNTER, I_LAST_FOREIGN, I_PREV_STATE, I_PREV_RUNG, I_OUT, I_NEW_LATCHED
cdef long I_WORSE, I_AWAITING
cdef long I_STREAK, I_TRIPS, I_RECOVERY
cdef long I_OVERRUN_LIMIT, I_LATCH_TRIPS, I_CALIBRATED, I_ST_ACTIVE, I_ST_DEGRADED, I_ST_SAFE, I_ST_FAULT
cdef long I_OFF, I_F
cdef long K_INPUT_RANGE, K_CRC, K_COUNTER
cdef long K_FOREIGN, K_OVERRUN, K_ESTIMATOR, K_ACTUATOR, K_TORQUE, K_CALIBRATION, K_CAN_BUS_OFF
cdef long K_CAN_PASSIVE, K_LATE
cdef long K_LATCHED, K_DEGRADE, I_ACT_FATAL
cdef long I_ACT_DEGRADE, I_NEEDS, I_RUNG_CAL, I_TIMING_SAFE, I_LADDER, N_SI, F_SCALE, F_FOREIGN_T, F_RAMP
cdef long F_DEADLINE, F_LATCH_WINDOW, F_LATCH_T
cdef long F_TRIP_T, N_SF, C_LOST, C_DERATED, C_KEPT, C_SILENT, C_BY_REPORT, C_NCMD, C_CMD_AT
cdef long C_HAVE_MEAS, C_EVENTS, C_EV
cdef long C_FROZEN, C_FAULTS, C_LOSSES, C_REARM_LOSSES, C_FATAL, C_TIMED_OUT, C_DERATING, C_SHORTFALL, N_CI
cdef long CE_REPORTED, CE_KEPT, CE_BACK
cdef long CE_SILENT, CE_DERATED, CE_DISAGREE, G_SINCE, G_EXCESS, G_SHORT, G_DERATED, G_CLEAR_T, G_MEAS
cdef long G_LAST_MEAS, G_EV_LO, G_EV_HI
cdef long G_EV_FOR, G_EV_EXCESS, G_LAST_T, G_REARM_WINDOW, G_FULL_SCALE, G_OUTSIDE, G_CMD, G_LOSS_T, N_CF
cdef long EV_FOREIGN, EV_CORNER, EV_LATCH
cdef long EV_RUNG, EV_STATE, EV_CHANGED, IN_VALID, IN_ESTIMATOR_OK, IN_TORQUE_VALID, IN_FAULTS
cdef long IN_MEASURED, IN_MEASURED_NEW
cdef long IN_CAN_PASSIVE, IN_CAN_BUS_OFF
cdef long N_WATCHED, N_INPUTS, LOW32, H_INVALID, H_CRC, H_COUNTER, H_RANGE, H_FLAGS, HM_N, HM_RANGE
cdef long K_MODE_REJECTED, I_WATCH_ROW, I_WATCH_FAULT, I_LAST_RANGE, I_MISSING_FAULTS, I_MISSING_LOST
cdef long I_RANGE_TOTAL, I_FRESH, I_LAST_FAULTS, I_INPUT_ROW, EV_OUTPUT, IN_REJECTED

cpdef void rearm_corners(long[::1] ci, double[::1] cf) noexcept

cpdef void note_command(long[::1] ci, double[::1] cf, double t0, double t1, double t2, double t3) noexcept

@cython.locals(j=Py_ssize_t, k=Py_ssize_t, v=double)
cpdef long recent(double[::1] x, Py_ssize_t base, Py_ssize_t n, double t, double window) noexcept

@cython.locals(fatal=long, i=Py_ssize_t, k=Py_ssize_t, bit=long, n=long, since=double, n_cmd=Py_ssize_t,
               least=long, m=double, frame=double, outside=long, d=double, shortfall=long, bits=long, cap=double,
               lo=double, hi=double, v=double, given=double, long_enough=bint, lim=double)
cpdef bint corners(long[::1] ci, double[::1] cf, double t, bint reports, bint measured_new) noexcept

@cython.locals(f=Py_ssize_t, ev=long, prev_state=long, prev_rung=long, reports=bint, i=Py_ssize_t, gone=long,
               n_lost=long, calibrated=long, fatal=bint, awaiting=bint, nothing=bint, late=long, req=long,
               latched=long, out=long, usable=long, r=long, chain=long, k=Py_ssize_t, available=long, cur=long,
               causes=long, window=double, n=long, best=long, at_best=long, at_prev=long, degrade=bint,
               state=long, active=long, degraded=long, running=bint, target=double, step=double, scale=double,
               v=double)
cpdef long supervise(long[::1] si, double[::1] sf, long[::1] ci, double[::1] cf, double t, double dt, long lost,
                     long faults, long crc, long counter, long foreign, long overruns, long act, long flags) noexcept

@cython.locals(invalid=long, faults=long, lost=long, k=Py_ssize_t, row=long, n=long)
cpdef long report(long[::1] si, long long[::1] hout) noexcept

@cython.locals(invalid=long, i=Py_ssize_t, row=long, v=double)
cpdef bint inputs_valid(long[::1] si, double[::1] inp, long long[::1] hout) noexcept

@cython.locals(r=long, faults=long, scale=double, out=long)
cpdef long cycle(long[::1] si, double[::1] sf, long[::1] ci, double[::1] cf, long long[::1] hout, double t,
                 double dt, long foreign, long overruns, long act, long flags) noexcept

@cython.final
cdef class Bound:
    cdef long[::1] si, ci
    cdef long long[::1] hv
    cdef double[::1] sf, cf, iv
    @cython.locals(k=Py_ssize_t, i=Py_ssize_t, row=long, o=Py_ssize_t)
    cpdef long step(self, list summary, double t, double dt, long foreign, long overruns, long act, bint valid,
                    bint estimator_ok, bint torque_valid, long flags, object faults, object measured) except? -1
    cpdef long cycle(self, double t, double dt, long foreign, long overruns, long act, long flags) noexcept
    @cython.locals(i=Py_ssize_t)
    cpdef bint valid_inputs(self, list summary, object m) except? -1
    cpdef bint check_inputs(self) noexcept
    cpdef bint corners(self, double t, bint reports, bint measured_new) noexcept
    cpdef void note_command(self, double t0, double t1, double t2, double t3) noexcept
    cpdef void inputs(self, long f0, long f1, long f2, long f3, double m0, double m1, double m2, double m3) noexcept
