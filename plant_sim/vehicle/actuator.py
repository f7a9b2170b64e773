"""The PALS actuators: rocker-pushrod leverage, thermal torque limit and the PMSM
drive (or the companion paper's first-order torque tracking), with the
inverter's fail-safes and its over-current trip.

PALS force at the wheel is ``beta(s) * T_LSS`` (compression ``s``), pushing the
body up and the wheel down for positive torque; the rocker turns at
``-beta(s) * ds/dt``. Compiled with numba; SI units; currents are phase
amplitudes in the amplitude-invariant d-q frame (torque 1.5 p (psi i_q +
(L_d - L_q) i_d i_q), power 1.5 v . i).

The PMSM drive, per corner:

* **Electrical dynamics, exact zero-order hold.** Over one PWM period ``h`` the
  inverter holds its voltage and the rotor speed is held (it changes over the
  1 ms plant step, not within 100 us), so the d-q equations
  ``L_d di_d/dt = v_d - R i_d + w_e L_q i_q``,
  ``L_q di_q/dt = v_q - R i_q - w_e (L_d i_d + psi)`` are linear with constant
  coefficients and are solved exactly: ``i(h) = e^{A h} i(0) + A^-1 (e^{A h} - I) g``
  (closed-form 2x2 exponential, ``_zoh``). Why not implicit Euler: it is stable
  too but damps the speed-dependent cross-coupling (the current vector's
  rotation at w_e, w_e h up to 1.6 rad at 60 rad/s of rocker) and mis-states
  the short-circuit current; the exact solution is stable at every speed (its
  eigenvalues are e^{(-R/L +- j w_e) h}, inside the unit circle) and has no
  step-size error for the held voltage. Forward Euler, the model before,
  diverged above ~20 rad/s of rocker (3.5e8 N m at 25 rad/s).
* **Current control** (``INV_RUN``, ``INV_STUCK``): PI per axis with decoupling
  and back-EMF feed-forward, the output voltage limited to the inscribed circle
  of the DC link's hexagon (V_dc / sqrt(3), the linear modulation limit),
  conditional integration while saturated.
* **References, field weakening and current limit** (``current_references``):
  i_q from the torque reference; i_d = 0 while the steady-state voltage fits
  ``voltage_utilisation`` x the modulation limit, else the smallest negative i_d
  that brings it back (field weakening); |i| <= ``current_limit``; where no
  i_d inside the current limit fits the voltage, i_q is reduced (bisection on
  the steady-state equations) to what the machine can still hold. Above the
  speed at which even zero torque needs more than the current limit of
  field-weakening current, the drive cannot hold its current: the machine
  brakes as a generator until the over-current trip.
* **Over-current trip**: |i| > ``overcurrent_trip`` in a controlled mode puts the
  inverter into its configured fail-safe (``A_TRIPPED``, counted in
  ``A_TRIPS``: the bench node reports OVERCURRENT from the count, as a trip and
  its restart can both fall inside one plant step); it restarts once the
  current is back inside the current limit at a speed where the references
  are feasible again.
* **Active short circuit** (``INV_SHORT``): v = 0; the steady state is
  ``short_circuit_torque``.
* **Open circuit** (``INV_OPEN``, all switches off): the diode bridge conducts
  only while the line-to-line back-EMF exceeds the link, sqrt(3) |w_e| psi > V_dc;
  conducting, it clamps the fundamental phase voltage to V_c = V_dc / sqrt(3)
  against the current (``v = -V_c i / |i|``: power into the link), i.e. a
  series resistance V_c / |i|, with |i| at the end of each PWM period (implicit:
  a held clamp direction chatters near the threshold). Steady state:
  ``open_circuit_torque``; at high speed it brakes more than the short circuit
  (a series resistance nearer w_e L), never more than the short circuit's peak.
  The six-step harmonics (fundamental up to 2 V_dc / pi) are not modelled; the
  clamp at V_dc / sqrt(3) puts the conduction threshold where the line-to-line
  criterion does.

Energy per corner and step: ``O_PELEC`` (1.5 v . integral of i, exact for the held
voltage), ``O_PLOSS`` (1.5 R |i|^2, Simpson over the PWM period), the LSS
torque's mean (its i_q part exact) whose power at the rocker is ``O_PMECH``;
``O_PELEC = O_PLOSS + O_PMECH + d/dt(0.75 (L_d i_d^2 + L_q i_q^2))``.
"""

