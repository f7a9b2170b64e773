"""The plant as an object: packed parameters, static equilibrium, stepping, energy.

``Plant`` owns the state arrays and calls the compiled model (``model.advance``);
everything here is set-up or bookkeeping, nothing runs per RK4 stage.
"""

from __future__ import annotations

import math
import numpy as np
from numba import njit

from . import layout as L
from ..errors import DivergenceError, InputError
from .faults import FAIL_SAFE_MODES, HEALTHY, ActuatorSetup
from .model import advance
from .tyre import magic_formula
from .params import Vehicle

G = 9.81  # [m/s^2]

ACTUATOR_MODELS = {"pmsm": L.ACT_PMSM, "first-order": L.ACT_FIRST_ORDER}

# [s] the integrator's (RK4) step: the default, and the largest a Plant accepts.
# A braked wheel near standstill is stiff: the brake's Coulomb smoothing
# (tanh(omega / creep_speed), suv.toml brakes.creep_speed) acts as a viscous
# damper of T_brake / creep_speed, 5500 N m / 2 rad/s on a 1.6 kg m^2 front
# wheel at full pedal: an eigenvalue of -1719 1/s, and RK4 is stable on the
# real axis only to |lambda h| <= 2.785, h <= 1.62 ms. At 1 ms (lambda h = 1.72)
# the braked car stands still (< 1e-16 m/s standing); at 2 ms the wheel spin
# limit-cycles and the car creeps at 0.13 m/s for ever, full brake on.
PLANT_DT = 1e-3
MIN_DT = 1e-5               # [s] a sanity bound: a step below it is a typo (100x the default's run time)


def corner_static_loads(v: Vehicle) -> np.ndarray:
    """Static sprung load on each spring [N] for this configuration and payload
    (payload at the CMC, so the split follows the CMC position)."""
    c = v.chassis
    w = v.sprung_mass * G
    front = w * c.b_rear / v.wheelbase / 2.0
    rear = w * c.a_front / v.wheelbase / 2.0
    return np.array([front, front, rear, rear])


def _design_spring_preloads(v: Vehicle) -> np.ndarray:
    """Spring preloads [N]: the nominal-payload car of this configuration sits at
    design height (a PALS retrofit re-seats the springs for the actuator mass)."""
    extra = 4.0 * v.actuator.mass if v.configuration.actuators else 0.0
    w = (v.chassis.sprung_mass + extra) * G
    c = v.chassis
    front = w * c.b_rear / v.wheelbase / 2.0
    rear = w * c.a_front / v.wheelbase / 2.0
    return np.array([front, front, rear, rear])


def _unloaded_tyre_radius(v: Vehicle) -> np.ndarray:
    """Unloaded radius [m]: the original car's loaded radius (paper's R_wh) plus its
    static tyre deflection."""
    c = v.chassis
    out = np.empty(4)
    for i in range(4):
        ax = v.axle(i)
        share = (c.b_rear if i < 2 else c.a_front) / v.wheelbase / 2.0
        load = c.sprung_mass * G * share + ax.unsprung_mass * G
        out[i] = ax.wheel_radius + load / ax.tyre_stiffness
    return out


