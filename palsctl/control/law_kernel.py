"""The control laws' and the gate's arithmetic (palsctl.control: pid,
feedforward, controller, virtual_arb, gate) as scalar loops over flat
preallocated float64 arrays, written in place -- no allocation per cycle.

One source, three ways to run it, as ``palsctl.estimation.kalman_kernel``:
compiled ahead of time by Cython at wheel build (the types in
``law_kernel.pxd``; the extension shadows this file on import: the daemon's
and, where built, the batch's path), interpreted as written -- the reference
that tests/test_law_kernel.py holds the compiled ones to, ~4x slower than the
object code it replaced (numpy scalar indexing) -- or, the functions above the
bindings, by numba (``palsctl.compiled(fn, NUMBA_HELPERS)``: a simulation loop
compiled whole can call them; the bindings themselves are Cython's or
interpreted).

Arrays (their layout is named by the index constants below):

* ``p`` [NP]: a law's parameters, written once (``params`` and the ``pack_*``
  functions): the PID's gains per axis and its loops' corner signs, the
  feedforward model's coefficients, the leverage beta(s), the virtual bar's
  stiffness and tracks;
* ``x`` [NX]: a law's dynamic state: the PID's four integrals [rad s], its
  filtered pitch and roll rates [rad/s], whether it has started;
* ``io`` [NIO]: a cycle's inputs (attitude [rad], rates [rad/s], ride heights
  [m], speed [m/s], the feedforward's ax, ay [m/s^2], the gate's saturation
  flags of the previous cycle) and outputs (total, feedforward and PID torque
  [N m] per corner: FL, FR, RL, RR);
* ``g`` [NG]: the gate's proposal, limits, last command (written in place: the
  new command) [N m] and saturation flags;
* ``s`` [NS]: the control step's state and settings (``step``: the running
  rung, its crossfade, the laws' clock, the gate's steps per frame, each rung's
  law kind), ``P`` [rungs, NP] and ``X`` [rungs, NX]: the laws' bank, a ``p``
  and an ``x`` row per rung (``bank``), and ``v``: the cycle's input vector
  (palsctl.control.inputs.FIELDS' order, SI; the receive kernel's ``inp``).

Floating-point semantics are numpy's: NaN and infinity propagate, nothing
raises; the arithmetic is the object code's that it replaced, operation for
operation (tests/law_oracle.py keeps that code; the step's golden torques,
tests/test_step_equivalence.py, hold to 1e-9 N m)."""

import math

import numpy as np

from .inputs import FIELDS

# --- p: parameters --------------------------------------------------------------
KP_PITCH = 0           # [N m/rad], then KI [N m/(rad s)], KD [N m s/rad], the D filter [Hz]
KP_ROLL = 4            # the same four for roll
SIGNS = 8              # 4 loops (pitch front, pitch rear, roll front, roll rear) x 4 corners: eqs. (17), (18)
MODEL = 24             # the feedforward model: NO_MODEL, FITTED or STEADY_STATE
FIT_AY = 25            # fitted: c1, c2, c3 of dF = c1 ay + c2 ay^2 + c3 ay^3 per corner (12)
FIT_AX = 37            # fitted: k of dF = k ax per corner (4)
AY_HI = 41             # fitted: the upper end of the fitted ay range [m/s^2]
SS_KX = 42             # steady state, eqs. (3), (4): kx, ky front, ky rear [N per m/s^2]
DOWNFORCE = 45         # eq. (5)'s aero coefficients front, rear [N s^2/m^2]
BETA = 47              # beta0 [N per N m], beta1 [per m], beta2 [per m^2]
TRACK = 50             # front, rear [m]
BAR = 52               # the virtual bar's roll stiffness front, rear [N m/rad]
NP = 54
NO_MODEL = 0.0
FITTED = 1.0
STEADY_STATE = 2.0
# the loops' corner signs (pitch: T1 = T2 = u_pf, T3 = T4 = -u_pr; roll: T1 = -T2 = u_rf, T3 = -T4 = u_rr)
LOOP_SIGNS = ((1.0, 1.0, 0.0, 0.0), (0.0, 0.0, -1.0, -1.0), (1.0, -1.0, 0.0, 0.0), (0.0, 0.0, 1.0, -1.0))

