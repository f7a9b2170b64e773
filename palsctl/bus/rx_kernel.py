"""The bus contract's arithmetic (palsctl.bus): E2E CRC and counter check,
bit unpacking and packing by each signal's layout, the receive checks
(range, plausible change) and the receive states' health, as loops over flat
arrays built once from the DBC -- no Python object per frame.

One source, three ways to run it (as palsctl.estimation.kalman_kernel): compiled
ahead of time by Cython from this file and ``rx_kernel.pxd`` (the daemon's path),
by numba through ``palsctl.compiled`` (the free functions), or interpreted (the
reference tests/test_rx_kernel.py holds the compiled ones to).

Arrays (int64 ``[..., column]`` unless said float64), built by
``codec.BusCodec`` and ``receive.Receiver``:
* ``lay`` [signal, L_*]: bit start, mask and sign bit of every payload signal of
  the DBC (message by message, in each message's signal order); ``layf``
  [signal, LF_*] (float64): scale, offset (DBC value = raw * scale + offset) and
  the DBC range the encoder saturates to;
* ``msg`` [message, M_*]: E2E data ID, first signal row, number of signals,
  DLC;
* ``chk`` [signal, C_*] and ``chkf`` [signal, CF_*] (float64): a receiver's
  accept range (half a quantisation step of slack) and largest change per frame
  (one step of slack), with flags saying whether each is checked;
* ``st`` [message, S_*]: a receiver's state per message (counts, last counter,
  the failure score; -1 for "none"), ``tim`` [message, T_*] (float64): its
  staleness timeout and the time of the last valid frame (NaN: none);
* ``val`` [signal] (float64): the last accepted values; ``work`` [signal]: a
  frame's values while it is checked.

The column names are listed in ``*_COLUMNS`` (what Python callers index by:
compiled, the constants are C values the module does not export).
Frames arrive as ``data`` (any bytes-like; ``n`` its length).
"""

COUNTER_MODULO = 15
COUNTER_INVALID = 15

# CounterStatus (e2e.py) and FrameResult (receive.py) values
CS_NONE = -1
CS_INITIAL = 0
CS_OK = 1
CS_OK_SOME_LOST = 2
CS_REPEATED = 3
CS_WRONG_SEQUENCE = 4
CS_INVALID = 5
FR_ACCEPTED = 0
FR_WRONG_DLC = 3
FR_CRC_ERROR = 4
FR_COUNTER_INVALID = 5
FR_REPEATED = 6
FR_WRONG_SEQUENCE = 7
FR_OUT_OF_RANGE = 8
FR_IMPLAUSIBLE_CHANGE = 9

L_START = 0
L_MASK = 1
L_SIGN = 2
LAYOUT_COLUMNS = ("start", "mask", "sign_bit")
LF_SCALE = 0
LF_OFFSET = 1
LF_MIN = 2
LF_MAX = 3
LAYOUTF_COLUMNS = ("scale", "offset", "minimum", "maximum")
M_DATA_ID = 0
M_SIG0 = 1
M_NSIG = 2
M_LENGTH = 3
MESSAGE_COLUMNS = ("data_id", "sig0", "nsig", "length")
C_RANGE = 0
C_STEP = 1
CHECK_COLUMNS = ("range", "step")
CF_LO = 0
CF_HI = 1
CF_STEP = 2
CF_SLACK = 3
CHECKF_COLUMNS = ("lo", "hi", "step", "step_slack")
S_LAST_COUNTER = 0
S_FRAMES = 1
S_ACCEPTED = 2
S_CRC = 3
S_DLC = 4
S_COUNTER = 5
S_LOST = 6
S_RANGE = 7
S_CHANGE = 8
S_SINCE = 9
S_SCORE = 10
S_STATUS = 11
S_VALUES = 12
STATE_COLUMNS = ("last_counter", "frames", "accepted", "crc_errors", "dlc_errors", "counter_errors", "lost",
                 "range_errors", "change_errors", "frames_since", "counter_score", "last_status", "has_values")
