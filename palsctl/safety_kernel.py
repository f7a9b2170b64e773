"""The safety supervisor's arithmetic (palsctl.safety): one cycle's rung choice,
streaks, trips and latches, state, torque ramp, and the corner monitor's
plausibility (frozen counts, command envelope, disagreement times and
integrals, derating, report losses and re-admission), as loops over
preallocated int64/float64 arrays written in place -- no allocation per cycle.

What each cycle changed is returned as bits (``EV_*``); ``palsctl.safety``
builds the events, their reasons and the views the rest of the code reads
(``Decision``, ``CornerMonitor.lost``...) in Python, and only when one is set.
The contract's facts (fault bits, states, the mode table's needs and ladders)
are written into the arrays by ``palsctl.safety`` once; this module knows
indices, not names.

One source, three ways to run it, as ``estimation.kalman_kernel``: compiled by
Cython at wheel build (types in ``safety_kernel.pxd``; the daemon's path),
compiled by numba (``palsctl.compiled``, the batch without the extension), or
interpreted: the reference that tests/test_safety_kernel.py holds the other
two to. Floating-point comparisons follow Python's ``min``/``max`` (the first
argument unless the second is strictly smaller/larger), so NaN goes the same
way in all three.

Masks: a *cause* is a watched message (bit k for ``palsctl.safety.WATCHED``'s
k-th), the estimator (``B_ESTIMATOR``) or a late command (``B_LATE``); a rung
index is its position in the contract's modes; corner bit i is corner i.

The cycle's inputs come as the receiver's arrays: the health report ``hout``
(``palsctl.bus.rx_kernel.health``'s summary, H_*/HM_*: the invalid messages as
bits, the error totals, each message's counts) and the input vector ``inp``
(``rx_kernel.inputs``': the controller inputs in SI, ``control.inputs.FIELDS``'
order); ``palsctl.safety`` plans once, per report's message names, where the
watched messages and each input's message sit in it (``si[I_WATCH_ROW:]``,
``si[I_INPUT_ROW:]``)."""

import numpy as np

from .safety_layout import (NAN, INF, DISAGREE_NM, DISAGREE_S, DISAGREE_IMPULSE, ENVELOPE_FRAMES, SILENT_FRAMES,
                            MIN_CORNERS, REARM_CLEAR_S, FOREIGN_HOLD, TIMES, N_RUNGS, N_CAUSES, B_ESTIMATOR, B_LATE,
                            I_STATE, I_RUNG, I_REQUESTED, I_LATCHED, I_LAST_CRC, I_LAST_COUNTER, I_LAST_FOREIGN,
                            I_PREV_STATE, I_PREV_RUNG, I_OUT, I_NEW_LATCHED, I_WORSE, I_AWAITING, I_STREAK, I_TRIPS,
                            I_RECOVERY, I_OVERRUN_LIMIT, I_LATCH_TRIPS, I_CALIBRATED, I_ST_ACTIVE, I_ST_DEGRADED,
                            I_ST_SAFE, I_ST_FAULT, I_OFF, I_F, K_INPUT_RANGE, K_CRC, K_COUNTER, K_FOREIGN,
                            K_OVERRUN, K_ESTIMATOR, K_ACTUATOR, K_TORQUE, K_CALIBRATION, K_CAN_BUS_OFF,
                            K_CAN_PASSIVE, K_LATE, K_LATCHED, K_DEGRADE, I_ACT_FATAL, I_ACT_DEGRADE, I_NEEDS,
                            I_RUNG_CAL, I_TIMING_SAFE, I_LADDER, N_SI, F_SCALE, F_FOREIGN_T, F_RAMP, F_DEADLINE,
                            F_LATCH_WINDOW, F_LATCH_T, F_TRIP_T, N_SF, C_LOST, C_DERATED, C_KEPT, C_SILENT,
                            C_BY_REPORT, C_NCMD, C_CMD_AT, C_HAVE_MEAS, C_EVENTS, C_EV, C_FROZEN, C_FAULTS,
                            C_LOSSES, C_REARM_LOSSES, C_FATAL, C_TIMED_OUT, C_DERATING, C_SHORTFALL, N_CI,
                            CE_REPORTED, CE_KEPT, CE_BACK, CE_SILENT, CE_DERATED, CE_DISAGREE, G_SINCE, G_EXCESS,
                            G_SHORT, G_DERATED, G_CLEAR_T, G_MEAS, G_LAST_MEAS, G_EV_LO, G_EV_HI, G_EV_FOR,
                            G_EV_EXCESS, G_LAST_T, G_REARM_WINDOW, G_FULL_SCALE, G_OUTSIDE, G_CMD, G_LOSS_T, N_CF,
                            EV_FOREIGN, EV_CORNER, EV_LATCH, EV_RUNG, EV_STATE, EV_CHANGED, IN_VALID,
                            IN_ESTIMATOR_OK, IN_TORQUE_VALID, IN_FAULTS, IN_MEASURED, IN_MEASURED_NEW,
                            IN_CAN_PASSIVE, IN_CAN_BUS_OFF, N_WATCHED, N_INPUTS, LOW32, H_INVALID, H_CRC, H_COUNTER,
                            H_RANGE, H_FLAGS, HM_N, HM_RANGE, K_MODE_REJECTED, I_WATCH_ROW, I_WATCH_FAULT,
                            I_LAST_RANGE, I_MISSING_FAULTS, I_MISSING_LOST, I_RANGE_TOTAL, I_FRESH, I_LAST_FAULTS,
                            I_INPUT_ROW, EV_OUTPUT, IN_REJECTED)