from __future__ import annotations

import math

from numba import njit

from .layout import (
    ACT_NONE, ACT_PMSM, A_FAIL_SAFE, A_ID, A_IQ, A_MODE, A_STUCK, A_TEMP, A_TFO, A_TRIPPED, A_TRIPS,
    A_XD, A_XQ, C_RTH, C_TCONT, C_TPEAK, INV_OPEN, INV_SHORT, INV_STUCK, O_MODE, O_PELEC, O_PLOSS,
    O_PMECH, O_TLIM, P_ACT_MODEL, P_BETA0, P_BETA1, P_BETA2, P_DT_PWM, P_FLUX, P_GEAR, P_IMAX,
    P_ITRIP, P_KI_I_D, P_KI_I_Q, P_KP_I, P_LD, P_LQ, P_POLES, P_RPH, P_TAMB, P_TAU_TH, P_TDERATE,
    P_TMAX, P_TRACK_BW, P_VDC, P_VUTIL,
)


@njit(cache=True, error_model="numpy")
def beta(p, s):
    """PALS leverage [N per N m] at compression ``s`` [m]: beta0 + beta1 s + beta2 s^2."""
    return p[P_BETA0] + p[P_BETA1] * s + p[P_BETA2] * s * s


@njit(cache=True, error_model="numpy")
def torque_limit(p, corner, temperature):
    """LSS torque limit [N m] at winding ``temperature``: peak below the derating
    start, falling linearly to continuous at the maximum winding temperature (where
    continuous current is exactly sustainable, so the limit is a stable I^2t)."""
    t_cont = p[C_TCONT + corner]
    t_peak = p[C_TPEAK + corner]
    span = p[P_TMAX] - p[P_TDERATE]
    w = (p[P_TMAX] - temperature) / span
    if w > 1.0:
        w = 1.0
    elif w < 0.0:
        w = 0.0
    return t_cont + (t_peak - t_cont) * w


@njit(cache=True, error_model="numpy")
def short_circuit_torque(p, rocker_rate):
    """Steady-state LSS torque [N m] of an actuator whose three phases are shorted
    (active short circuit) while the rocker turns at ``rocker_rate`` [rad/s].

    With v_d = v_q = 0 the d-q voltage equations at constant speed give
    ``0 = -R i_d + w_e L_q i_q`` and ``0 = -R i_q - w_e (L_d i_d + psi)``, so
    ``i_q = -w_e psi R / (R^2 + w_e^2 L_d L_q)``,
    ``i_d = -w_e^2 L_q psi / (R^2 + w_e^2 L_d L_q)``, with the electrical speed
    ``w_e = p * gear * rocker_rate``; the torque ``1.5 p (psi i_q + (L_d - L_q) i_d i_q)``
    times the gear ratio opposes the motion. For L_d = L_q = L it is
    ``-gear 1.5 p psi^2 R w_e / (R^2 + w_e^2 L^2)``: a viscous damper of
    ``1.5 p^2 psi^2 gear^2 / R`` [N m s/rad] at low speed, peaking at the
    characteristic speed ``w_e = R / L`` with ``gear 1.5 p psi^2 / (2 L)``, then
    falling as 1 / w_e while the current tends to ``psi / L`` on the d axis.
    """
    gear = p[P_GEAR]
    poles = p[P_POLES]
    psi = p[P_FLUX]
    r_ph = p[P_RPH]
    ld = p[P_LD]
    lq = p[P_LQ]
    w_e = poles * gear * rocker_rate
    den = r_ph * r_ph + w_e * w_e * ld * lq
    i_q = -w_e * psi * r_ph / den
    i_d = -w_e * w_e * lq * psi / den
    return gear * 1.5 * poles * (psi * i_q + (ld - lq) * i_d * i_q)


@njit(cache=True, error_model="numpy")
def _bridge_current(r_ph, lph, vc, psi, w_e):
    """Steady current amplitude [A] through the diode bridge (clamp ``vc`` [V]) at
    the electrical speed ``w_e``: the root of (R |i| + V_c)^2 + w_e^2 L^2 |i|^2 =
    w_e^2 psi^2, zero while |w_e| psi <= V_c (the bridge blocks)."""
    if abs(w_e) * psi <= vc:
        return 0.0
    a = r_ph * r_ph + w_e * w_e * lph * lph
    return (-r_ph * vc + math.sqrt(r_ph * r_ph * vc * vc - a * (vc * vc - w_e * w_e * psi * psi))) / a