T_TIMEOUT = 0
T_LAST_VALID = 1
TIME_COLUMNS = ("timeout", "last_valid_t")
# health summary (``health``'s ``out``): the invalid messages as bits, three totals, then per message k
# HM_N figures from H_FLAGS + HM_N * k: its F_* flags and MessageHealth's counts, in that order
H_INVALID = 0
H_CRC = 1
H_COUNTER = 2
H_RANGE = 3
H_FLAGS = 4
HEALTH_COLUMNS = ("invalid_mask", "crc_errors", "counter_errors", "range_errors")
HM_FLAGS = 0
HM_FRAMES = 1
HM_ACCEPTED = 2
HM_CRC = 3
HM_DLC = 4
HM_COUNTER = 5
HM_LOST = 6
HM_RANGE = 7
HM_N = 8
HEALTH_MESSAGE_COLUMNS = ("flags", "frames", "accepted", "crc_errors", "dlc_errors", "counter_errors", "lost",
                          "range_errors")
F_VALID = 1
F_STALE = 2
F_COUNTER_OK = 4


def crc(table, data_id, data):
    """E2E profile 1 CRC (CRC-8 SAE J1850 by ``table``) over the 16-bit
    ``data_id``, low byte first, and bytes 1..7 of the 8-byte frame ``data``."""
    c = table[0xFF ^ (data_id & 0xFF)]
    c = table[c ^ (data_id >> 8)]
    for i in range(1, 8):
        c = table[c ^ data[i]]
    return c ^ 0xFF


def classify(last, counter, max_delta):
    """Profile 1's counter status (CS_*) of ``counter`` after the last accepted
    ``last`` (-1: none)."""
    if counter == COUNTER_INVALID or counter < 0 or counter > COUNTER_INVALID:
        return CS_INVALID
    if last < 0:
        return CS_INITIAL
    delta = (counter - last + COUNTER_MODULO) % COUNTER_MODULO     # non-negative: C's % truncates
    if delta == 0:
        return CS_REPEATED
    if delta == 1:
        return CS_OK
    if delta <= max_delta:
        return CS_OK_SOME_LOST
    return CS_WRONG_SEQUENCE


def decode(lay, layf, s0, ns, data, out):
    """Signals ``s0`` .. ``s0 + ns - 1`` of the 8-byte frame ``data`` into ``out``
    at the same rows (DBC units). The frame is read as two little-endian 32-bit
    halves, so no intermediate needs more than 63 bits (a C integer, a numpy
    int64)."""
    lo = 0
    hi = 0
    for i in range(4):
        b = data[i]
        lo |= b << (8 * i)
        b = data[i + 4]
        hi |= b << (8 * i)
    for s in range(s0, s0 + ns):
        start = lay[s, L_START]
        if start < 32:
            raw = ((lo >> start) | (hi << (32 - start))) & lay[s, L_MASK]
        else:
            raw = (hi >> (start - 32)) & lay[s, L_MASK]
        if raw & lay[s, L_SIGN]:
            raw -= lay[s, L_SIGN] << 1
        out[s] = raw * layf[s, LF_SCALE] + layf[s, LF_OFFSET]


def to_raw(layf, s, v):
    """Signal ``s``'s raw integer for the DBC value ``v`` saturated to its range:
    cantools' rounding (round((v - offset) / scale), halves to even)."""
    lo = layf[s, LF_MIN]
    hi = layf[s, LF_MAX]
    if v < lo:
        v = lo
    elif v > hi:
        v = hi
    x = (v - layf[s, LF_OFFSET]) / layf[s, LF_SCALE]
    n = int(x)                  # toward zero (a C cast compiled), then down to the floor
    if n > x:
        n -= 1
    d = x - n
    if d > 0.5 or (d == 0.5 and n % 2 != 0):
        n += 1
    return n


def encode(lay, layf, table, data_id, s0, ns, values, counter, out):
    """The protected 8-byte frame of signals ``s0`` .. ``s0 + ns - 1`` with the
    DBC values ``values`` (same rows; saturated to the DBC range) and alive
    counter ``counter`` into ``out`` (packed in 32-bit halves, as ``decode``
    reads them; an infinity saturates). False, ``out`` untouched, if a value is
    NaN (no frame encodes it)."""
    lo = counter << 8
    hi = 0
    for s in range(s0, s0 + ns):
        v = values[s]
        if v != v:
            return False
        raw = to_raw(layf, s, v) & lay[s, L_MASK]
        start = lay[s, L_START]
        if start < 32:
            lo |= (raw & ((1 << (32 - start)) - 1)) << start
            hi |= raw >> (32 - start)
        else:
            hi |= raw << (start - 32)
    for i in range(4):
        out[i] = (lo >> (8 * i)) & 0xFF
        out[i + 4] = (hi >> (8 * i)) & 0xFF
    out[0] = crc(table, data_id, out)
    return True