def pack(v: Vehicle, actuator_model: str = "pmsm") -> np.ndarray:
    """Flatten the vehicle into the model's parameter vector (layout P_*, C_*)."""
    if actuator_model not in ACTUATOR_MODELS:
        from ..errors import UnknownNameError
        raise UnknownNameError("actuator model", actuator_model, ACTUATOR_MODELS)
    c, t, a, act = v.chassis, v.tyre, v.aero, v.actuator
    p = np.zeros(L.N_PARAM)
    L_ = v.wheelbase
    h_ra = (v.front.roll_centre_height * c.b_rear + v.rear.roll_centre_height * c.a_front) / L_
    p[L.P_G] = G
    p[L.P_MS] = v.sprung_mass
    p[L.P_M] = v.total_mass
    p[L.P_HPHI] = c.cg_height - h_ra
    p[L.P_HTHETA] = c.cg_height - c.pitch_centre_height
    p[L.P_IXX] = c.roll_inertia * v.payload_factor
    p[L.P_IYY] = c.pitch_inertia * v.payload_factor
    p[L.P_IZZ] = c.yaw_inertia * (v.total_mass / (c.sprung_mass + 2 * (v.front.unsprung_mass + v.rear.unsprung_mass)))
    p[L.P_HPC] = c.pitch_centre_height
    p[L.P_DRAG] = 0.5 * a.air_density * a.drag_coefficient * a.frontal_area
    p[L.P_STEER_RATIO] = v.steering.ratio
    p[L.P_FZ0] = t.nominal_load
    p[L.P_MUX] = t.mu_x
    p[L.P_MUY] = t.mu_y
    p[L.P_PDY2] = t.mu_load_sensitivity
    p[L.P_CX] = t.shape_x
    p[L.P_CY] = t.shape_y
    p[L.P_EX] = t.curvature_x
    p[L.P_EY] = t.curvature_y
    p[L.P_KX] = t.slip_stiffness_x
    p[L.P_PKY1] = t.cornering_p1
    p[L.P_PKY2] = t.cornering_p2
    p[L.P_RBX1] = t.combined_bx
    p[L.P_RBY1] = t.combined_by
    p[L.P_RBX2] = t.combined_cx
    p[L.P_RBY2] = t.combined_cy
    p[L.P_SIGX] = t.relaxation_x
    p[L.P_SIGY] = t.relaxation_y
    p[L.P_KVLOW0] = t.low_speed_damping
    p[L.P_VXLOW] = t.low_speed_threshold
    p[L.P_FRR] = t.rolling_resistance
    p[L.P_TDRIVE] = v.powertrain.drive_torque_max
    p[L.P_PDRIVE] = v.powertrain.drive_power_max
    p[L.P_ABS_ON] = v.powertrain.abs_slip_onset
    p[L.P_ABS_OFF] = v.powertrain.abs_slip_release
    p[L.P_CREEP] = v.powertrain.creep_speed
    p[L.P_TCS_ON] = v.powertrain.tcs_slip_onset
    p[L.P_TCS_OFF] = v.powertrain.tcs_slip_release
    p[L.P_TRAIL0] = t.trail_nominal
    p[L.P_TRAIL_B] = t.trail_slope
    p[L.P_TRAIL_C] = t.trail_shape
    p[L.P_TRAIL_E] = t.trail_curvature
    p[L.P_CASTER_TRAIL] = v.steering.caster_trail
    p[L.P_STEER_STIFF] = v.steering.stiffness
    p[L.P_ACT_MODEL] = ACTUATOR_MODELS[actuator_model] if v.configuration.actuators else L.ACT_NONE
    p[L.P_GEAR] = act.gear_ratio
    p[L.P_BETA0] = act.beta0
    p[L.P_BETA1] = act.beta1
    p[L.P_BETA2] = act.beta2
    p[L.P_POLES] = act.pole_pairs
    p[L.P_FLUX] = act.flux_linkage
    p[L.P_RPH] = act.phase_resistance
    p[L.P_LD] = act.inductance_d
    p[L.P_LQ] = act.inductance_q
    p[L.P_VDC] = act.dc_link_voltage
    p[L.P_IMAX] = act.current_limit
    p[L.P_ITRIP] = act.overcurrent_trip
    p[L.P_VUTIL] = act.voltage_utilisation
    p[L.P_FAIL_SAFE] = FAIL_SAFE_MODES[act.fail_safe]
    wc = 2.0 * math.pi * act.current_loop_bandwidth
    p[L.P_KP_I] = act.inductance_q * wc          # pole-zero cancellation: Kp = L wc, Ki = R wc
    p[L.P_KI_I_D] = act.phase_resistance * wc
    p[L.P_KI_I_Q] = act.phase_resistance * wc
    p[L.P_DT_PWM] = 1.0 / act.pwm_frequency
    p[L.P_TRACK_BW] = 2.0 * math.pi * act.tracking_bandwidth
    p[L.P_TAMB] = act.ambient_temperature
    p[L.P_TAU_TH] = act.thermal_time_constant
    p[L.P_TMAX] = act.winding_temperature_max
    p[L.P_TDERATE] = act.derate_start_temperature

    kt = 1.5 * act.pole_pairs * act.flux_linkage
    preload = _design_spring_preloads(v)
    r0 = _unloaded_tyre_radius(v)
    for i in range(4):
        ax = v.axle(i)
        left = i % 2 == 0
        p[L.C_X + i] = c.a_front if i < 2 else -c.b_rear
        p[L.C_Y + i] = (0.5 if left else -0.5) * ax.track
        p[L.C_MU + i] = ax.unsprung_mass
        p[L.C_KS + i] = ax.spring_rate
        p[L.C_FPRE + i] = preload[i]
        rho = ax.damper_rebound_ratio
        p[L.C_CB + i] = 2.0 * ax.damping / (1.0 + rho)   # bump/rebound average = equivalent
        p[L.C_CR + i] = rho * p[L.C_CB + i]
        p[L.C_VK + i] = ax.damper_knee_speed
        p[L.C_HSR + i] = ax.damper_high_speed_ratio
        p[L.C_GAPB + i] = ax.bump_stop_gap
        p[L.C_GAPR + i] = ax.rebound_stop_gap
        p[L.C_K1 + i] = ax.stop_k1
        p[L.C_K3 + i] = ax.stop_k3
        p[L.C_KARB + i] = ax.anti_roll_bar if v.configuration.anti_roll_bars else 0.0
        p[L.C_HRC + i] = ax.roll_centre_height
        p[L.C_RW + i] = ax.wheel_radius
        p[L.C_R0 + i] = r0[i]
        p[L.C_IW + i] = ax.wheel_inertia
        p[L.C_KT + i] = ax.tyre_stiffness
        p[L.C_CT + i] = ax.tyre_damping
        p[L.C_TB + i] = ax.brake_torque_max
        p[L.C_DSHARE + i] = ax.drive_split / 2.0
        p[L.C_CAD + i] = v.aero.downforce_front if i < 2 else v.aero.downforce_rear
        # a derated actuator (fault injection) delivers a share of its rated torque;
        # its thermal resistance below stays the motor's own
        p[L.C_TCONT + i] = ax.lss_torque_continuous * act.torque_factors[i]
        p[L.C_TPEAK + i] = ax.lss_torque_peak * act.torque_factors[i]
        i_cont = ax.lss_torque_continuous / (act.gear_ratio * kt)
        # continuous current holds the winding exactly at its maximum temperature
        p[L.C_RTH + i] = (act.winding_temperature_max - act.ambient_temperature) / (
            1.5 * act.phase_resistance * i_cont**2)
    return p