# --- x: state -------------------------------------------------------------------
INTEGRAL = 0           # 4 loops [rad s]
RATE_F = 4             # filtered pitch, roll rate [rad/s]
STARTED = 6            # 0: the next update seeds the rate filters
NX = 7

# --- io: one cycle's inputs and outputs ------------------------------------------
IN_PITCH = 0           # [rad]
IN_ROLL = 1
IN_PITCH_RATE = 2      # [rad/s]
IN_ROLL_RATE = 3
IN_HEIGHT = 4          # FL, FR, RL, RR [m]
IN_SPEED = 8           # [m/s]
IN_AX = 9              # the feedforward's accelerations [m/s^2]
IN_AY = 10
IN_SAT = 11            # the gate's flags of the previous cycle (+1, -1, 0) per corner
OUT_TOTAL = 15         # [N m] per corner
OUT_FF = 19
OUT_PID = 23
NIO = 27

# --- g: the gate ------------------------------------------------------------------
G_PROPOSED = 0         # the law's intent [N m] per corner
G_LIMIT = 4            # saturation [N m] per corner
G_LAST = 8             # the last gated command, overwritten by the new one [N m]
G_SAT = 12             # +1 / -1 / 0: the proposal beyond the upper / lower limit / inside
NG = 16

# --- s: the control step's state and settings (``step``) --------------------------
S_RUNG = 0             # the rung the running law started on (its index in the contract's modes; OFF's at start)
S_MASK = 1             # the lost corners' mask it started with (a change of either crossfades)
S_FADE = 2             # the crossfade's weight of the new law, 0..1
S_FROM = 3             # the command the crossfade left [N m] x4
S_LAW_T = 7            # when the running law last ran [s] (NaN: not since its handover)
S_STEP = 8             # the gate's step per frame on the running rung [N m]
S_OUT = 9              # the law that ran this cycle: its kind (LAW_NONE: none)
S_OUT_VALID = 10       # 1: its inputs were usable, 0: not (its intent zero)
S_OUT_AX = 11          # the accelerations its feedforward used [m/s^2] (NaN: none)
S_OUT_AY = 12
S_PERIOD = 13          # the loop's nominal period [s]
S_RAMP = 14            # a crossfade's duration [s] (safety.ramp_time_s)
S_TIMEOUT = 15         # the actuators' command timeout [s] (safety.command_timeout_s)
S_FADE_STEP = 16       # the gate's step per frame while a crossfade runs [N m]
S_KIND = 17            # per rung (MAX_RUNGS): the kind of its law
S_MAX_STEP = 17 + 8    # per rung: the gate's step per frame [N m]
MAX_RUNGS = 8
NS = 17 + 16
# the laws' kinds (s[S_KIND + rung]): what a rung runs and on which inputs
LAW_NONE = 0.0         # no law (OFF): zero intent
LAW_PID = 1.0          # the attitude PID alone (palsctl.control.modes' ATTITUDE: attitude and rates): the
                       # inputs it does not read are zeroed rather than refused when they are not finite
LAW_FF = 2.0           # the PID and a feedforward model: every input finite, the accelerations given
LAW_BAR = 3.0          # the virtual anti-roll bar: the ride heights alone
# ``step``'s answer: bits
GATED_OK = 1           # the gate ran and passed the proposal (every value finite)
REALLOCATE = 2         # stopped after the law's intent (a corner lost or derated): re-allocate, then finish
RAN = 4                # a law ran: its intent and parts are in io's outputs

# --- v: the input vector (palsctl.control.inputs.FIELDS, SI): what the laws read where ------------
V_PITCH = FIELDS.index("pitch")
V_ROLL = FIELDS.index("roll")
V_PITCH_RATE = FIELDS.index("pitch_rate")
V_ROLL_RATE = FIELDS.index("roll_rate")
V_HEIGHT = FIELDS.index("height_fl")     # FL; FR, RL, RR follow (palsctl.control.controller checks)
V_SPEED = FIELDS.index("vehicle_speed")
N_FIELDS = len(FIELDS)

NAN = float("nan")
TWO_PI = 2.0 * 3.141592653589793       # 2 math.pi (compiled, ``math`` is libc's: exp in C, no pi)
MAX_FLOAT = 1.7976931348623157e308      # the largest finite float64


def finite(v):
    """True when ``v`` is neither NaN nor infinite (a comparison with NaN is false)."""
    return abs(v) <= MAX_FLOAT