def supervisor_arrays():
    """Fresh (``si``, ``sf``): zeros, no rung, nothing latched, no foreign frame seen."""
    si, sf = np.zeros(N_SI, np.int64), np.zeros(N_SF)
    si[I_RUNG] = -1
    sf[F_FOREIGN_T] = -INF
    return si, sf


def corner_arrays():
    """Fresh (``ci``, ``cf``): every corner in, no disagreement, no command seen."""
    ci, cf = np.zeros(N_CI, np.int64), np.zeros(N_CF)
    rearm_corners(ci, cf)
    cf[G_LAST_T] = NAN
    return ci, cf


def rearm_corners(ci, cf):
    """Every corner back in, their disagreement and report histories forgotten
    (a mode request); the command ring and the last frame stay."""
    ci[C_LOST] = 0
    ci[C_DERATED] = 0
    ci[C_KEPT] = 0
    ci[C_SILENT] = 0
    ci[C_BY_REPORT] = 0
    for i in range(4):
        ci[C_LOSSES + i] = 0
        ci[C_FROZEN + i] = 0
        cf[G_SINCE + i] = NAN
        cf[G_EXCESS + i] = 0.0
        cf[G_SHORT + i] = 0.0


def note_command(ci, cf, t0, t1, t2, t3):
    """The gated command [N m] x4 into the ring of the last ENVELOPE_FRAMES."""
    k = G_CMD + 4 * ci[C_CMD_AT]
    cf[k] = t0
    cf[k + 1] = t1
    cf[k + 2] = t2
    cf[k + 3] = t3
    ci[C_CMD_AT] = (ci[C_CMD_AT] + 1) % ENVELOPE_FRAMES
    if ci[C_NCMD] < ENVELOPE_FRAMES:
        ci[C_NCMD] += 1


def recent(x, base, n, t, window):
    """The times ``x[base:base + n]`` later than ``t - window``, then ``t``,
    compacted at ``base``; their number (at most TIMES: the oldest goes)."""
    j = 0
    for k in range(n):
        v = x[base + k]
        if v > t - window:
            x[base + j] = v
            j += 1
    if j == TIMES:
        for k in range(TIMES - 1):
            x[base + k] = x[base + k + 1]
        j -= 1
    x[base + j] = t
    return j + 1