def quantise(layf, s0, ns, values, out):
    """What decoding ``encode``'s frame of ``values`` gives, without the bytes:
    each value saturated and rounded to its signal's resolution, into ``out``.
    False if a value is NaN (``out`` then partly written)."""
    for s in range(s0, s0 + ns):
        v = values[s]
        if v != v:
            return False
        out[s] = to_raw(layf, s, v) * layf[s, LF_SCALE] + layf[s, LF_OFFSET]
    return True


def stale(tim, k, t):
    """Message ``k`` has had no valid frame for longer than its timeout at ``t``."""
    last = tim[k, T_LAST_VALID]
    if last != last:
        return True
    return t - last > tim[k, T_TIMEOUT]


def accept(msg, chk, chkf, st, tim, val, work, k, t, frames):
    """A frame of message ``k`` that passed the E2E checks (``frames`` after the
    previous one by its counter), its values in ``work``: range-checked, checked
    for a plausible change from the last accepted values, and accepted into
    ``val``. The result (FR_*)."""
    s0 = msg[k, M_SIG0]
    ns = msg[k, M_NSIG]
    if st[k, S_SINCE] >= 0:
        st[k, S_SINCE] += frames
    for s in range(s0, s0 + ns):
        if chk[s, C_RANGE]:
            v = work[s]
            if not (chkf[s, CF_LO] <= v and v <= chkf[s, CF_HI]):
                st[k, S_RANGE] += 1
                return FR_OUT_OF_RANGE
    n = st[k, S_SINCE]
    if n >= 0 and st[k, S_VALUES] and not stale(tim, k, t):
        for s in range(s0, s0 + ns):
            if chk[s, C_STEP] and abs(work[s] - val[s]) > chkf[s, CF_STEP] * n + chkf[s, CF_SLACK]:
                st[k, S_RANGE] += 1
                st[k, S_CHANGE] += 1
                return FR_IMPLAUSIBLE_CHANGE
    for s in range(s0, s0 + ns):
        val[s] = work[s]
    st[k, S_SINCE] = 0
    st[k, S_VALUES] = 1
    tim[k, T_LAST_VALID] = t
    st[k, S_ACCEPTED] += 1
    return FR_ACCEPTED


def receive(lay, layf, msg, table, chk, chkf, st, tim, val, work, max_delta, fail_limit, k, data, n, t):
    """One frame ``data`` (``n`` bytes) of message ``k`` at time ``t`` [s]: DLC,
    CRC and counter checked (profile 1, ``max_delta``; the counter's failure
    score saturates at ``2 * fail_limit``), decoded and ``accept``-ed. Values
    change only on a wholly valid frame. The result (FR_*)."""
    st[k, S_FRAMES] += 1
    if n != msg[k, M_LENGTH]:
        st[k, S_DLC] += 1
        return FR_WRONG_DLC
    if data[0] != crc(table, msg[k, M_DATA_ID], data):
        st[k, S_CRC] += 1
        return FR_CRC_ERROR
    counter = data[1] & 0x0F
    last = st[k, S_LAST_COUNTER]
    status = classify(last, counter, max_delta)
    st[k, S_STATUS] = status
    if status == CS_INVALID or status == CS_REPEATED or status == CS_WRONG_SEQUENCE:
        st[k, S_COUNTER] += 1
        st[k, S_SCORE] = min(st[k, S_SCORE] + 1, 2 * fail_limit)
        if status == CS_INVALID:
            return FR_COUNTER_INVALID
        if status == CS_REPEATED:
            return FR_REPEATED
        st[k, S_LAST_COUNTER] = counter         # resynchronise on the new sequence
        st[k, S_SINCE] = -1                     # how many frames passed is unknown
        return FR_WRONG_SEQUENCE
    lost = 0
    if status == CS_OK_SOME_LOST:
        lost = (counter - last + COUNTER_MODULO) % COUNTER_MODULO - 1
    st[k, S_SCORE] = max(st[k, S_SCORE] - 1, 0)
    st[k, S_LOST] += lost
    st[k, S_LAST_COUNTER] = counter
    decode(lay, layf, msg[k, M_SIG0], msg[k, M_NSIG], data, work)
    return accept(msg, chk, chkf, st, tim, val, work, k, t, lost + 1)