def leverage(beta0, beta1, beta2, s):
    """beta(s) = beta0 + beta1 s + beta2 s^2 [N per N m] at compression ``s`` [m]."""
    return beta0 + beta1 * s + beta2 * s * s


def beta(p, s):
    """``leverage`` with ``p``'s coefficients."""
    return leverage(p[BETA], p[BETA + 1], p[BETA + 2], s)


def pid(p, x, io, dt):
    """The attitude PID (palsctl.control.pid), ``dt`` [s] after its last update:
    state ``x`` advanced, the corner torques into io[OUT_PID:OUT_PID + 4]."""
    if x[STARTED] == 0.0:
        x[RATE_F] = io[IN_PITCH_RATE]
        x[RATE_F + 1] = io[IN_ROLL_RATE]
        x[STARTED] = 1.0
    a_pitch = 1.0 - math.exp(-TWO_PI * p[KP_PITCH + 3] * dt)
    a_roll = 1.0 - math.exp(-TWO_PI * p[KP_ROLL + 3] * dt)
    x[RATE_F] += a_pitch * (io[IN_PITCH_RATE] - x[RATE_F])
    x[RATE_F + 1] += a_roll * (io[IN_ROLL_RATE] - x[RATE_F + 1])
    saturated = False
    for i in range(4):
        if io[IN_SAT + i] != 0.0:
            saturated = True
    for i in range(4):
        io[OUT_PID + i] = 0.0
    for loop in range(4):
        axis = loop // 2                    # 0: pitch, 1: roll
        angle = io[IN_PITCH + axis]
        g = KP_PITCH + 4 * axis
        signs = SIGNS + 4 * loop
        # the direction this loop's integral pushes each corner: sign * (-Ki * angle)
        push = -angle
        blocked = False
        if saturated:
            for i in range(4):
                if io[IN_SAT + i] * p[signs + i] * push > 0.0:
                    blocked = True
        if not blocked:
            x[INTEGRAL + loop] += angle * dt
        u = -(p[g] * angle + p[g + 1] * x[INTEGRAL + loop] + p[g + 2] * x[RATE_F + axis])
        for i in range(4):
            io[OUT_PID + i] += p[signs + i] * u


def delta_fz(p, ax, ay, speed, out, k):
    """The tyre-load increments [N] (FL, FR, RL, RR) of ``p``'s model at ``ax``,
    ``ay`` [m/s^2] and ``speed`` [m/s] into out[k:k + 4] (palsctl.control.feedforward)."""
    af = 0.5 * p[DOWNFORCE] * speed * speed          # eq. (5)
    ar = 0.5 * p[DOWNFORCE + 1] * speed * speed
    if p[MODEL] == STEADY_STATE:
        dx = -p[SS_KX] * ax                          # braking loads the front
        df = p[SS_KX + 1] * ay                       # a left turn loads the right
        dr = p[SS_KX + 2] * ay
        out[k] = dx - df + af
        out[k + 1] = dx + df + af
        out[k + 2] = -dx - dr + ar
        out[k + 3] = -dx + dr + ar
        return
    # the fit, made turning left; a right turn is its mirror image; beyond the fitted
    # range the cubic continues along its end tangent
    mirror = ay < 0.0
    a = -ay if mirror else ay
    hi = p[AY_HI]
    a_c = a if a < hi else hi
    a_extra = a - a_c
    for i in range(4):
        c1 = p[FIT_AY + 3 * i]
        c2 = p[FIT_AY + 3 * i + 1]
        c3 = p[FIT_AY + 3 * i + 2]
        f = a_c * (c1 + a_c * (c2 + a_c * c3))
        slope = c1 + 2.0 * c2 * a_c + 3.0 * c3 * a_c * a_c
        j = i ^ 1 if mirror else i               # mirrored: left and right corners swapped
        out[k + j] = f + slope * a_extra
    out[k] = out[k] + p[FIT_AX] * ax + af
    out[k + 1] = out[k + 1] + p[FIT_AX + 1] * ax + af
    out[k + 2] = out[k + 2] + p[FIT_AX + 2] * ax + ar
    out[k + 3] = out[k + 3] + p[FIT_AX + 3] * ax + ar