def static_state(v: Vehicle, p: np.ndarray, speed: float = 0.0) -> np.ndarray:
    """State at static equilibrium (no aero, straight ahead) rolling at ``speed`` [m/s].

    Solved from the corner force balance: springs carry the sprung weight (payload
    variants deflect them from design height), tyres carry sprung plus unsprung.
    """
    x = np.zeros(L.N_STATE)
    loads = corner_static_loads(v)
    s = np.empty(4)
    for i in range(4):
        mu = p[L.C_MU + i]
        fz = loads[i] + mu * G
        x[L.ZU + i] = p[L.C_R0 + i] - fz / p[L.C_KT + i]
        s[i] = (loads[i] - p[L.C_FPRE + i]) / p[L.C_KS + i]
    # body corner height change = wheel-centre change - compression; solve heave/pitch
    dzc = np.array([x[L.ZU + i] - p[L.C_RW + i] - s[i] for i in range(4)])
    zf, zr = 0.5 * (dzc[0] + dzc[1]), 0.5 * (dzc[2] + dzc[3])
    a, b = p[L.C_X], -p[L.C_X + 2]
    sin_th = (zf - zr) / (a + b)
    x[L.THETA] = math.asin(sin_th)
    x[L.Z] = zf - a * sin_th
    _settle(x, p)
    x[L.VX] = speed
    for i in range(4):
        x[L.OMEGA + i] = speed / p[L.C_RW + i]
    return x


_STATIC_UNKNOWNS = (L.Z, L.THETA, L.PHI, L.ZU, L.ZU + 1, L.ZU + 2, L.ZU + 3)
_STATIC_RESIDUALS = (L.VZ, L.DTHETA, L.DPHI, L.VZU, L.VZU + 1, L.VZU + 2, L.VZU + 3)


