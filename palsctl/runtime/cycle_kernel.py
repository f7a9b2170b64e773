"""The control step's steady cycle as one kernel call (issue 19): the receive
states' health and input vector, the inputs' finiteness, the acceleration
estimate, the supervisor (its health report, the corner reports and measured
torques read straight from the receive states) and the running law, crossfade
and gate, with no Python between them.

It is ``step.InputReader.read`` followed by ``step.ControlStep.__call__``,
taken apart where Python has work to do:
* the mode requests (the loop's, the Controller_Mode_Request frames') come
  before the supervisor: the caller hands them to it first (a refused one:
  ``IN_REJECTED`` in ``flags``);
* a corner event, or a corner lost or derated: ``CONTINUE`` after the
  supervisor (the corner monitor's views and the re-allocation are Python's);
  the caller builds the events and runs the law;
* everything else -- events, the Decision, the telemetry -- is read from the
  arrays afterwards, and only when the supervisor's answer says so.

The arrays are those of the objects the Python path runs on (the receiver's,
the estimator's, the supervisor's, the step kernel's), so the two paths share
one state and either may run any cycle. One source, compiled by Cython with
``cycle_kernel.pxd`` (C calls into the four kernels) or interpreted;
tests/test_cycle_kernel.py holds it to the Python path.
"""

from ..bus.rx_kernel import HEALTH_COLUMNS, HEALTH_MESSAGE_COLUMNS, health, inputs
from ..control.input_kernel import imu_ax, imu_ay, update as driver_update
from ..control.input_layout import O_AX as DRIVER_AX, O_AY as DRIVER_AY, V_ACCEL_X, V_ACCEL_Y, V_PITCH, V_ROLL
from ..control.law_kernel import gate_offsets, step as law_step, step_bits
from ..estimation.kalman_kernel import update as kalman_update
from ..estimation.kalman_layout import O_AX as KALMAN_AX, O_AY as KALMAN_AY, S_HEALTHY
from ..safety_kernel import cycle as supervise, inputs_valid, note_command
from ..safety_layout import (C_DERATED, C_FAULTS, C_LOST, EV_CORNER, F_SCALE, G_MEAS, I_RUNG, I_ST_ACTIVE, I_ST_DEGRADED,
                             I_STATE, IN_ESTIMATOR_OK, IN_FAULTS, IN_MEASURED, IN_MEASURED_NEW, IN_TORQUE_VALID,
                             IN_VALID)

NAN = float("nan")
INF = float("inf")
H_FLAGS = len(HEALTH_COLUMNS)
HM_N = len(HEALTH_MESSAGE_COLUMNS)
HM_ACCEPTED = HEALTH_MESSAGE_COLUMNS.index("accepted")
GATED_OK, REALLOCATE, RAN = step_bits()
G_LAST = gate_offsets()[2]

# estimators (control.accel_source)
EST_NONE = 0            # no calibration: no feedforward, no estimate
EST_KALMAN = 1
EST_DRIVER = 2
EST_IMU = 3

# the answer: the supervisor's (its fault bits, its EV_* bits above bit 32), and above bit 56 these
SHIFT = 56
CONTINUE = 1            # done up to the supervisor: the caller runs the law (corner events, re-allocation)
LAW = 2                 # the law's bits (GATED_OK, REALLOCATE, RAN) from here


def codes():
    """{name: value} of the estimators' kinds and the answer's fields, as Python
    sees them (compiled, they are C constants the module does not export)."""
    return {"EST_NONE": EST_NONE, "EST_KALMAN": EST_KALMAN, "EST_DRIVER": EST_DRIVER, "EST_IMU": EST_IMU,
            "SHIFT": SHIFT, "CONTINUE": CONTINUE, "LAW": LAW}