def corners(ci, cf, t, reports, measured_new):
    """One cycle of corner health (``CornerMonitor.update``) from this cycle's
    reports ``ci[C_FAULTS:]`` (``reports``: valid) and measured torques
    ``cf[G_MEAS:]`` (``measured_new``: valid and a new frame). Returns whether a
    corner had an event (each corner's in ``ci[C_EV + i]``, its figures in
    ``cf[G_EV_*]``)."""
    fatal = ci[C_FATAL]
    ci[C_EVENTS] = 0
    for i in range(4):
        ci[C_EV + i] = 0
    if reports:
        for i in range(4):
            bit = 1 << i
            if ci[C_FAULTS + i] & fatal:
                if not ci[C_LOST] & bit:      # lost by its own report
                    n = recent(cf, G_LOSS_T + i * TIMES, ci[C_LOSSES + i], t, cf[G_REARM_WINDOW])
                    ci[C_LOSSES + i] = n
                    ci[C_BY_REPORT] |= bit
                    cf[G_CLEAR_T + i] = NAN
                    ci[C_EV + i] = CE_REPORTED
                    if n >= ci[C_REARM_LOSSES]:
                        ci[C_KEPT] |= bit
                        ci[C_EV + i] = CE_KEPT
                    ci[C_LOST] |= bit
                    ci[C_EVENTS] |= bit
                elif ci[C_BY_REPORT] & bit:
                    cf[G_CLEAR_T + i] = NAN
            elif ci[C_BY_REPORT] & bit and not ci[C_KEPT] & bit:
                since = cf[G_CLEAR_T + i]
                if since != since:
                    cf[G_CLEAR_T + i] = t
                elif not t - since < REARM_CLEAR_S:        # clear long enough: back in
                    ci[C_BY_REPORT] &= ~bit
                    ci[C_LOST] &= ~bit
                    ci[C_SILENT] &= ~bit
                    cf[G_SINCE + i] = NAN
                    cf[G_EXCESS + i] = 0.0
                    ci[C_FROZEN + i] = 0
                    cf[G_EV_FOR + i] = t - since
                    ci[C_EV + i] = CE_BACK
                    ci[C_EVENTS] |= bit
    n_cmd = ci[C_NCMD]
    if not measured_new or n_cmd == 0:
        return ci[C_EVENTS] != 0
    if ci[C_HAVE_MEAS]:                       # frozen values: a corner that stopped answering
        least = SILENT_FRAMES
        for i in range(4):
            m = cf[G_MEAS + i]
            if m == cf[G_LAST_MEAS + i] and abs(m) < cf[G_FULL_SCALE] - 0.05:
                ci[C_FROZEN + i] += 1
            else:
                ci[C_FROZEN + i] = 0
            if ci[C_FROZEN + i] < least:
                least = ci[C_FROZEN + i]
        if least < SILENT_FRAMES:
            for i in range(4):
                bit = 1 << i
                if ci[C_FROZEN + i] >= SILENT_FRAMES and not ci[C_LOST] & bit:
                    ci[C_SILENT] |= bit
                    ci[C_LOST] |= bit
                    ci[C_EV + i] = CE_SILENT
                    ci[C_EVENTS] |= bit
    for i in range(4):
        cf[G_LAST_MEAS + i] = cf[G_MEAS + i]
    ci[C_HAVE_MEAS] = 1
    frame = 0.0 if cf[G_LAST_T] != cf[G_LAST_T] else t - cf[G_LAST_T]
    cf[G_LAST_T] = t
    # how far each measurement lies outside its command envelope (overshoot in the command's direction not
    # counted), and whether it is a derated corner's shortfall
    outside = 0
    for i in range(4):
        d = 0.0
        shortfall = 0
        bits = ci[C_FAULTS + i] if reports else 0
        if not bits & ci[C_TIMED_OUT]:
            cap = cf[G_DERATED + i] if ci[C_DERATED] & (1 << i) else INF
            lo = 0.0
            hi = 0.0
            for k in range(n_cmd):
                v = cf[G_CMD + 4 * k + i]
                v = v if v > -cap else -cap
                v = v if v < cap else cap
                if k == 0:
                    lo = v
                    hi = v
                else:
                    lo = v if v < lo else lo
                    hi = v if v > hi else hi
            m = cf[G_MEAS + i]
            if not (lo <= m <= hi) and not ((lo >= 0.0 and m > hi) or (hi <= 0.0 and m < lo)):
                given = m if lo > 0.0 else -m if hi < 0.0 else -1.0     # torque our way, short of the envelope
                if given >= DISAGREE_NM or (given >= 0.0 and bits & ci[C_DERATING]):
                    shortfall = 1
                d = m - hi
                d = lo - m if lo - m > d else d
        cf[G_OUTSIDE + i] = d
        ci[C_SHORTFALL + i] = shortfall
        if d > DISAGREE_NM:
            outside += 1
    if outside == 4:                          # all four at once: a suspect measurement, not four lost corners
        for i in range(4):
            cf[G_SINCE + i] = NAN
            cf[G_EXCESS + i] = 0.0
        return ci[C_EVENTS] != 0
    for i in range(4):
        bit = 1 << i
        d = cf[G_OUTSIDE + i]
        shortfall = ci[C_SHORTFALL + i]
        if d <= DISAGREE_NM:
            cf[G_SINCE + i] = NAN
            cf[G_EXCESS + i] = 0.0
            continue
        if cf[G_SINCE + i] != cf[G_SINCE + i]:
            cf[G_SINCE + i] = t
            cf[G_EXCESS + i] = 0.0
            cf[G_SHORT + i] = 0.0
        else:
            cf[G_EXCESS + i] += (d - DISAGREE_NM) * frame
        m = cf[G_MEAS + i]
        if shortfall and abs(m) > cf[G_SHORT + i]:
            cf[G_SHORT + i] = abs(m)
        long_enough = t - cf[G_SINCE + i] >= DISAGREE_S
        if ci[C_LOST] & bit or not (long_enough or (cf[G_EXCESS + i] >= DISAGREE_IMPULSE and not shortfall)):
            continue
        lo = cf[G_CMD + i]
        hi = lo
        for k in range(1, n_cmd):
            v = cf[G_CMD + 4 * k + i]
            lo = v if v < lo else lo
            hi = v if v > hi else hi
        cf[G_EV_LO + i] = lo
        cf[G_EV_HI + i] = hi
        cf[G_EV_FOR + i] = t - cf[G_SINCE + i]
        cf[G_EV_EXCESS + i] = cf[G_EXCESS + i]
        ci[C_EVENTS] |= bit
        if shortfall:            # it still pushes our way, only less: it keeps its share at what it gives
            lim = cf[G_DERATED + i] if ci[C_DERATED] & bit else INF
            cf[G_DERATED + i] = cf[G_SHORT + i] if cf[G_SHORT + i] < lim else lim
            ci[C_DERATED] |= bit
            cf[G_SINCE + i] = NAN
            cf[G_EXCESS + i] = 0.0
            ci[C_EV + i] = CE_DERATED
        else:
            ci[C_LOST] |= bit
            ci[C_EV + i] = CE_DISAGREE
    return ci[C_EVENTS] != 0