def _settle(x: np.ndarray, p: np.ndarray, iterations: int = 6) -> None:
    """Newton on heave, pitch, roll and wheel heights so that every acceleration is
    zero at rest (the analytic guess misses the sprung mass's gravity moment about
    the pitch centre when the springs differ front to rear)."""
    from .model import rhs

    u, t0 = np.zeros(L.N_INPUT), np.zeros(4)
    dx, aux = np.zeros(L.N_STATE), np.zeros(L.N_AUX)
    idx_q, idx_r = list(_STATIC_UNKNOWNS), list(_STATIC_RESIDUALS)

    def residual(q):
        x[idx_q] = q
        rhs(x, u, t0, p, dx, aux)
        return dx[idx_r].copy()

    q = x[idx_q].copy()
    for _ in range(iterations):
        r0 = residual(q)
        if np.max(np.abs(r0)) < 1e-12:
            break
        jac = np.empty((len(q), len(q)))
        for j in range(len(q)):
            h = 1e-7
            qq = q.copy()
            qq[j] += h
            jac[:, j] = (residual(qq) - r0) / h
        q = q - np.linalg.solve(jac, r0)
    x[idx_q] = q


def initial_actuator_state(p: np.ndarray) -> np.ndarray:
    """Healthy actuators at ambient temperature, inverters running (the
    vehicle's fail-safe configured), no current, no trip."""
    act = np.zeros((4, L.N_ACT))
    act[:, L.A_TEMP] = p[L.P_TAMB]
    act[:, L.A_MODE] = L.INV_RUN
    act[:, L.A_FAIL_SAFE] = p[L.P_FAIL_SAFE]
    return act