@njit(cache=True, error_model="numpy")
def open_circuit_torque(p, rocker_rate):
    """Steady-state LSS torque [N m] of an actuator with all switches off while
    the rocker turns at ``rocker_rate`` [rad/s] (L_d = L_q = L): zero until the
    line-to-line back-EMF reaches the link (|w_e| psi = V_dc / sqrt(3) = V_c), then
    the bridge's clamp V_c i / |i| acts as a resistance V_c / |i| in series with
    the winding, ``|i|`` solving ``(R |i| + V_c)^2 + w_e^2 L^2 |i|^2 = w_e^2 psi^2``;
    the torque ``-gear 1.5 p psi^2 w_e R_t / (R_t^2 + w_e^2 L^2)``, R_t = R + V_c / |i|,
    opposes the motion and is bounded by the short circuit's."""
    gear = p[P_GEAR]
    poles = p[P_POLES]
    psi = p[P_FLUX]
    r_ph = p[P_RPH]
    lph = p[P_LD]
    vc = p[P_VDC] / math.sqrt(3.0)
    w_e = poles * gear * rocker_rate
    m = _bridge_current(r_ph, lph, vc, psi, w_e)
    if m == 0.0:
        return 0.0
    rt = r_ph + vc / m
    return -gear * 1.5 * poles * psi * psi * w_e * rt / (rt * rt + w_e * w_e * lph * lph)


@njit(cache=True, error_model="numpy")
def _expm(a11, a12, a21, a22, t):
    """e^{A t} of a 2x2 matrix A, closed form (A = s I + N with N trace-free,
    N^2 = q^2 I): e^{s t} (cos|cosh(q t) I + sin|sinh(q t)/q N)."""
    s = 0.5 * (a11 + a22) * t
    n11 = 0.5 * (a11 - a22) * t
    n12 = a12 * t
    n21 = a21 * t
    q2 = n11 * n11 + n12 * n21
    if q2 < -1e-24:
        th = math.sqrt(-q2)
        c = math.cos(th)
        k = math.sin(th) / th
    elif q2 > 1e-24:
        th = math.sqrt(q2)
        c = math.cosh(th)
        k = math.sinh(th) / th
    else:
        c = 1.0
        k = 1.0
    es = math.exp(s)
    return es * (c + k * n11), es * k * n12, es * k * n21, es * (c - k * n11)


@njit(cache=True, error_model="numpy")
def _zoh_coefficients(r_ph, ld, lq, w_e, h):
    """What the exact zero-order hold over half a PWM period ``h`` / 2 needs at the
    held electrical speed ``w_e`` [rad/s]: e^{A h/2} (4 entries), A^-1 (e^{A h/2} - I)
    (4) and A^-1 (4), A the d-q current dynamics with resistance ``r_ph``."""
    a11 = -r_ph / ld
    a12 = w_e * lq / ld
    a21 = -w_e * ld / lq
    a22 = -r_ph / lq
    det = a11 * a22 - a12 * a21               # R^2 / (L_d L_q) + w_e^2 > 0
    b11 = a22 / det
    b12 = -a12 / det
    b21 = -a21 / det
    b22 = a11 / det
    e11, e12, e21, e22 = _expm(a11, a12, a21, a22, 0.5 * h)
    f11 = b11 * (e11 - 1.0) + b12 * e21
    f12 = b11 * e12 + b12 * (e22 - 1.0)
    f21 = b21 * (e11 - 1.0) + b22 * e21
    f22 = b21 * e12 + b22 * (e22 - 1.0)
    return e11, e12, e21, e22, f11, f12, f21, f22, b11, b12, b21, b22