def feedforward_pid(p, x, io, dt):
    """The PID and, with a model, the feedforward dF_i / beta(s_i) at
    io[IN_AX], io[IN_AY] (nothing when either is not finite: an estimator that
    lost itself adds nothing); io's outputs written, the total their sum."""
    pid(p, x, io, dt)
    ax = io[IN_AX]
    ay = io[IN_AY]
    if p[MODEL] != NO_MODEL and finite(ax) and finite(ay):
        delta_fz(p, ax, ay, io[IN_SPEED], io, OUT_FF)
        for i in range(4):
            io[OUT_FF + i] = io[OUT_FF + i] / beta(p, io[IN_HEIGHT + i])
    else:
        for i in range(4):
            io[OUT_FF + i] = 0.0
    for i in range(4):
        io[OUT_TOTAL + i] = io[OUT_FF + i] + io[OUT_PID + i]


def bar(p, io):
    """The virtual anti-roll bar (palsctl.control.virtual_arb) at the ride heights
    io[IN_HEIGHT:IN_HEIGHT + 4] into io[OUT_TOTAL:OUT_TOTAL + 4]: per axle
    T_L = K (s_L - s_R) / (t^2 beta(s_L)), T_R = -K (s_L - s_R) / (t^2 beta(s_R)).
    Non-finite heights: zero, and False."""
    s = io[IN_HEIGHT] + io[IN_HEIGHT + 1] + io[IN_HEIGHT + 2] + io[IN_HEIGHT + 3]
    if not finite(s):
        for i in range(4):
            io[OUT_TOTAL + i] = 0.0
        return False
    for axle in range(2):
        s_l = io[IN_HEIGHT + 2 * axle]
        s_r = io[IN_HEIGHT + 2 * axle + 1]
        track = p[TRACK + axle]
        force = p[BAR + axle] * (s_l - s_r) / (track * track)     # on the body at the left corner, up +
        io[OUT_TOTAL + 2 * axle] = force / beta(p, s_l)
        io[OUT_TOTAL + 2 * axle + 1] = -force / beta(p, s_r)
    return True


def gate(g, scale, max_step):
    """The gate (palsctl.control.gate) on g's proposal at the supervisor's
    ``scale`` (0..1) and the step ``max_step`` [N m] from g's last command,
    which it overwrites; g's saturation flags written. False when a non-finite
    proposal (or scale) was taken as zero."""
    ok = True
    if not (scale >= 0.0 and scale <= 1.0):     # NaN included
        scale = 0.0
        ok = False
    for i in range(4):
        v = g[G_PROPOSED + i]
        if not finite(v):
            v = 0.0
            ok = False
        lim = g[G_LIMIT + i]
        if v > lim:
            v = lim
            g[G_SAT + i] = 1.0
        elif v < -lim:
            v = -lim
            g[G_SAT + i] = -1.0
        else:
            g[G_SAT + i] = 0.0
        v *= scale
        last = g[G_LAST + i]
        if v > last + max_step:
            v = last + max_step
        elif v < last - max_step:
            v = last - max_step
        if v > lim:
            v = lim
        elif v < -lim:
            v = -lim
        g[G_LAST + i] = v
    return ok


def reset(x):
    """A law's state back to the start: integrals zero, the rate filters seeded on the next update."""
    for i in range(x.shape[0]):
        x[i] = 0.0


def faded(w, new, old):
    """A rung change's linear crossfade at weight ``w`` of the new law:
    w new + (1 - w) old [N m]; ``w`` >= 1: ``new`` itself."""
    if w >= 1.0:
        return new
    return w * new + (1.0 - w) * old


def crossfade(g, w, new, old):
    """g's proposal = ``faded(w, new, old)`` per corner; ``new`` and ``old``
    [N m] x4 as the caller holds them."""
    for i in range(4):
        g[G_PROPOSED + i] = faded(w, new[i], old[i])