def supervise(si, sf, ci, cf, t, dt, lost, faults, crc, counter, foreign, overruns, act, flags):
    """One supervisor cycle (``Supervisor.step``) at time ``t`` [s], ``dt`` [s]
    after the previous one: ``lost``, the watched messages not valid (cause
    bits); ``faults``, the fault bits found in the health report (stale
    messages, range errors, a refused mode request); ``crc``, ``counter``, the
    receive error counts so far; ``foreign``, foreign frames so far;
    ``overruns`` in the last second; ``act``, the OR of the corners'
    Actuator_Health bits; ``flags``: the ``IN_*`` bits; the corners' reports
    and measured torques in ``ci[C_FAULTS:]``, ``cf[G_MEAS:]``. Returns the
    cycle's fault bits, with the ``EV_*`` bits of what changed above bit 32."""
    f = I_F
    ev = 0
    prev_state = si[I_STATE]
    prev_rung = si[I_RUNG]
    si[I_PREV_STATE] = prev_state
    si[I_PREV_RUNG] = prev_rung
    if crc > si[I_LAST_CRC]:
        faults |= si[f + K_CRC]
    if counter > si[I_LAST_COUNTER]:
        faults |= si[f + K_COUNTER]
    si[I_LAST_CRC] = crc
    si[I_LAST_COUNTER] = counter
    if foreign > si[I_LAST_FOREIGN]:
        if t - sf[F_FOREIGN_T] > FOREIGN_HOLD:
            ev |= EV_FOREIGN
        sf[F_FOREIGN_T] = t
    si[I_LAST_FOREIGN] = foreign
    if t - sf[F_FOREIGN_T] <= FOREIGN_HOLD:
        faults |= si[f + K_FOREIGN]
    if overruns > si[I_OVERRUN_LIMIT]:
        faults |= si[f + K_OVERRUN]
    if not flags & IN_ESTIMATOR_OK:
        faults |= si[f + K_ESTIMATOR]
        lost |= 1 << B_ESTIMATOR
    reports = flags & IN_FAULTS
    if not reports and act & si[I_ACT_FATAL]:       # no per-corner report: every corner has it
        reports = 1
        for i in range(4):
            ci[C_FAULTS + i] = act
    if corners(ci, cf, t, reports, (flags & IN_MEASURED) != 0 and (flags & IN_MEASURED_NEW) != 0):
        ev |= EV_CORNER
    gone = ci[C_LOST]
    n_lost = (gone & 1) + (gone >> 1 & 1) + (gone >> 2 & 1) + (gone >> 3 & 1)
    calibrated = si[I_CALIBRATED]
    if n_lost:
        faults |= si[f + K_ACTUATOR]
    fatal = n_lost > 4 - MIN_CORNERS or (n_lost > 0 and calibrated == 0)
    awaiting = fatal and (gone & ~ci[C_BY_REPORT] & 15) == 0 and (gone & ci[C_KEPT]) == 0
    fatal = fatal and not awaiting
    si[I_AWAITING] = awaiting
    if not flags & IN_TORQUE_VALID:
        faults |= si[f + K_TORQUE]
    if not calibrated:
        faults |= si[f + K_CALIBRATION]
    if not flags & IN_VALID:
        faults |= si[f + K_INPUT_RANGE]
    if flags & IN_CAN_BUS_OFF:
        faults |= si[f + K_CAN_BUS_OFF]
    elif flags & IN_CAN_PASSIVE:
        faults |= si[f + K_CAN_PASSIVE]
    if dt > sf[F_DEADLINE]:
        faults |= si[f + K_LATE]
        lost |= 1 << B_LATE
    # nothing runs: a torque the gate had to zero, a believed input non-finite, a bus we are not on
    nothing = ((flags & IN_TORQUE_VALID) == 0 or (flags & IN_VALID) == 0 or (flags & IN_CAN_BUS_OFF) != 0
               or awaiting)

    # the ladder: the best rung of the requested mode's whose needs are met (and not latched out); up only
    # after si[I_RECOVERY] cycles of health
    late = 1 << B_LATE
    req = si[I_REQUESTED]
    latched = si[I_LATCHED]
    if latched & late:                  # late commands no longer drop it: the chain is what copes
        lost &= ~late
    out = lost | (latched & ~late)
    usable = 0
    for r in range(N_RUNGS):            # every rung's health, so a mode request finds it
        if not nothing and not out & late and not out & si[I_NEEDS + r]:
            usable |= 1 << r
            si[I_STREAK + r] += 1
        else:
            si[I_STREAK + r] = 0
    chain = 0                           # the requested mode's rungs (a mask; their order: I_LADDER)
    for k in range(N_RUNGS):
        r = si[I_LADDER + N_RUNGS * req + k]
        if r < 0:
            break
        if calibrated or not si[I_RUNG_CAL + r]:
            if not latched & late or si[I_TIMING_SAFE + r] or r == si[I_OFF]:
                chain |= 1 << r
    available = chain & usable
    cur = prev_rung
    si[I_NEW_LATCHED] = 0
    if cur >= 0 and not chain & (1 << cur):        # the requested mode changed: no trip
        cur = -1
    elif cur >= 0 and not available & (1 << cur):  # a trip: the causes the rung needs that are out
        causes = 0 if nothing else (si[I_NEEDS + cur] | late) & out
        window = sf[F_LATCH_WINDOW]
        for k in range(N_CAUSES):
            if causes & (1 << k):
                n = recent(sf, F_TRIP_T + k * TIMES, si[I_TRIPS + k], t, window)
                si[I_TRIPS + k] = n
                if n >= si[I_LATCH_TRIPS] and not si[I_LATCHED] & (1 << k):
                    si[I_LATCHED] |= 1 << k
                    sf[F_LATCH_T + k] = t
                    si[I_NEW_LATCHED] |= 1 << k
                    ev |= EV_LATCH
        cur = -1
    best = -1
    at_best = 0
    at_prev = -1
    for k in range(N_RUNGS):
        r = si[I_LADDER + N_RUNGS * req + k]
        if r < 0:
            break
        if r == prev_rung and chain & (1 << r):
            at_prev = k
        if best < 0 and available & (1 << r) and (r == cur or si[I_STREAK + r] >= si[I_RECOVERY]):
            best = r
            at_best = k
    if best != prev_rung and at_prev >= 0 and best >= 0:
        ev |= EV_RUNG
        si[I_WORSE] = at_best > at_prev
        si[I_OUT] = out
    si[I_RUNG] = best
    if si[I_LATCHED]:
        faults |= si[f + K_LATCHED]
    degrade = ((act & si[I_ACT_DEGRADE]) != 0 or (faults & si[f + K_DEGRADE]) != 0 or n_lost > 0
               or ci[C_DERATED] != 0)

    state = prev_state
    active, degraded = si[I_ST_ACTIVE], si[I_ST_DEGRADED]
    if fatal and state != si[I_ST_FAULT]:
        state = si[I_ST_FAULT]
    elif state == si[I_ST_FAULT]:
        pass
    elif best < 0:
        if state == active or state == degraded:
            state = si[I_ST_SAFE]
    else:
        state = active if best == req and not degrade else degraded
    if state != prev_state:
        si[I_STATE] = state
        ev |= EV_STATE
    if state != prev_state or best != prev_rung:
        ev |= EV_CHANGED
    running = state == active or state == degraded
    target = 1.0 if running and best != si[I_OFF] else 0.0
    step = dt / sf[F_RAMP]
    scale = sf[F_SCALE]
    if scale < target:
        v = scale + step
        sf[F_SCALE] = v if v < target else target
    else:
        v = scale - step
        sf[F_SCALE] = v if v > target else target
    return faults | (ev << 32)