class Plant:
    """Vehicle + actuators with their state; ``step`` advances by whole plant steps.

    ``actuators`` injects faults and per-corner fail-safes (``faults.ActuatorSetup``);
    ``set_command_lost`` is the inverters' command timeout."""

    def __init__(self, vehicle: Vehicle, dt: float = PLANT_DT, actuator_model: str = "pmsm",
                 speed: float = 0.0, actuators: ActuatorSetup = HEALTHY):
        if not MIN_DT <= dt <= PLANT_DT:
            raise InputError(f"dt: plant step {dt:g} s outside [{MIN_DT:g}, {PLANT_DT:g}] s (a longer RK4 step "
                             "is unstable on a braked wheel: the braked car creeps)")
        if not 0.0 <= speed <= vehicle.tyre.max_speed:
            raise InputError(f"speed: {speed} m/s outside the tyre model's range "
                             f"[0, {vehicle.tyre.max_speed}]")
        self.vehicle = vehicle
        self.dt = dt
        self.p = pack(vehicle, actuator_model)
        self.x = static_state(vehicle, self.p, speed)
        self.act = initial_actuator_state(self.p)
        self.aux = np.zeros(L.N_AUX)
        self.u = np.zeros(L.N_INPUT)
        self.t_cmd = np.zeros(4)
        self.t = 0.0
        self.actuators = actuators
        self._fail_safe = actuators.fail_safe_modes(vehicle)
        self.act[:, L.A_FAIL_SAFE] = self._fail_safe
        self._pending = sorted(actuators.faults, key=lambda f: f.start)
        self._active: dict[int, object] = {}          # corner index -> ActuatorFault in force
        self.command_lost = False
        # populate aux at t = 0
        advance(self.x, self.act, self.p, self.u, self.t_cmd, dt, 0, self.aux)

    def set_command_lost(self, lost: bool) -> None:
        """The inverters' command timeout: while ``lost``, every corner without a
        stuck, open or inverter fault sits in its fail-safe."""
        if lost != self.command_lost:
            self.command_lost = lost
            self._update_inverter_modes()

    @property
    def inverter_modes(self) -> tuple[int, int, int, int]:
        """Each corner's inverter mode in force (layout INV_*): the fail-safe while
        an over-current trip holds it, else the mode the faults and the command
        timeout ask for."""
        act = self.act
        return tuple(int(act[i, L.A_FAIL_SAFE] if act[i, L.A_TRIPPED] else act[i, L.A_MODE]) for i in range(4))

    def _update_inverter_modes(self) -> None:
        act = self.act
        for i in range(4):
            fault = self._active.get(i)
            kind = fault.kind if fault is not None else None
            fail_safe_or_run = self._fail_safe[i] if self.command_lost else L.INV_RUN
            if kind == "stuck":
                if act[i, L.A_MODE] != L.INV_STUCK:
                    act[i, L.A_STUCK] = self.aux[L.O_TLSS + i]     # the torque it had at onset
                mode = L.INV_STUCK
            elif kind == "open":
                mode = L.INV_OPEN
            elif kind == "inverter":
                mode = self._fail_safe[i]
            else:
                mode = fail_safe_or_run
            act[i, L.A_MODE] = mode

    def start_due_faults(self) -> None:
        """Put in force the injected faults whose start time has come (before
        every advance: ``step`` does it, as does a caller of ``advance``)."""
        started = False
        while self._pending and self._pending[0].start <= self.t + 1e-9:
            fault = self._pending.pop(0)
            self._active[L.CORNERS.index(fault.corner)] = fault
            started = True
        if started:
            self._update_inverter_modes()

    def set_inputs(self, steer_sw: float, throttle: float, brake: float,
                   torque_cmd=(0.0, 0.0, 0.0, 0.0)) -> None:
        """Driver inputs (steering-wheel angle [rad], pedals 0..1) and the four LSS
        torque commands [N m]. Non-finite values are refused."""
        t0, t1, t2, t3 = torque_cmd
        if not apply_inputs(self.u, self.t_cmd, steer_sw, throttle, brake, t0, t1, t2, t3):
            self.refuse_inputs(steer_sw, throttle, brake, torque_cmd)

    @staticmethod
    def refuse_inputs(steer_sw, throttle, brake, torque_cmd) -> None:
        """Raise the refusal of inputs ``apply_inputs`` found non-finite."""
        raise InputError(f"non-finite plant input: steer={steer_sw}, throttle={throttle}, "
                         f"brake={brake}, torque_cmd={tuple(torque_cmd)}")

    def step(self, n: int = 1) -> None:
        """Advance ``n`` plant steps; raise DivergenceError if the compiled
        integrator's check (``model.physical``, after every step) fails: the
        state and ``t`` are then those of the last good step. A blow-up of the
        integrator within a control period is finite for a step or two, and must
        not be read as a rollover or a torque."""
        self.start_due_faults()
        self.advanced(advance(self.x, self.act, self.p, self.u, self.t_cmd, self.dt, n, self.aux), n)

    def advanced(self, done: int, n: int) -> None:
        """Account ``done`` good steps of the ``n`` that ``advance`` was asked
        for (``t``); raise DivergenceError if it stopped short."""
        self.t += done * self.dt
        if done < n:
            raise DivergenceError(
                f"state diverged near t = {self.t:.4f} s (last good state kept; "
                f"roll={math.degrees(self.x[L.PHI]):.1f} deg, vx={self.x[L.VX]:.2f} m/s)", self.t)


@njit(cache=True, error_model="numpy")
def apply_inputs(u, t_cmd, steer_sw, throttle, brake, t0, t1, t2, t3):
    """Write the driver inputs (pedals clipped to 0..1, as Python's
    ``min(max(v, 0.0), 1.0)``) into ``u`` and the torque commands [N m] into
    ``t_cmd``; False, and nothing written, if any value is not finite."""
    if not math.isfinite(steer_sw + throttle + brake + t0 + t1 + t2 + t3):
        return False
    u[L.U_STEER] = steer_sw
    u[L.U_THROTTLE] = _clip01(throttle)
    u[L.U_BRAKE] = _clip01(brake)
    t_cmd[0] = t0
    t_cmd[1] = t1
    t_cmd[2] = t2
    t_cmd[3] = t3
    return True


@njit(cache=True, error_model="numpy")
def _clip01(v):
    """``min(max(v, 0.0), 1.0)`` with Python's choices (the first argument
    unless the second is strictly beyond it: -0.0 stays -0.0)."""
    if 0.0 > v:
        v = 0.0
    if 1.0 < v:
        v = 1.0
    return v