def law_intent(s, P, X, io, g, v, t, dt, rung, mask, inputs_finite, ax, ay):
    """The running rung's law for the cycle at ``t`` [s], ``dt`` [s] after the
    last one (the control step, palsctl.runtime.step): on a change of ``rung``
    (an index into the bank ``P``, ``X`` and s's per-rung slots) or of the lost
    corners' ``mask``, the crossfade restarts from the last command (g's); on a
    change of rung the law is handed over (the PID's state reset). The crossfade
    advances by ``dt`` over s[S_RAMP]. The law runs ``dt`` after it last ran
    (the nominal period after a handover), at most five periods, on the input
    vector ``v``: the PID with the gate's saturation flags of the last cycle,
    a feedforward at ``ax``, ``ay`` [m/s^2] (``inputs_finite``: every value of
    ``v`` is finite; else a law that needs them all gives zero and freezes).
    Its intent and parts go into io's outputs (zeros: no law, or inputs it
    cannot use); s[S_OUT:S_OUT_AY + 1] say which law ran and how. True when a
    law ran."""
    if rung != s[S_RUNG] or mask != s[S_MASK]:
        for i in range(4):
            s[S_FROM + i] = g[G_LAST + i]
        s[S_FADE] = 0.0
        if rung != s[S_RUNG]:
            kind = s[S_KIND + rung]
            if kind == LAW_PID or kind == LAW_FF:
                reset(X[rung])
            s[S_LAW_T] = NAN
            s[S_STEP] = s[S_MAX_STEP + rung]
        s[S_RUNG] = rung
        s[S_MASK] = mask
    fade = s[S_FADE]
    if fade < 1.0:
        gap = dt                              # max(dt, 0), then min(1, ...), as Python's max and min take NaN
        if 0.0 > gap:
            gap = 0.0
        fade = fade + gap / s[S_RAMP]
        w = 1.0
        if fade < 1.0:
            w = fade
        s[S_FADE] = w
    kind = s[S_KIND + rung]
    s[S_OUT] = kind
    s[S_OUT_VALID] = 0.0
    s[S_OUT_AX] = NAN
    s[S_OUT_AY] = NAN
    for i in range(12):                       # OUT_TOTAL, OUT_FF, OUT_PID
        io[OUT_TOTAL + i] = 0.0
    if kind == LAW_NONE:
        return False
    law_dt = s[S_PERIOD]
    law_t = s[S_LAW_T]
    if law_t == law_t:                        # not NaN: it ran since its handover
        law_dt = t - law_t
        if 0.0 > law_dt:
            law_dt = 0.0
        cap = 5.0 * s[S_PERIOD]
        if cap < law_dt:
            law_dt = cap
    s[S_LAW_T] = t
    if kind == LAW_BAR:
        for i in range(4):
            io[IN_HEIGHT + i] = v[V_HEIGHT + i]
        if bar(P[rung], io):
            s[S_OUT_VALID] = 1.0
        return True
    usable = inputs_finite
    if not usable and kind == LAW_PID:        # the sum of what it reads, in the vector's order
        total = 0.0
        for i in range(N_FIELDS):
            if i == V_PITCH or i == V_ROLL or i == V_PITCH_RATE or i == V_ROLL_RATE:
                total += v[i]
        usable = finite(total)
    if not usable:
        return True
    io[IN_PITCH] = v[V_PITCH]
    io[IN_ROLL] = v[V_ROLL]
    io[IN_PITCH_RATE] = v[V_PITCH_RATE]
    io[IN_ROLL_RATE] = v[V_ROLL_RATE]
    for i in range(4):
        io[IN_HEIGHT + i] = v[V_HEIGHT + i] if inputs_finite else 0.0
        io[IN_SAT + i] = g[G_SAT + i]
    io[IN_SPEED] = v[V_SPEED] if inputs_finite else 0.0
    if kind == LAW_FF:
        io[IN_AX] = ax
        io[IN_AY] = ay
    else:
        io[IN_AX] = 0.0
        io[IN_AY] = 0.0
    feedforward_pid(P[rung], X[rung], io, law_dt)
    s[S_OUT_VALID] = 1.0
    s[S_OUT_AX] = io[IN_AX]
    s[S_OUT_AY] = io[IN_AY]
    return True


def propose(s, g, io):
    """g's proposal: the crossfade at s[S_FADE] from s's left command to the law's intent in io."""
    w = s[S_FADE]
    for i in range(4):
        g[G_PROPOSED + i] = faded(w, io[OUT_TOTAL + i], s[S_FROM + i])


def finish(s, g, dt, scale):
    """The gate on the proposal g holds at the supervisor's ``scale``, ``dt``
    [s] after the last command: from zero after a gap beyond the actuators'
    command timeout (they sit at their fail-safe zero), by at most the running
    rung's step per frame (the crossfade's while one runs). ``gate``'s answer."""
    if dt > s[S_TIMEOUT]:
        for i in range(4):
            g[G_LAST + i] = 0.0
    step = s[S_FADE_STEP]
    if s[S_FADE] >= 1.0:
        step = s[S_STEP]
    return gate(g, scale, step)