def report(si, hout):
    """The health report ``hout`` read for the watched messages (their rows
    ``si[I_WATCH_ROW:]``; deny by default: one missing from the report counts as
    invalid): the fault bits of those not valid and of new range errors (each
    message's looked at when the report's total moved -- the receiver's counts
    never fall -- or on a new plan), with their cause bits above bit 32."""
    invalid = hout[H_INVALID]
    faults = si[I_MISSING_FAULTS]
    lost = si[I_MISSING_LOST]
    for k in range(N_WATCHED):
        row = si[I_WATCH_ROW + k]
        if row >= 0 and (invalid >> row) & 1:
            faults |= si[I_WATCH_FAULT + k]
            lost |= 1 << k
    if si[I_FRESH] or hout[H_RANGE] != si[I_RANGE_TOTAL]:
        si[I_FRESH] = 0
        si[I_RANGE_TOTAL] = hout[H_RANGE]
        for k in range(N_WATCHED):
            row = si[I_WATCH_ROW + k]
            if row >= 0:
                n = hout[H_FLAGS + HM_N * row + HM_RANGE]
                if n > si[I_LAST_RANGE + k]:
                    faults |= si[I_F + K_INPUT_RANGE]
                si[I_LAST_RANGE + k] = n
    return faults | (lost << 32)