class Cycle:
    """The arrays of one control step bound once: the receiver's kernel ``rx``
    (``rx_kernel.Receive``), the supervisor's ``sb`` (``safety_kernel.Bound``),
    the step kernel's ``ls`` (``law_kernel.BoundStep``), the estimator's
    (``kf``: ``kalman_kernel.Bound``, or ``dm``: ``input_kernel.Bound``, as
    ``est``, EST_*), the receive states' rows it reads (``ah``, ``ah_rows``:
    Actuator_Health and its four fault signals; ``status``: Actuator_Status;
    ``meas``: the input vector's first measured torque) and ``seen`` (int64:
    the Actuator_Status frames handed on, shared with the Python path)."""

    def __init__(self, rx, sb, ls, kf, dm, est, ah, ah_rows, status, meas, seen):
        self.rx, self.sb, self.ls, self.kf, self.dm, self.est = rx, sb, ls, kf, dm, est
        self.ah, self.status, self.meas = ah, status, meas
        self.ah0, self.ah1, self.ah2, self.ah3 = ah_rows
        self.seen = seen
        self.ax = NAN
        self.ay = NAN
        self.finite = False
        self.valid = False

    def run(self, t, dt, flags, foreign, overruns, torque_valid):
        """One cycle at ``t`` [s], ``dt`` [s] after the last: ``flags`` the CAN
        state's IN_* bits and IN_REJECTED (a mode request refused just before),
        ``foreign`` the foreign frames so far,
        ``overruns`` those of the last second, ``torque_valid`` the gate's
        last answer. Returns the answer (the module doc); the estimate, the
        inputs' finiteness and validity stay in ``ax``, ``ay``, ``finite``,
        ``valid``."""
        rx = self.rx
        sb = self.sb
        mask = health(rx.st, rx.tim, rx.fail_limit, t, rx.hout)
        inputs(rx.st, rx.val, rx.rows, rx.message, rx.factor, rx.fill, rx.inp)
        s = 0.0
        for i in range(rx.inp.shape[0]):
            s += rx.inp[i]
        finite = abs(s) < INF                   # the sum of the inputs: not NaN, not an infinity
        valid = finite
        if not finite:
            valid = inputs_valid(sb.si, rx.inp, rx.hout)
        act = 0
        if not mask >> self.ah & 1:             # the corners' reports: Actuator_Health valid
            f0 = int(rx.val[self.ah0])
            f1 = int(rx.val[self.ah1])
            f2 = int(rx.val[self.ah2])
            f3 = int(rx.val[self.ah3])
            sb.ci[C_FAULTS] = f0
            sb.ci[C_FAULTS + 1] = f1
            sb.ci[C_FAULTS + 2] = f2
            sb.ci[C_FAULTS + 3] = f3
            act = f0 | f1 | f2 | f3
            flags |= IN_FAULTS
        n = rx.hout[H_FLAGS + HM_N * self.status + HM_ACCEPTED]
        if n != self.seen[0] and not mask >> self.status & 1:    # a new Actuator_Status frame's torques
            for i in range(4):
                sb.cf[G_MEAS + i] = rx.inp[self.meas + i]
            flags |= IN_MEASURED | IN_MEASURED_NEW
        self.seen[0] = n
        ax = NAN
        ay = NAN
        ok = True
        if self.est == EST_KALMAN:
            kf = self.kf
            if finite:
                kalman_update(t, rx.inp, kf.p, kf.pi, kf.s, kf.x, kf.P, kf.A, kf.B, kf.F, kf.G, kf.u, kf.q_density,
                              kf.meas_cov, kf.H, kf.z, kf.xp, kf.Pp, kf.FP, kf.T, kf.PHT, kf.S, kf.M, kf.SI, kf.K,
                              kf.y, kf.NF, kf.NH, kf.out)
                ax = kf.out[KALMAN_AX]
                ay = kf.out[KALMAN_AY]
            ok = kf.s[S_HEALTHY] == 1.0
        elif self.est == EST_DRIVER:
            if finite:
                dm = self.dm
                driver_update(t, rx.inp, dm.p, dm.s, dm.out)
                ax = dm.out[DRIVER_AX]
                ay = dm.out[DRIVER_AY]
        elif self.est == EST_IMU:
            if finite:
                ax = imu_ax(rx.inp[V_ACCEL_X], rx.inp[V_PITCH])
                ay = imu_ay(rx.inp[V_ACCEL_Y], rx.inp[V_ROLL], rx.inp[V_PITCH])
        if valid:
            flags |= IN_VALID
        if ok:
            flags |= IN_ESTIMATOR_OK
        if torque_valid:
            flags |= IN_TORQUE_VALID
        self.ax = ax
        self.ay = ay
        self.finite = finite
        self.valid = valid
        r = supervise(sb.si, sb.sf, sb.ci, sb.cf, rx.hout, t, dt, foreign, overruns, act, flags)
        if (r >> 32) & EV_CORNER or sb.ci[C_LOST] or sb.ci[C_DERATED]:
            return r | CONTINUE << SHIFT
        running = sb.si[I_STATE] == sb.si[I_ST_ACTIVE] or sb.si[I_STATE] == sb.si[I_ST_DEGRADED]
        rung = sb.si[I_RUNG] if running else 0
        ls = self.ls
        code = law_step(ls.s, ls.P, ls.X, ls.io, ls.g, rx.inp, t, dt, running, rung, 0, finite, ax, ay, False,
                        sb.sf[F_SCALE])
        note_command(sb.ci, sb.cf, ls.g[G_LAST], ls.g[G_LAST + 1], ls.g[G_LAST + 2], ls.g[G_LAST + 3])
        return r | (code * LAW) << SHIFT
