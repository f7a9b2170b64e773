"""Nonlinear full-car model of the PALS SUV: the right-hand side, the RK4 step and
the plant step (vehicle + actuators).

Degrees of freedom (see ``layout``): planar motion and yaw of the whole car;
heave, roll and pitch of the sprung mass; vertical motion of the four unsprung
masses; four wheel spins; relaxed longitudinal and lateral tyre slips.

Each piece is a standard one of 14-DOF vehicle models used for rollover studies
(Shim & Ghike 2007), written so that the equations follow from a Lagrangian (the
energy test checks it), and lives in its own module:

* ``tyre``: vertical force with lift-off, Magic Formula forces and aligning
  moment, relaxed slips with Pacejka's low-speed damping;
* ``steering``: the rack ratio and the steering system's compliance under the
  aligning moment (compliance steer);
* ``driveline``: drive, brakes with ABS, traction control, rolling resistance;
* ``suspension``: travel, spring, damper, stops, anti-roll bar, and the linkage
  geometry (roll and pitch centres) through which tyre forces reach the body;
* ``actuator``: the PALS rocker leverage and the PMSM actuators;
* ``chassis``: the coupled lateral / roll and longitudinal / pitch equations and
  the rigid-body kinematics.

``rhs`` below only composes them. Suspension, anti-roll bar, PALS and aero forces
act vertically at the body corners. The tyres' lateral deflection shifts each
contact patch inward by Fy / k_lat; its overturning couple (+6 % of the load
transfer at 4 m/s^2) lowers the two-wheel-lift threshold as on a real car.

Everything here is compiled with numba; units are SI.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .actuator import actuator_step, beta
from .chassis import lateral_roll, longitudinal_pitch, rigid_body_rates
from .driveline import drive_torque_total, wheel_spin_acceleration
from .layout import (
    A_ID, A_IQ, ALPHA, C_CAD, C_MU, C_RW, C_X, C_Y, DPHI, DTHETA, KAPPA, O_AX, O_AX_P, O_AY, O_AY_P, O_AZ,
    O_DDPHI, O_DDTHETA, O_DELTA, O_DS, O_FPALS, O_FX, O_FY, O_FZ, O_PMECH, O_ROCKER_RATE, O_S,
    O_TLSS, OMEGA, P_DRAG, P_G, P_HPHI, P_HTHETA, P_MS, PHI, R, THETA, U_BRAKE,
    U_STEER, U_THROTTLE, VX, VY, VZU, ZU,
)
from .steering import road_wheel_angle
from .suspension import contact_velocity, linkage_forces, strut_force, travel
from .tyre import (damped_slips, lateral_carcass_stiffness, magic_formula, pneumatic_trail, slip_rates,
                   vertical_force)


# rhs's per-corner scratch: compression, its rate, the tyre forces (yaw frame) and
# loads, four slots each (``rhs_work``'s length)
W_S, W_SDOT, W_FX, W_FY, W_FZ = 0, 4, 8, 12, 16
N_RHS_WORK = 20


@njit(cache=True, error_model="numpy")
def rhs(x, u, t_lss, p, dx, aux):
    """Time derivative of the vehicle state ``x`` into ``dx``; forces and
    accelerations into ``aux`` (layout O_*). ``u`` = steering-wheel angle [rad],
    throttle, brake (0..1); ``t_lss`` = 4 applied actuator torques [N m]."""
    rhs_work(x, u, t_lss, p, dx, aux, np.empty(N_RHS_WORK))


@njit(cache=True, error_model="numpy")
def rhs_work(x, u, t_lss, p, dx, aux, work):
    """``rhs`` with its scratch ``work`` (N_RHS_WORK floats) given: the
    integrator calls it four times a step without allocating."""
    g = p[P_G]
    ms = p[P_MS]
    vx = x[VX]
    vy = x[VY]
    r = x[R]
    dphi = x[DPHI]
    dth = x[DTHETA]
    cphi = math.cos(x[PHI])
    sphi = math.sin(x[PHI])
    cth = math.cos(x[THETA])
    sth = math.sin(x[THETA])

    omega_mean = 0.25 * (x[OMEGA] + x[OMEGA + 1] + x[OMEGA + 2] + x[OMEGA + 3])
    t_drive = drive_torque_total(p, u[U_THROTTLE], omega_mean)

    ss = work[W_S:W_S + 4]
    sds = work[W_SDOT:W_SDOT + 4]
    for i in range(4):
        ss[i], sds[i] = travel(p, x, i, sphi, cphi, sth, cth, dphi, dth)

    # tyres: forces in the yaw frame, slip relaxation, wheel spin; the front wheels
    # steer by the steering wheel less the compliance under their aligning moments
    delta_mean = 0.0
    fxs = work[W_FX:W_FX + 4]
    fys = work[W_FY:W_FY + 4]
    fzs = work[W_FZ:W_FZ + 4]
    sum_fx = 0.0
    sum_fy = 0.0
    mz = 0.0
    for i in range(4):
        rw = p[C_RW + i]
        fz = vertical_force(p, x, i)
        fzs[i] = fz
        kappa = x[KAPPA + i]
        alpha = x[ALPHA + i]
        vcx, vcy = contact_velocity(p, x, i, vx, vy, r, cphi, cth, dphi, dth)
        fxw, fyw = magic_formula(p, kappa, alpha, fz)
        trail = pneumatic_trail(p, alpha, fz, vcx)
        cd, sd = 1.0, 0.0
        if i < 2:
            # the compliance sees the relaxed-slip force (its low-speed damping
            # part, below VXLOW only, is left out so that the steer stays explicit)
            delta = road_wheel_angle(p, u[U_STEER], fyw, trail)
            delta_mean += 0.5 * delta
            cd = math.cos(delta)
            sd = math.sin(delta)
        vwx = vcx * cd + vcy * sd
        vwy = -vcx * sd + vcy * cd
        slip_speed = x[OMEGA + i] * rw - vwx
        dx[KAPPA + i], dx[ALPHA + i] = slip_rates(p, kappa, alpha, vwx, vwy, slip_speed)
        kappa_c, alpha_c = damped_slips(p, kappa, alpha, fz, vwx, vwy, slip_speed)
        if kappa_c != kappa or alpha_c != alpha:
            fxw, fyw = magic_formula(p, kappa_c, alpha_c, fz)
        dx[OMEGA + i] = wheel_spin_acceleration(p, i, x[OMEGA + i], kappa, fz, fxw, rw, t_drive,
                                                u[U_BRAKE])
        fx = fxw * cd - fyw * sd
        fy = fxw * sd + fyw * cd
        fxs[i] = fx
        fys[i] = fy
        sum_fx += fx
        sum_fy += fy
        mz += p[C_X + i] * fy - p[C_Y + i] * fx - trail * fyw    # + the aligning moment

    # the contact patches' lateral shift Fy / k_lat: an overturning couple per axle
    # that the suspension links pass on to the tyres
    k_lat = lateral_carcass_stiffness(p)
    m_defl_f = (fzs[0] * fys[0] + fzs[1] * fys[1]) / k_lat
    m_defl_r = (fzs[2] * fys[2] + fzs[3] * fys[3]) / k_lat

    drag = p[P_DRAG] * vx * abs(vx)
    v2 = vx * vx

    # corner forces on the body and the unsprung masses
    qz = -ms * g
    qphi = 0.0
    qth = 0.0
    for i in range(4):
        xi = p[C_X + i]
        yi = p[C_Y + i]
        mu = p[C_MU + i]
        s = ss[i]
        sdot = sds[i]
        j = i + 1 if i % 2 == 0 else i - 1          # the other corner of this axle
        f_susp = strut_force(p, i, s, sdot, ss[j])
        b = beta(p, s)
        f_pals = b * t_lss[i]
        f_susp += f_pals
        f_aero = -0.5 * p[C_CAD + i] * v2
        f_jack, f_anti = linkage_forces(p, i, fxs[i], fys[i], m_defl_f if i < 2 else m_defl_r)
        qz += f_susp + f_aero + f_jack + f_anti
        qphi += (f_susp + f_aero + f_anti) * yi * cphi
        qth += (f_susp + f_aero + f_jack) * xi * cth
        dx[ZU + i] = x[VZU + i]
        dx[VZU + i] = (fzs[i] - f_susp - f_jack - f_anti - mu * g) / mu
        aux[O_S + i] = s
        aux[O_DS + i] = sdot
        aux[O_FPALS + i] = f_pals
        aux[O_ROCKER_RATE + i] = rocker_rate(p, s, sdot)
        aux[O_FZ + i] = fzs[i]
        aux[O_FX + i] = fxs[i]
        aux[O_FY + i] = fys[i]
        aux[O_TLSS + i] = t_lss[i]

    ay, ddphi = lateral_roll(p, x, sum_fy, qphi)
    ax, ddth = longitudinal_pitch(p, x, sum_fx, drag, qth)
    rigid_body_rates(p, x, dx, ax, ay, ddphi, ddth, mz, qz)

    hphi = p[P_HPHI]
    hth = p[P_HTHETA]
    aux[O_AX_P] = ax
    aux[O_AY_P] = ay
    # sprung CG acceleration: reference point plus the roll / pitch swing
    aux[O_AX] = ax - hth * (cth * ddth - sth * dth * dth)
    aux[O_AY] = ay - hphi * (cphi * ddphi - sphi * dphi * dphi)
    aux[O_AZ] = qz / ms
    aux[O_DDPHI] = ddphi
    aux[O_DDTHETA] = ddth
    aux[O_DELTA] = delta_mean


@njit(cache=True, error_model="numpy")
def rocker_rate(p, s, sdot):
    """The rocker's angular rate [rad/s] at compression ``s`` [m] and its rate
    ``sdot`` [m/s]: the leverage's work balance (f_pals = beta t_lss on the
    strut, so the rocker turns at -beta sdot)."""
    return -beta(p, s) * sdot


@njit(cache=True, error_model="numpy")
def rocker_rates(p, x, out):
    """The four rocker rates [rad/s] at state ``x`` into ``out``: the values
    ``rhs`` writes to aux[O_ROCKER_RATE:], without the rest of ``rhs``."""
    cphi = math.cos(x[PHI])
    sphi = math.sin(x[PHI])
    cth = math.cos(x[THETA])
    sth = math.sin(x[THETA])
    for i in range(4):
        s, sdot = travel(p, x, i, sphi, cphi, sth, cth, x[DPHI], x[DTHETA])
        out[i] = rocker_rate(p, s, sdot)


@njit(cache=True, error_model="numpy")
def rk4_step(x, u, t_lss, p, dt, aux, stages, work):
    """One classical Runge-Kutta step of the vehicle state, in place;
    ``stages`` [5, N_STATE] (k1..k4 and the stage state) and ``work``
    (``rhs_work``'s) are scratch."""
    n = x.shape[0]
    k1 = stages[0]
    k2 = stages[1]
    k3 = stages[2]
    k4 = stages[3]
    tmp = stages[4]
    rhs_work(x, u, t_lss, p, k1, aux, work)
    for j in range(n):
        tmp[j] = x[j] + 0.5 * dt * k1[j]
    rhs_work(tmp, u, t_lss, p, k2, aux, work)
    for j in range(n):
        tmp[j] = x[j] + 0.5 * dt * k2[j]
    rhs_work(tmp, u, t_lss, p, k3, aux, work)
    for j in range(n):
        tmp[j] = x[j] + dt * k3[j]
    rhs_work(tmp, u, t_lss, p, k4, aux, work)
    for j in range(n):
        x[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


# Beyond these the state is an integrator blow-up, not a car (``advance``): a body
# tipping over about its contact line turns at 1-3 rad/s; an SUV tops out near
# 60 m/s.
MAX_BODY_RATE = 30.0   # [rad/s] roll, pitch and yaw rate
MAX_SPEED = 150.0      # [m/s] either horizontal velocity


@njit(cache=True, error_model="numpy")
def physical(x, act):
    """The state is finite and one a car can reach: body rates below
    ``MAX_BODY_RATE``, speeds below ``MAX_SPEED``, finite actuator currents."""
    for j in range(x.shape[0]):
        if not math.isfinite(x[j]):
            return False
    for i in range(4):
        if not (math.isfinite(act[i, A_ID]) and math.isfinite(act[i, A_IQ])):
            return False
    return (abs(x[DPHI]) < MAX_BODY_RATE and abs(x[DTHETA]) < MAX_BODY_RATE and abs(x[R]) < MAX_BODY_RATE
            and abs(x[VX]) < MAX_SPEED and abs(x[VY]) < MAX_SPEED)


@njit(cache=True, error_model="numpy")
def advance(x, act, p, u, t_cmd, dt, n_steps, aux):
    """Advance plant (vehicle + actuators) by ``n_steps`` steps of ``dt`` with inputs
    held; the one divergence check: after every step the state must be
    ``physical``, else the last good state (vehicle and actuators) is restored
    and the steps done so far are returned. Returns the number of good steps
    (``n_steps`` when nothing diverged). ``aux`` holds the outputs at the last
    good state (forces, accelerations, actuator data)."""
    t_lss = np.zeros(4)
    rocker = np.empty(4)
    dx = np.empty(x.shape[0])
    backup = x.copy()
    act_backup = act.copy()
    stages = np.empty((5, x.shape[0]))
    work = np.empty(N_RHS_WORK)
    done = 0
    for _ in range(n_steps):
        rocker_rates(p, x, rocker)          # at the step start
        backup[:] = x
        act_backup[:, :] = act
        actuator_step(p, act, t_cmd, rocker, dt, t_lss, aux)
        rk4_step(x, u, t_lss, p, dt, aux, stages, work)
        if not physical(x, act):
            x[:] = backup
            act[:, :] = act_backup
            break
        done += 1
    rhs_work(x, u, t_lss, p, dx, aux, work)
    for i in range(4):
        aux[O_PMECH + i] = t_lss[i] * aux[O_ROCKER_RATE + i]
    return done