def inputs_valid(si, inp, hout):
    """Every input of a valid message is finite: ``inp[i]`` for each input whose
    message is in the report (row ``si[I_INPUT_ROW + i]``) and valid in
    ``hout`` (NaN or an infinity only from messages the ladder skips)."""
    invalid = hout[H_INVALID]
    for i in range(N_INPUTS):
        row = si[I_INPUT_ROW + i]
        if row >= 0 and not (invalid >> row) & 1:
            v = inp[i]
            if not abs(v) < INF:           # NaN or an infinity
                return False
    return True


def cycle(si, sf, ci, cf, hout, t, dt, foreign, overruns, act, flags):
    """One supervisor cycle (``Supervisor.step``) on the health report ``hout``:
    ``report``, the refused mode request (``IN_REJECTED`` in ``flags``), then
    ``supervise`` with the report's CRC and counter totals (the other
    arguments are ``supervise``'s). Returns the cycle's fault bits with the
    ``EV_*`` bits above bit 32, ``EV_OUTPUT`` among them when the fault bits or
    the scale differ from the last cycle's."""
    r = report(si, hout)
    faults = r & LOW32
    if flags & IN_REJECTED:
        faults |= si[I_F + K_MODE_REJECTED]
    scale = sf[F_SCALE]
    out = supervise(si, sf, ci, cf, t, dt, r >> 32, faults, hout[H_CRC], hout[H_COUNTER], foreign, overruns, act,
                    flags)
    faults = out & LOW32
    if faults != si[I_LAST_FAULTS] or sf[F_SCALE] != scale:
        out |= EV_OUTPUT << 32
    si[I_LAST_FAULTS] = faults
    return out