# a batch sender's schedule (``offer_due``): per message offered, its receive state and where its
# values come from (int64 [offer, O_*]), its times (float64 [offer, OT_*])
O_STATE = 0
O_FROM_SAMPLE = 1
OFFER_COLUMNS = ("state", "from_sample")
OT_DUE = 0
OT_PERIOD = 1
OT_WITHHELD = 2
OFFER_TIME_COLUMNS = ("due", "period", "withheld_from")
OFFERED_NAN = -1


def offer_due(layf, msg, chk, chkf, st, tim, val, work, offers, times, field, factor, sample, t, eps):
    """The batch simulator's bus at ``t`` [s]: every offered message due (its
    next time ``times[j, OT_DUE]`` reached within ``eps``; the schedule then
    moves on by whole periods) and not withheld (``t`` before
    ``times[j, OT_WITHHELD]``) is delivered as a frame that cannot have been
    corrupted: its signals' values ``sample[field[s]] / factor[s]`` (SI to DBC
    units, signal row ``s``), quantised as its frame would carry them,
    counted and accepted (``accept``). A message whose values do not come from
    the sample (``offers[j, O_FROM_SAMPLE]`` 0: the caller gives them) is not
    delivered here: its bit ``1 << j`` in the result says it is due. A NaN
    value: ``OFFERED_NAN`` (negative), nothing after it delivered."""
    python = 0
    for j in range(offers.shape[0]):
        if t + eps >= times[j, OT_DUE]:
            while times[j, OT_DUE] <= t + eps:
                times[j, OT_DUE] += times[j, OT_PERIOD]
            if t < times[j, OT_WITHHELD]:
                k = offers[j, O_STATE]
                if offers[j, O_FROM_SAMPLE]:
                    s0 = msg[k, M_SIG0]
                    ns = msg[k, M_NSIG]
                    for s in range(s0, s0 + ns):
                        work[s] = sample[field[s]] / factor[s]
                    if not quantise(layf, s0, ns, work, work):
                        return OFFERED_NAN
                    st[k, S_FRAMES] += 1
                    accept(msg, chk, chkf, st, tim, val, work, k, t, 1)
                else:
                    python |= 1 << j
    return python


def health(st, tim, fail_limit, t, out):
    """The receive states' health at ``t`` into ``out`` (H_*, then per message
    its flags and counts, HM_*): valid = fresh and a trusted counter. Returns
    the invalid messages as bits (bit k: message k)."""
    mask = 0
    crc_errors = 0
    counter_errors = 0
    range_errors = 0
    for k in range(st.shape[0]):
        flags = 0
        is_stale = stale(tim, k, t)
        counter_ok = st[k, S_SCORE] < fail_limit
        if is_stale:
            flags |= F_STALE
        if counter_ok:
            flags |= F_COUNTER_OK
        if counter_ok and not is_stale:
            flags |= F_VALID
        else:
            mask |= 1 << k
        o = H_FLAGS + HM_N * k
        out[o + HM_FLAGS] = flags
        out[o + HM_FRAMES] = st[k, S_FRAMES]
        out[o + HM_ACCEPTED] = st[k, S_ACCEPTED]
        out[o + HM_CRC] = st[k, S_CRC]
        out[o + HM_DLC] = st[k, S_DLC]
        out[o + HM_COUNTER] = st[k, S_COUNTER]
        out[o + HM_LOST] = st[k, S_LOST]
        out[o + HM_RANGE] = st[k, S_RANGE]
        crc_errors += st[k, S_CRC]
        counter_errors += st[k, S_COUNTER]
        range_errors += st[k, S_RANGE]
    out[H_INVALID] = mask
    out[H_CRC] = crc_errors
    out[H_COUNTER] = counter_errors
    out[H_RANGE] = range_errors
    return mask