@njit(cache=True, error_model="numpy")
def _zoh(c, ld, lq, psi, w_e, i_d, i_q, vd, vq, h):
    """The d-q currents over ``h`` [s] with the voltage (vd, vq) [V] and the
    electrical speed ``w_e`` [rad/s] held, solved exactly (``c`` from
    ``_zoh_coefficients``): i(t) = e^{A t} i(0) + A^-1 (e^{A t} - I) g, in two
    halves. Returns the currents at h/2 and at h and the integrals of i_d and
    i_q over the step [A s] (A^-1 (i(h) - i(0) - g h))."""
    e11, e12, e21, e22, f11, f12, f21, f22, b11, b12, b21, b22 = c
    g1 = vd / ld
    g2 = (vq - w_e * psi) / lq
    y1 = f11 * g1 + f12 * g2
    y2 = f21 * g1 + f22 * g2
    dm = e11 * i_d + e12 * i_q + y1
    qm = e21 * i_d + e22 * i_q + y2
    d1 = e11 * dm + e12 * qm + y1
    q1 = e21 * dm + e22 * qm + y2
    z1 = d1 - i_d - g1 * h
    z2 = q1 - i_q - g2 * h
    return dm, qm, d1, q1, b11 * z1 + b12 * z2, b21 * z1 + b22 * z2


@njit(cache=True, error_model="numpy")
def _field_weakening_id(p, w_e, i_q, vlim, imax):
    """The d current for ``i_q`` at steady state and speed ``w_e``: 0 if the
    voltage fits ``vlim``, else the smallest negative i_d that makes it fit
    within the current limit. Returns (i_d, feasible); infeasible, i_d is the one
    that needs the least voltage inside the current limit."""
    r_ph = p[P_RPH]
    ld = p[P_LD]
    lq = p[P_LQ]
    psi = p[P_FLUX]
    room = imax * imax - i_q * i_q
    id_min = -math.sqrt(room) if room > 0.0 else 0.0
    # |v|^2 = (R i_d - w L_q i_q)^2 + (R i_q + w (L_d i_d + psi))^2 = a i_d^2 + b i_d + c + vlim^2
    a = r_ph * r_ph + w_e * w_e * ld * ld
    b = 2.0 * (-r_ph * w_e * lq * i_q + w_e * ld * (r_ph * i_q + w_e * psi))
    c = (w_e * lq * i_q) ** 2 + (r_ph * i_q + w_e * psi) ** 2 - vlim * vlim
    if c <= 0.0:
        return 0.0, True
    vertex = -b / (2.0 * a)
    disc = b * b - 4.0 * a * c
    if disc >= 0.0:
        root = (-b + math.sqrt(disc)) / (2.0 * a)    # the one nearer zero from below
        if id_min <= root <= 0.0:
            return root, True
    return min(max(vertex, id_min), 0.0), False


@njit(cache=True, error_model="numpy")
def current_references(p, w_e, iq_req):
    """Current references (i_d, i_q) [A] for the wanted ``iq_req`` [A] at the
    electrical speed ``w_e`` [rad/s]: field weakening, the current limit and the
    voltage limit at steady state (``voltage_utilisation`` x V_dc / sqrt(3)). If
    even zero torque is out of reach, returns the least-voltage currents at
    i_q = 0 (the drive then loses its current and trips)."""
    imax = p[P_IMAX]
    vlim = p[P_VUTIL] * p[P_VDC] / math.sqrt(3.0)
    iq = min(max(iq_req, -imax), imax)
    i_d, ok = _field_weakening_id(p, w_e, iq, vlim, imax)
    if ok:
        return i_d, iq
    id0, ok0 = _field_weakening_id(p, w_e, 0.0, vlim, imax)
    if not ok0:
        return id0, 0.0
    lo = 0.0          # feasible
    hi = iq           # infeasible
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if _field_weakening_id(p, w_e, mid, vlim, imax)[1]:
            lo = mid
        else:
            hi = mid
    return _field_weakening_id(p, w_e, lo, vlim, imax)[0], lo


@njit(cache=True, error_model="numpy")
def torque_envelope(p, corner, rocker_rate, sign):
    """Steady-state LSS torque [N m] the controlled drive delivers at
    ``rocker_rate`` [rad/s] for a command of the cold peak rating in the
    direction ``sign`` (+1 / -1): the rating, less what field weakening, the
    current limit and the voltage limit take (``current_references``)."""
    gear = p[P_GEAR]
    kt = 1.5 * p[P_POLES] * p[P_FLUX]
    w_e = p[P_POLES] * gear * rocker_rate
    i_d, i_q = current_references(p, w_e, sign * p[C_TPEAK + corner] / (gear * kt))
    return gear * 1.5 * p[P_POLES] * (p[P_FLUX] * i_q + (p[P_LD] - p[P_LQ]) * i_d * i_q)


