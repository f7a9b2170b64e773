# Cython's types for rx_kernel.py (pure-Python mode: this file augments the .py,
# which stays plain Python; setup.py compiles the pair at wheel build).
# Arrays: C-contiguous int64 / float64 memoryviews, frames as bytes; indices and
# bit fields: C integers. The column constants are C values here (Python callers
# index by the *_COLUMNS names).
import cython

cdef long long COUNTER_MODULO, COUNTER_INVALID
cdef long long CS_NONE, CS_INITIAL, CS_OK, CS_OK_SOME_LOST, CS_REPEATED, CS_WRONG_SEQUENCE, CS_INVALID
cdef long long FR_ACCEPTED, FR_WRONG_DLC, FR_CRC_ERROR, FR_COUNTER_INVALID, FR_REPEATED, FR_WRONG_SEQUENCE
cdef long long FR_OUT_OF_RANGE, FR_IMPLAUSIBLE_CHANGE
cdef Py_ssize_t L_START, L_MASK, L_SIGN, LF_SCALE, LF_OFFSET, LF_MIN, LF_MAX
cdef Py_ssize_t M_DATA_ID, M_SIG0, M_NSIG, M_LENGTH, C_RANGE, C_STEP, CF_LO, CF_HI, CF_STEP, CF_SLACK
cdef Py_ssize_t S_LAST_COUNTER, S_FRAMES, S_ACCEPTED, S_CRC, S_DLC, S_COUNTER, S_LOST, S_RANGE, S_CHANGE
cdef Py_ssize_t S_SINCE, S_SCORE, S_STATUS, S_VALUES, T_TIMEOUT, T_LAST_VALID
cdef Py_ssize_t H_INVALID, H_CRC, H_COUNTER, H_RANGE, H_FLAGS
cdef Py_ssize_t HM_FLAGS, HM_FRAMES, HM_ACCEPTED, HM_CRC, HM_DLC, HM_COUNTER, HM_LOST, HM_RANGE, HM_N
cdef Py_ssize_t O_STATE, O_FROM_SAMPLE, OT_DUE, OT_PERIOD, OT_WITHHELD
cdef long long OFFERED_NAN
cdef long long F_VALID, F_STALE, F_COUNTER_OK

@cython.locals(c=cython.longlong, i=Py_ssize_t)
cpdef long long crc(long long[::1] table, long long data_id, const unsigned char[::1] data) noexcept

@cython.locals(delta=cython.longlong)
cpdef long long classify(long long last, long long counter, long long max_delta) noexcept

@cython.locals(lo=cython.longlong, hi=cython.longlong, b=cython.longlong, raw=cython.longlong,
               start=cython.longlong, i=Py_ssize_t, s=Py_ssize_t)
cpdef void decode(long long[:, ::1] lay, double[:, ::1] layf, Py_ssize_t s0, Py_ssize_t ns,
                  const unsigned char[::1] data, double[::1] out) noexcept

@cython.locals(lo=double, hi=double, x=double, d=double, n=cython.longlong)
cpdef long long to_raw(double[:, ::1] layf, Py_ssize_t s, double v) noexcept

@cython.locals(lo=cython.longlong, hi=cython.longlong, raw=cython.longlong, start=cython.longlong,
               v=double, i=Py_ssize_t, s=Py_ssize_t)
cpdef bint encode(long long[:, ::1] lay, double[:, ::1] layf, long long[::1] table, long long data_id,
                  Py_ssize_t s0, Py_ssize_t ns, double[::1] values, long long counter,
                  unsigned char[::1] out) noexcept

@cython.locals(s=Py_ssize_t, v=double)
cpdef bint quantise(double[:, ::1] layf, Py_ssize_t s0, Py_ssize_t ns, double[::1] values,
                    double[::1] out) noexcept

@cython.locals(last=double)
cpdef bint stale(double[:, ::1] tim, Py_ssize_t k, double t) noexcept

@cython.locals(s0=Py_ssize_t, ns=Py_ssize_t, s=Py_ssize_t, n=cython.longlong, v=double)
cpdef long long accept(long long[:, ::1] msg, long long[:, ::1] chk, double[:, ::1] chkf, long long[:, ::1] st,
                       double[:, ::1] tim, double[::1] val, double[::1] work, Py_ssize_t k, double t,
                       long long frames) noexcept

@cython.locals(counter=cython.longlong, last=cython.longlong, status=cython.longlong, lost=cython.longlong)
cpdef long long receive(long long[:, ::1] lay, double[:, ::1] layf, long long[:, ::1] msg, long long[::1] table,
                        long long[:, ::1] chk, double[:, ::1] chkf, long long[:, ::1] st, double[:, ::1] tim,
                        double[::1] val, double[::1] work, long long max_delta, long long fail_limit,
                        Py_ssize_t k, const unsigned char[::1] data, Py_ssize_t n, double t) noexcept

@cython.locals(python=cython.longlong, j=Py_ssize_t, k=Py_ssize_t, s0=Py_ssize_t, ns=Py_ssize_t, s=Py_ssize_t)
cpdef long long offer_due(double[:, ::1] layf, long long[:, ::1] msg, long long[:, ::1] chk, double[:, ::1] chkf,
                          long long[:, ::1] st, double[:, ::1] tim, double[::1] val, double[::1] work,
                          long long[:, ::1] offers, double[:, ::1] times, long long[::1] field, double[::1] factor,
                          double[::1] sample, double t, double eps) noexcept

@cython.locals(mask=cython.longlong, crc_errors=cython.longlong, counter_errors=cython.longlong,
               range_errors=cython.longlong, k=Py_ssize_t, o=Py_ssize_t, flags=cython.longlong, is_stale=bint, counter_ok=bint)
cpdef long long health(long long[:, ::1] st, double[:, ::1] tim, long long fail_limit, double t,
                       long long[::1] out) noexcept

@cython.locals(i=Py_ssize_t)
cpdef void inputs(long long[:, ::1] st, double[::1] val, long long[::1] rows, long long[::1] message,
                  double[::1] factor, double[::1] fill, double[::1] out) noexcept

cdef class Codec:
    cdef long long[:, ::1] lay, msg
    cdef double[:, ::1] layf
    cdef long long[::1] table
    cdef double[::1] work
    cdef unsigned char[::1] frame
    cpdef void decode(self, Py_ssize_t k, const unsigned char[::1] data) noexcept
    cpdef bint encode(self, Py_ssize_t k, long long counter) noexcept
    cpdef bint quantise(self, Py_ssize_t k) noexcept
    cpdef long long crc(self, long long data_id, const unsigned char[::1] data) noexcept

cdef class Receive:
    cdef long long[:, ::1] lay, msg, chk, st
    cdef double[:, ::1] layf, chkf, tim
    cdef long long[::1] table, hout, rows, message
    cdef double[::1] val, work, factor, fill, inp
    cdef long long max_delta, fail_limit
    cdef long long[:, ::1] offers
    cdef double[:, ::1] times
    cdef long long[::1] offer_field
    cdef double[::1] offer_factor, sample
    cpdef long long receive(self, Py_ssize_t k, const unsigned char[::1] data, Py_ssize_t n, double t) noexcept
    cpdef bint quantise(self, Py_ssize_t k) noexcept
    cpdef long long accept(self, Py_ssize_t k, double t) noexcept
    cpdef long long health(self, double t) noexcept
    cpdef void inputs(self) noexcept
    cpdef void bind_offers(self, long long[:, ::1] offers, double[:, ::1] times, long long[::1] field,
                           double[::1] factor, double[::1] sample)
    cpdef long long offer_due(self, double t, double eps) noexcept