def mechanical_energy(p: np.ndarray, x: np.ndarray) -> float:
    """Total mechanical energy [J] of the vehicle model consistent with its
    Lagrangian: kinetic (planar, sprung swing, heave, roll, pitch, yaw, unsprung,
    wheels) + gravity + springs + anti-roll bars + stops + tyre vertical and the
    tyre deflections behind the relaxed slips. Used to check the integrator and the
    force bookkeeping with the dampers removed."""
    ms, m, hphi, hth = p[L.P_MS], p[L.P_M], p[L.P_HPHI], p[L.P_HTHETA]
    phi, th, dphi, dth = x[L.PHI], x[L.THETA], x[L.DPHI], x[L.DTHETA]
    vx, vy = x[L.VX], x[L.VY]
    xs_dot = -hth * math.cos(th) * dth
    ys_dot = -hphi * math.cos(phi) * dphi
    m_rest = m - ms
    ke = 0.5 * m_rest * (vx**2 + vy**2) + 0.5 * ms * ((vx + xs_dot) ** 2 + (vy + ys_dot) ** 2)
    ke += 0.5 * ms * x[L.VZ] ** 2 + 0.5 * p[L.P_IXX] * dphi**2 + 0.5 * p[L.P_IYY] * dth**2
    ke += 0.5 * p[L.P_IZZ] * x[L.R] ** 2
    pe = ms * G * (x[L.Z] + hphi * math.cos(phi) + hth * math.cos(th))
    for i in range(4):
        mu = p[L.C_MU + i]
        ke += 0.5 * mu * x[L.VZU + i] ** 2 + 0.5 * p[L.C_IW + i] * x[L.OMEGA + i] ** 2
        pe += mu * G * x[L.ZU + i]
        s = _compression(p, x, i)
        pe += p[L.C_FPRE + i] * s + 0.5 * p[L.C_KS + i] * s * s
        pe += _stop_energy(p, i, s)
        d = p[L.C_R0 + i] - x[L.ZU + i]
        if d > 0:
            pe += 0.5 * p[L.C_KT + i] * d * d
        fz = max(p[L.C_KT + i] * d, 0.0)
        pe += _slip_energy(p, x[L.KAPPA + i], x[L.ALPHA + i], fz)
    for i in (0, 2):
        ds = _compression(p, x, i) - _compression(p, x, i + 1)
        t = p[L.C_Y + i] - p[L.C_Y + i + 1]
        pe += 0.5 * p[L.C_KARB + i] * (ds / t) ** 2
    return ke + pe


def _compression(p, x, i) -> float:
    dzc = x[L.Z] + p[L.C_X + i] * math.sin(x[L.THETA]) + p[L.C_Y + i] * math.sin(x[L.PHI])
    return (x[L.ZU + i] - p[L.C_RW + i]) - dzc


def _stop_energy(p, i, s) -> float:
    k1, k3 = p[L.C_K1 + i], p[L.C_K3 + i]
    if s > p[L.C_GAPB + i]:
        d = s - p[L.C_GAPB + i]
    elif s < -p[L.C_GAPR + i]:
        d = -s - p[L.C_GAPR + i]
    else:
        return 0.0
    return 0.5 * k1 * d * d + 0.25 * k3 * d**4


def _slip_energy(p, kappa, alpha, fz, n: int = 32) -> float:
    """Energy in the tyre's deflection behind the relaxed slips: sigma * int F d(slip)
    (at standstill the slip states are deflections / sigma). Simpson's rule."""
    def integral(f, hi):
        if hi == 0.0:
            return 0.0
        xs = np.linspace(0.0, hi, n + 1)
        ys = np.array([f(v) for v in xs])
        w = np.ones(n + 1)
        w[1:-1:2], w[2:-1:2] = 4, 2
        return float((hi / n / 3.0) * np.dot(w, ys))

    ex = integral(lambda k: magic_formula(p, k, 0.0, fz)[0], kappa) * p[L.P_SIGX]
    ey = integral(lambda a: magic_formula(p, 0.0, a, fz)[1], alpha) * p[L.P_SIGY]
    return ex + ey