@njit(cache=True, error_model="numpy")
def _restartable(p, act, i, w_e):
    """A tripped inverter may restart: its current is back inside the limit and
    zero torque is within reach at this speed."""
    imax = p[P_IMAX]
    if act[i, A_ID] ** 2 + act[i, A_IQ] ** 2 > imax * imax:
        return False
    vlim = p[P_VUTIL] * p[P_VDC] / math.sqrt(3.0)
    return _field_weakening_id(p, w_e, 0.0, vlim, imax)[1]


@njit(cache=True, error_model="numpy")
def _pmsm_step(p, act, i, ref, omega_e, dt):
    """Advance corner ``i``'s PMSM drive over ``dt`` [s] in PWM periods; returns
    the mean electromagnetic torque at the motor [N m], electrical power [W] and
    copper loss [W] over ``dt``."""
    h = p[P_DT_PWM]
    n = int(dt / h + 0.5)
    if n < 1:
        n = 1
    h = dt / n
    r_ph = p[P_RPH]
    ld = p[P_LD]
    lq = p[P_LQ]
    psi = p[P_FLUX]
    poles = p[P_POLES]
    vdc = p[P_VDC]
    vmax = vdc / math.sqrt(3.0)
    itrip2 = p[P_ITRIP] ** 2
    kt = 1.5 * poles * psi
    id_ref, iq_ref = current_references(p, omega_e, ref / (p[P_GEAR] * kt))
    rth = p[C_RTH + i]
    coef = _zoh_coefficients(r_ph, ld, lq, omega_e, h)
    acc_t = 0.0
    acc_pe = 0.0
    acc_loss = 0.0
    for _ in range(n):
        if act[i, A_TRIPPED] != 0.0 and _restartable(p, act, i, omega_e):
            act[i, A_TRIPPED] = 0.0
        mode = int(act[i, A_FAIL_SAFE]) if act[i, A_TRIPPED] != 0.0 else int(act[i, A_MODE])
        i_d = act[i, A_ID]
        i_q = act[i, A_IQ]
        vd = 0.0
        vq = 0.0
        controlled = mode != INV_SHORT and mode != INV_OPEN
        if controlled:
            ed = id_ref - i_d
            eq = iq_ref - i_q
            vd = act[i, A_XD] + p[P_KP_I] * ed - omega_e * lq * i_q
            vq = act[i, A_XQ] + p[P_KP_I] * eq + omega_e * (ld * i_d + psi)
            vabs = math.sqrt(vd * vd + vq * vq)
            if vabs > vmax:
                k = vmax / vabs
                vd *= k
                vq *= k
            else:  # conditional integration (anti-windup)
                act[i, A_XD] += p[P_KI_I_D] * ed * h
                act[i, A_XQ] += p[P_KI_I_Q] * eq * h
        else:
            act[i, A_XD] = 0.0
            act[i, A_XQ] = 0.0
        r_step = r_ph
        if mode == INV_OPEN:
            # the bridge as the resistance V_c / |i| in series with the winding
            # (its voltage follows the current's direction within the step), |i|
            # taken at the step's end: implicit, so stable however small |i| is
            m = math.sqrt(i_d * i_d + i_q * i_q)
            if m < 1e-6:
                m = _bridge_current(r_ph, ld, vmax, psi, omega_e)
            for _ in range(8):
                if m < 1e-6:
                    break
                c_open = _zoh_coefficients(r_ph + vmax / m, ld, lq, omega_e, h)
                dm, qm, d1, q1, zd, zq = _zoh(c_open, ld, lq, psi, omega_e, i_d, i_q, 0.0, 0.0, h)
                m = math.sqrt(m * math.sqrt(d1 * d1 + q1 * q1))
            if m < 1e-6:                        # the bridge blocks: no current
                act[i, A_ID] = 0.0
                act[i, A_IQ] = 0.0
                act[i, A_TEMP] += h * (-(act[i, A_TEMP] - p[P_TAMB])) / p[P_TAU_TH]
                continue
            r_step = r_ph + vmax / m
            dm, qm, d1, q1, zd, zq = _zoh(_zoh_coefficients(r_step, ld, lq, omega_e, h), ld, lq, psi, omega_e,
                                          i_d, i_q, 0.0, 0.0, h)
        else:
            dm, qm, d1, q1, zd, zq = _zoh(coef, ld, lq, psi, omega_e, i_d, i_q, vd, vq, h)
        act[i, A_ID] = d1
        act[i, A_IQ] = q1
        sq0 = i_d * i_d + i_q * i_q
        sqm = dm * dm + qm * qm
        sq1 = d1 * d1 + q1 * q1
        p_cu = 1.5 * r_ph * (sq0 + 4.0 * sqm + sq1) / 6.0
        dq_mean = (i_d * i_q + 4.0 * dm * qm + d1 * q1) / 6.0
        acc_t += 1.5 * poles * (psi * zq / h + (ld - lq) * dq_mean)
        if mode == INV_OPEN:                    # into the link through the bridge
            acc_pe -= 1.5 * (r_step - r_ph) * (sq0 + 4.0 * sqm + sq1) / 6.0
        else:
            acc_pe += 1.5 * (vd * zd + vq * zq) / h
        acc_loss += p_cu
        act[i, A_TEMP] += h * (p_cu * rth - (act[i, A_TEMP] - p[P_TAMB])) / p[P_TAU_TH]
        if controlled and (sqm > itrip2 or sq1 > itrip2):
            act[i, A_TRIPPED] = 1.0           # over-current: the inverter falls to its fail-safe
            act[i, A_TRIPS] += 1.0
    return acc_t / n, acc_pe / n, acc_loss / n