def step(s, P, X, io, g, v, t, dt, running, rung, mask, inputs_finite, ax, ay, reallocate, scale):
    """The control step after the supervisor, one cycle: while ``running``
    (ACTIVE or DEGRADED) ``law_intent`` and the crossfade proposed; else the
    proposal held (the falling ``scale`` ramps it out); then ``finish``. With
    ``reallocate`` (a corner lost or derated) it stops after the law's intent:
    the caller re-allocates it, proposes (``faded`` into g) and calls
    ``finish``. Returns the bits GATED_OK, REALLOCATE, RAN."""
    code = 0
    if running:
        if law_intent(s, P, X, io, g, v, t, dt, rung, mask, inputs_finite, ax, ay):
            code = RAN
            if reallocate:
                return code | REALLOCATE
        propose(s, g, io)
    if finish(s, g, dt, scale):
        code = code | GATED_OK
    return code


# the kernels that the others call, callees first (palsctl.compiled's helpers for numba)
NUMBA_HELPERS = (finite, leverage, beta, pid, delta_fz, feedforward_pid, bar, gate, faded, reset, law_intent, propose,
                 finish)


# --- the Python side's bindings (compiled with the module; not for numba) ----------------
class BoundLaw:
    """A law's arrays ``p``, ``x``, ``io`` bound to the kernels once (a bound
    array costs a compiled kernel nothing, a passed one a buffer acquisition),
    and the positions in the inputs tuple (``palsctl.control.inputs.FIELDS``)
    of what the laws read: ``fields`` = (pitch, roll, pitch_rate, roll_rate,
    height_fl -- the four heights follow it --, vehicle_speed, count)."""

    def __init__(self, p, x, io, fields):
        self.p, self.x, self.io = p, x, io
        self.f_pitch, self.f_roll, self.f_pitch_rate, self.f_roll_rate, self.f_height, self.f_speed, \
            self.n_fields = fields

    def controller(self, m, ax, ay, dt, saturated):
        """``feedforward_pid`` on the inputs tuple ``m`` at ``ax``, ``ay``
        [m/s^2], ``dt`` [s], with the gate's flags ``saturated`` (4 numbers).
        False, and nothing run, when any field of ``m`` is not finite (their
        sum, as the object code took it)."""
        io = self.io
        t = tuple(m)                # a plain tuple (indexed in C; a NamedTuple's items cost 10x as much)
        s = 0.0
        for i in range(self.n_fields):
            v = t[i]                # (a C double: the sum in C)
            s += v
        if not finite(s):
            return False
        io[IN_PITCH] = t[self.f_pitch]
        io[IN_ROLL] = t[self.f_roll]
        io[IN_PITCH_RATE] = t[self.f_pitch_rate]
        io[IN_ROLL_RATE] = t[self.f_roll_rate]
        for i in range(4):
            io[IN_HEIGHT + i] = t[self.f_height + i]
            io[IN_SAT + i] = saturated[i]
        io[IN_SPEED] = t[self.f_speed]
        io[IN_AX] = ax
        io[IN_AY] = ay
        feedforward_pid(self.p, self.x, io, dt)
        return True

    def bar(self, m):
        """``bar`` at ``m``'s ride heights."""
        io = self.io
        t = tuple(m)
        for i in range(4):
            io[IN_HEIGHT + i] = t[self.f_height + i]
        return bar(self.p, io)

    def parts(self):
        """(total, feedforward, PID) [N m] x4 each, of the last update."""
        io = self.io
        return ((io[OUT_TOTAL], io[OUT_TOTAL + 1], io[OUT_TOTAL + 2], io[OUT_TOTAL + 3]),
                (io[OUT_FF], io[OUT_FF + 1], io[OUT_FF + 2], io[OUT_FF + 3]),
                (io[OUT_PID], io[OUT_PID + 1], io[OUT_PID + 2], io[OUT_PID + 3]))

    def total(self):
        """The total [N m] x4 of the last update."""
        io = self.io
        return (io[OUT_TOTAL], io[OUT_TOTAL + 1], io[OUT_TOTAL + 2], io[OUT_TOTAL + 3])