def inputs(st, val, rows, message, factor, fill, out):
    """SI values ``out[i] = val[rows[i]] * factor[i]`` of the inputs whose
    message (``message[i]``, a receive state) has values; ``fill[i]`` (0 for an
    optional message, NaN for a required one) where it has none yet."""
    for i in range(out.shape[0]):
        if st[message[i], S_VALUES]:
            out[i] = val[rows[i]] * factor[i]
        else:
            out[i] = fill[i]


class Codec:
    """A codec's layout and work space bound to the kernels once (a compiled
    kernel given an array acquires its buffer, ~0.1-0.6 us each; a bound one
    costs nothing): decode, encode and quantise message ``k`` through ``work``
    (the values, by signal row) and ``frame`` (8 bytes)."""

    def __init__(self, lay, layf, msg, table, work, frame):
        self.lay, self.layf, self.msg, self.table, self.work, self.frame = lay, layf, msg, table, work, frame

    def decode(self, k, data):
        """Message ``k``'s signals of the 8-byte ``data`` into ``work``."""
        decode(self.lay, self.layf, self.msg[k, M_SIG0], self.msg[k, M_NSIG], data, self.work)

    def encode(self, k, counter):
        """Message ``k``'s frame of ``work``'s values with ``counter`` into ``frame``;
        False if a value is not finite."""
        return encode(self.lay, self.layf, self.table, self.msg[k, M_DATA_ID], self.msg[k, M_SIG0],
                      self.msg[k, M_NSIG], self.work, counter, self.frame)

    def quantise(self, k):
        """Message ``k``'s values in ``work``, quantised in place; False if one is NaN."""
        return quantise(self.layf, self.msg[k, M_SIG0], self.msg[k, M_NSIG], self.work, self.work)

    def crc(self, data_id, data):
        return crc(self.table, data_id, data)


class Receive:
    """A receiver's arrays bound to the kernels once (see ``Codec``)."""

    def __init__(self, lay, layf, msg, table, chk, chkf, st, tim, val, work, max_delta, fail_limit, hout,
                 rows, message, factor, fill, inp):
        self.lay, self.layf, self.msg, self.table = lay, layf, msg, table
        self.chk, self.chkf, self.st, self.tim, self.val, self.work = chk, chkf, st, tim, val, work
        self.max_delta, self.fail_limit, self.hout = max_delta, fail_limit, hout
        self.rows, self.message, self.factor, self.fill, self.inp = rows, message, factor, fill, inp

    def receive(self, k, data, n, t):
        """``receive`` of a frame of message ``k``."""
        return receive(self.lay, self.layf, self.msg, self.table, self.chk, self.chkf, self.st, self.tim,
                       self.val, self.work, self.max_delta, self.fail_limit, k, data, n, t)

    def quantise(self, k):
        """Message ``k``'s values in ``work``, quantised in place; False if one is NaN."""
        return quantise(self.layf, self.msg[k, M_SIG0], self.msg[k, M_NSIG], self.work, self.work)

    def accept(self, k, t):
        """``accept`` of message ``k``'s values in ``work``, counted as a frame."""
        self.st[k, S_FRAMES] += 1
        return accept(self.msg, self.chk, self.chkf, self.st, self.tim, self.val, self.work, k, t, 1)

    def health(self, t):
        """``health`` into ``hout``; the invalid messages as bits."""
        return health(self.st, self.tim, self.fail_limit, t, self.hout)

    def inputs(self):
        """``inputs`` into ``inp``."""
        inputs(self.st, self.val, self.rows, self.message, self.factor, self.fill, self.inp)

    def bind_offers(self, offers, times, field, factor, sample):
        """A batch sender's schedule and sample vector for ``offer_due`` (see there)."""
        self.offers, self.times, self.offer_field, self.offer_factor, self.sample = offers, times, field, factor, sample

    def offer_due(self, t, eps):
        """``offer_due`` of the bound schedule at ``t`` [s]."""
        return offer_due(self.layf, self.msg, self.chk, self.chkf, self.st, self.tim, self.val, self.work,
                         self.offers, self.times, self.offer_field, self.offer_factor, self.sample, t, eps)