@njit(cache=True, error_model="numpy")
def actuator_step(p, act, t_cmd, rocker_rate, dt, t_out, aux):
    """Advance the four actuators over ``dt`` [s] with the rocker rates
    [rad/s] held; ``t_out`` receives the mean LSS torque [N m] over the step.

    The torque reference (the command, or ``A_STUCK`` when stuck) is limited by
    the thermal torque limit. PMSM: see the module doc (``_pmsm_step``).
    First-order: the companion paper's 25 Hz torque tracking, the short circuit
    as its steady state ``short_circuit_torque``, no torque open-circuited (no
    diode conduction, no current limit or trip: the simplified model).
    """
    model = int(p[P_ACT_MODEL])
    gear = p[P_GEAR]
    kt = 1.5 * p[P_POLES] * p[P_FLUX]
    for i in range(4):
        if model == ACT_NONE:
            t_out[i] = 0.0
            aux[O_TLIM + i] = 0.0
            aux[O_PELEC + i] = 0.0
            aux[O_PMECH + i] = 0.0
            aux[O_PLOSS + i] = 0.0
            aux[O_MODE + i] = act[i, A_MODE]
            continue
        mode = int(act[i, A_MODE])
        lim = torque_limit(p, i, act[i, A_TEMP])
        ref = act[i, A_STUCK] if mode == INV_STUCK else t_cmd[i]
        if ref > lim:
            ref = lim
        elif ref < -lim:
            ref = -lim
        if model == ACT_PMSM:
            t_em, p_el, p_cu = _pmsm_step(p, act, i, ref, p[P_POLES] * gear * rocker_rate[i], dt)
            t_out[i] = gear * t_em
            aux[O_PELEC + i] = p_el
            aux[O_PLOSS + i] = p_cu
        else:  # first order
            if mode == INV_SHORT:
                act[i, A_TFO] = short_circuit_torque(p, rocker_rate[i])
            elif mode == INV_OPEN:
                act[i, A_TFO] = 0.0
            else:
                a = 1.0 - math.exp(-dt * p[P_TRACK_BW])
                act[i, A_TFO] += a * (ref - act[i, A_TFO])
            i_eq = act[i, A_TFO] / (gear * kt)
            act[i, A_IQ] = i_eq
            p_cu = 1.5 * p[P_RPH] * i_eq * i_eq
            act[i, A_TEMP] += dt * (p_cu * p[C_RTH + i] - (act[i, A_TEMP] - p[P_TAMB])) / p[P_TAU_TH]
            t_out[i] = act[i, A_TFO]
            aux[O_PELEC + i] = t_out[i] * rocker_rate[i] + p_cu
            aux[O_PLOSS + i] = p_cu
        aux[O_TLIM + i] = lim
        aux[O_PMECH + i] = t_out[i] * rocker_rate[i]
        aux[O_MODE + i] = act[i, A_FAIL_SAFE] if act[i, A_TRIPPED] != 0.0 else act[i, A_MODE]