class BoundGate:
    """The gate's array ``g`` bound to the kernels once (see ``BoundLaw``):
    ``propose`` writes the proposal, ``run`` gates the proposal it holds (a
    state without a law holds the last one)."""

    def __init__(self, g):
        self.g = g

    def propose(self, w, new, old):
        """The proposal: the ``crossfade`` of ``new`` and ``old`` [N m] x4 at weight ``w`` (>= 1: ``new``)."""
        crossfade(self.g, w, new, old)

    def run(self, scale, max_step):
        """``gate`` on the proposal held: (command [N m] x4, ok, saturation flags x4)."""
        g = self.g
        ok = gate(g, scale, max_step)
        return ((g[G_LAST], g[G_LAST + 1], g[G_LAST + 2], g[G_LAST + 3]), ok,
                (int(g[G_SAT]), int(g[G_SAT + 1]), int(g[G_SAT + 2]), int(g[G_SAT + 3])))

    def clear(self):
        """The last command set to zero (the actuators timed out to it)."""
        for i in range(4):
            self.g[G_LAST + i] = 0.0


class BoundStep:
    """The control step's arrays bound to ``step`` once (see ``BoundLaw``): its
    state and settings ``s``, the laws' bank ``P``, ``X`` (a row per rung), a
    cycle's ``io``, the gate's ``g`` and the input vector ``v``
    (palsctl.control.inputs.FIELDS, SI)."""

    def __init__(self, s, P, X, io, g, v):
        self.s, self.P, self.X, self.io, self.g, self.v = s, P, X, io, g, v

    def cycle(self, m, t, dt, running, rung, mask, inputs_finite, ax, ay, reallocate, scale):
        """``step`` on the inputs tuple ``m`` (FIELDS' order, copied into the
        input vector; None: the vector holds the cycle's inputs already)."""
        v = self.v
        if m is not None:
            values = tuple(m)           # a plain tuple (indexed in C)
            for i in range(N_FIELDS):
                v[i] = values[i]
        return step(self.s, self.P, self.X, self.io, self.g, v, t, dt, running, rung, mask, inputs_finite, ax, ay,
                    reallocate, scale)

    def propose(self, new):
        """g's proposal: the crossfade from s's left command to ``new`` [N m] x4 (a re-allocated intent)."""
        s, g = self.s, self.g
        w = s[S_FADE]
        for i in range(4):
            g[G_PROPOSED + i] = faded(w, new[i], s[S_FROM + i])

    def finish(self, dt, scale):
        """``finish``: the gate, after ``propose``."""
        return finish(self.s, self.g, dt, scale)

    def torque(self):
        """The last gated command [N m] x4."""
        g = self.g
        return (g[G_LAST], g[G_LAST + 1], g[G_LAST + 2], g[G_LAST + 3])

    def intent(self):
        """The running law's intent [N m] x4 of the last cycle (zeros: none ran, or its inputs were unusable)."""
        io = self.io
        return (io[OUT_TOTAL], io[OUT_TOTAL + 1], io[OUT_TOTAL + 2], io[OUT_TOTAL + 3])

    def output(self):
        """The last cycle's law as (total, ff, pid, ax, ay, valid, arb) (``controller.ControllerOutput``'s
        fields): the virtual bar's intent is its total and its arb part."""
        io, s = self.io, self.s
        total = (io[OUT_TOTAL], io[OUT_TOTAL + 1], io[OUT_TOTAL + 2], io[OUT_TOTAL + 3])
        zero = (0.0, 0.0, 0.0, 0.0)
        arb = total if s[S_OUT] == LAW_BAR else zero
        return (total, (io[OUT_FF], io[OUT_FF + 1], io[OUT_FF + 2], io[OUT_FF + 3]),
                (io[OUT_PID], io[OUT_PID + 1], io[OUT_PID + 2], io[OUT_PID + 3]), s[S_OUT_AX], s[S_OUT_AY],
                s[S_OUT_VALID] == 1.0, arb)


# --- allocation and the parameters' packing (start-up, Python objects) -----------------------
def state():
    """A law's state array, as after ``reset``."""
    return np.zeros(NX)


def integrals(x):
    """The PID's four integrals [rad s] (pitch front, pitch rear, roll front, roll rear)."""
    return [x[INTEGRAL], x[INTEGRAL + 1], x[INTEGRAL + 2], x[INTEGRAL + 3]]


def law_kinds():
    """{name: kind} of the laws' kinds for ``step_state`` (compiled, the LAW_* are C constants)."""
    return {"none": LAW_NONE, "pid": LAW_PID, "ff": LAW_FF, "bar": LAW_BAR}