class Bound:
    """A supervisor's (and its corner monitor's) arrays bound to the kernels
    once (handing a compiled kernel a numpy array costs a buffer acquisition;
    a bound one nothing): the caller's arrays, written in place (keep them;
    never rebind them). ``hv``: the supervisor's copy of a health report
    (``hout``'s layout, as far as the kernel reads it); ``iv``: an input vector.
    ``si``, ``sf``, ``hv``, ``iv`` may be None for a corner monitor alone."""

    def __init__(self, si, sf, ci, cf, hv, iv):
        self.si, self.sf, self.ci, self.cf, self.hv, self.iv = si, sf, ci, cf, hv, iv

    def step(self, summary, t, dt, foreign, overruns, act, valid, estimator_ok, torque_valid, flags, faults,
             measured):
        """``cycle`` on a health report given as its summary (the list of
        ``hout``'s figures that ``bus.receive.Health`` holds), copied into ``hv``
        as far as ``report`` reads it (the totals, the watched messages' range
        errors); ``valid``, ``estimator_ok``, ``torque_valid`` and ``flags`` (the
        other ``IN_*`` bits) its flags; ``faults``: this cycle's corner reports
        (four Actuator_Health bit fields; None: not valid), ``measured``: a new
        Actuator_Status frame's torques [N m] x4 (None: none)."""
        for k in range(H_FLAGS):
            self.hv[k] = summary[k]
        for k in range(N_WATCHED):
            row = self.si[I_WATCH_ROW + k]
            if row >= 0:
                o = H_FLAGS + HM_N * row + HM_RANGE
                self.hv[o] = summary[o]
        if valid:
            flags |= IN_VALID
        if estimator_ok:
            flags |= IN_ESTIMATOR_OK
        if torque_valid:
            flags |= IN_TORQUE_VALID
        if faults is not None:
            flags |= IN_FAULTS
            for i in range(4):
                self.ci[C_FAULTS + i] = faults[i]
        if measured is not None:
            flags |= IN_MEASURED | IN_MEASURED_NEW
            for i in range(4):
                self.cf[G_MEAS + i] = measured[i]
        return self.cycle(t, dt, foreign, overruns, act, flags)

    def cycle(self, t, dt, foreign, overruns, act, flags):
        """``cycle`` on the bound arrays (``hv`` the report)."""
        return cycle(self.si, self.sf, self.ci, self.cf, self.hv, t, dt, foreign, overruns, act, flags)

    def valid_inputs(self, summary, m):
        """``inputs_valid`` of the inputs ``m`` (a sequence in FIELDS' order,
        copied into ``iv``) against a health report's summary (as ``step``'s)."""
        self.hv[H_INVALID] = summary[H_INVALID]
        for i in range(N_INPUTS):
            self.iv[i] = m[i]
        return self.check_inputs()

    def check_inputs(self):
        """``inputs_valid`` on the bound arrays."""
        return inputs_valid(self.si, self.iv, self.hv)

    def corners(self, t, reports, measured_new):
        """``corners`` on the bound arrays."""
        return corners(self.ci, self.cf, t, reports, measured_new)

    def note_command(self, t0, t1, t2, t3):
        """``note_command`` on the bound arrays."""
        note_command(self.ci, self.cf, t0, t1, t2, t3)

    def inputs(self, f0, f1, f2, f3, m0, m1, m2, m3):
        """This cycle's corner reports (Actuator_Health bits) and measured torques [N m]."""
        ci, cf = self.ci, self.cf
        ci[C_FAULTS] = f0
        ci[C_FAULTS + 1] = f1
        ci[C_FAULTS + 2] = f2
        ci[C_FAULTS + 3] = f3
        cf[G_MEAS] = m0
        cf[G_MEAS + 1] = m1
        cf[G_MEAS + 2] = m2
        cf[G_MEAS + 3] = m3