def gate_offsets():
    """(G_PROPOSED, G_LIMIT, G_LAST, G_SAT): where the gate's array keeps what, as Python sees it (compiled: C constants)."""
    return G_PROPOSED, G_LIMIT, G_LAST, G_SAT


def step_bits():
    """``step``'s answer bits (GATED_OK, REALLOCATE, RAN) as Python sees them (compiled: C constants)."""
    return GATED_OK, REALLOCATE, RAN


def bank(n):
    """The parameter and state arrays of ``n`` laws, a row each (``params``, ``state``)."""
    P = np.zeros((n, NP))
    for r in range(n):
        P[r] = params()
    return P, np.zeros((n, NX))


def step_state(period, ramp, timeout, fade_step, kinds, max_steps, start):
    """The control step's ``s``: the nominal ``period``, the crossfade's
    ``ramp``, the actuators' command ``timeout`` [s], the gate's step per frame
    while a crossfade runs (``fade_step``) and per rung (``max_steps``) [N m],
    each rung's law kind (``kinds``: LAW_*); rung ``start`` running (OFF's),
    no crossfade, no law run yet."""
    if len(kinds) > MAX_RUNGS or len(kinds) != len(max_steps):
        raise ValueError(f"step_state: {len(kinds)} rungs, {len(max_steps)} steps (at most {MAX_RUNGS})")
    s = np.zeros(NS)
    s[S_PERIOD], s[S_RAMP], s[S_TIMEOUT], s[S_FADE_STEP] = period, ramp, timeout, fade_step
    for r, (kind, max_step) in enumerate(zip(kinds, max_steps)):
        s[S_KIND + r], s[S_MAX_STEP + r] = kind, max_step
    s[S_FADE] = 1.0
    s[S_LAW_T] = NAN
    s[S_RUNG] = start
    s[S_STEP] = max_steps[start]
    return s


def inputs_outputs():
    """A cycle's io array."""
    return np.zeros(NIO)


def gate_array(limits, last=(0.0, 0.0, 0.0, 0.0)):
    """The gate's array with per-corner ``limits`` and the ``last`` command [N m], nothing proposed."""
    g = np.zeros(NG)
    for i in range(4):
        g[G_LIMIT + i] = limits[i]
        g[G_LAST + i] = last[i]
    return g


def params():
    """A parameter array with the PID loops' corner signs, everything else zero."""
    p = np.zeros(NP)
    for loop in range(4):
        for i in range(4):
            p[SIGNS + 4 * loop + i] = LOOP_SIGNS[loop][i]
    return p


def pack_gains(p, pitch, roll):
    """The PID's gains per axis (``gains.PID``: kp, ki, kd, d_filter_hz) into ``p``."""
    for k, g in ((KP_PITCH, pitch), (KP_ROLL, roll)):
        p[k], p[k + 1], p[k + 2], p[k + 3] = g.kp, g.ki, g.kd, g.d_filter_hz


def pack_facts(p, facts):
    """The vehicle's leverage, tracks and aero (``feedforward.VehicleFacts``) into ``p``."""
    p[BETA], p[BETA + 1], p[BETA + 2] = facts.beta0, facts.beta1, facts.beta2
    p[TRACK], p[TRACK + 1] = facts.track_front, facts.track_rear
    p[DOWNFORCE], p[DOWNFORCE + 1] = facts.downforce_front, facts.downforce_rear


def pack_fitted(p, corners, ay_hi):
    """The fitted model (``feedforward.CornerFit`` x4, the fit's upper ay) into ``p``."""
    p[MODEL] = FITTED
    for i, c in enumerate(corners):
        p[FIT_AY + 3 * i], p[FIT_AY + 3 * i + 1], p[FIT_AY + 3 * i + 2] = c.ay
        p[FIT_AX + i] = c.ax
    p[AY_HI] = ay_hi


def pack_steady_state(p, kx, ky_front, ky_rear):
    """The steady-state model's coefficients (eqs. (3), (4)) into ``p``."""
    p[MODEL] = STEADY_STATE
    p[SS_KX], p[SS_KX + 1], p[SS_KX + 2] = kx, ky_front, ky_rear


def pack_bar(p, front, rear):
    """The virtual bar's roll stiffness [N m/rad] into ``p``."""
    p[BAR], p[BAR + 1] = front, rear
