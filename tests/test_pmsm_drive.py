"""The PMSM as a drive (issue 17 item 1): the steady torque-speed envelope, the
active short circuit's curve, the energy balance and the stability of the d-q
currents at every rocker speed, and the delivered torque under control.

Each analytic reference here is computed from the packed parameters in the test
itself (not from the drive's own helpers)."""

import math

import numpy as np
import pytest

from plant_sim.vehicle import layout as L
from plant_sim.vehicle.actuator import actuator_step, short_circuit_torque
from plant_sim.vehicle.plant import initial_actuator_state, pack

DT = 1e-3


@pytest.fixture(scope="module")
def p(pals):
    return pack(pals, "pmsm")


def _hold(p, command, rocker_rate, seconds, mode=L.INV_RUN, act=None):
    """Drive the four corners at a held rocker rate (a number, or a function of
    t) with a held command; per step: LSS torque, aux, mode in force."""
    act = initial_actuator_state(p) if act is None else act
    act[:, L.A_MODE] = mode
    out, aux = np.zeros(4), np.zeros(L.N_AUX)
    n = int(round(seconds / DT))
    torque, rates, auxes = np.empty(n), np.empty(n), np.empty((n, L.N_AUX))
    for k in range(n):
        rate = rocker_rate(k * DT) if callable(rocker_rate) else rocker_rate
        rates[k] = rate
        actuator_step(p, act, np.full(4, float(command)), np.full(4, rate), DT, out, aux)
        torque[k], auxes[k] = out[0], aux
    return torque, rates, auxes, act


def _analytic_envelope(p, rocker_rate, sign, n=4001):
    """Largest steady LSS torque in direction ``sign`` at ``rocker_rate``: over a
    dense grid of i_d in [-I_max, 0], the largest |i_q| (rating, current circle)
    whose steady-state d-q voltage fits voltage_utilisation x V_dc / sqrt(3);
    refined per i_d by solving the voltage circle for i_q in closed form."""
    r, ld, lq, psi = p[L.P_RPH], p[L.P_LD], p[L.P_LQ], p[L.P_FLUX]
    poles, gear, imax = p[L.P_POLES], p[L.P_GEAR], p[L.P_IMAX]
    kt = 1.5 * poles * psi
    w = poles * gear * rocker_rate
    vlim = p[L.P_VUTIL] * p[L.P_VDC] / math.sqrt(3.0)
    iq_rating = p[L.C_TPEAK] / (gear * kt)
    best = None
    for i_d in np.linspace(-imax, 0.0, n):
        cap = min(iq_rating, math.sqrt(max(imax**2 - i_d**2, 0.0)))
        # (r i_d - w lq s iq)^2 + (r s iq + w (ld i_d + psi))^2 = vlim^2 in x = s iq
        a = r * r + (w * lq) ** 2
        b = 2.0 * sign * (-r * i_d * w * lq + r * w * (ld * i_d + psi))
        c = (r * i_d) ** 2 + (w * (ld * i_d + psi)) ** 2 - vlim**2
        disc = b * b - 4 * a * c
        if disc < 0:
            continue
        lo, hi = (-b - math.sqrt(disc)) / (2 * a), (-b + math.sqrt(disc)) / (2 * a)
        if hi < 0.0 or lo > cap:
            continue
        x = min(hi, cap)          # |i_q| in the wanted direction
        best = x if best is None else max(best, x)
    return 0.0 if best is None else sign * gear * kt * best


@pytest.mark.parametrize("rocker_rate", [0.0, 3.0, 5.5, 6.0, 6.5, -6.0, 7.0])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_steady_torque_speed_envelope_matches_the_analytic_one(p, rocker_rate, sign):
    """Commanding the rating at a held rocker speed, the drive settles on the
    steady-state envelope of the current limit, field weakening and the voltage
    limit (within 2 % of the rating), never beyond it."""
    expected = _analytic_envelope(p, rocker_rate, sign)
    if abs(expected) < 0.2 * p[L.C_TPEAK]:
        pytest.skip("envelope near zero here: the drive is at the edge of control")
    torque, _, aux, _ = _hold(p, sign * 400.0, rocker_rate, 0.1)
    assert aux[-1, L.O_MODE] == L.INV_RUN
    assert torque[-1] == pytest.approx(expected, abs=0.02 * p[L.C_TPEAK])


@pytest.mark.parametrize("rocker_rate", [-3.0, 0.2, 1.0, 2.0, 5.0, 15.0, 30.0, 60.0])
def test_short_circuit_torque_speed_curve(p, rocker_rate):
    """Shorted at a held speed, the currents settle on the machine's own
    short-circuit torque at every speed up to 60 rad/s of rocker."""
    torque, _, _, _ = _hold(p, 0.0, rocker_rate, 0.1, mode=L.INV_SHORT)
    assert torque[-1] == pytest.approx(short_circuit_torque(p, rocker_rate), rel=1e-3)


def test_short_circuit_peaks_at_the_characteristic_speed(p):
    """T(w_e) = -gear 1.5 p psi^2 R w_e / (R^2 + w_e^2 L^2) peaks at w_e = R / L with
    gear 1.5 p psi^2 / (2 L); the simulated curve peaks there too."""
    r, lph, psi, poles, gear = p[L.P_RPH], p[L.P_LD], p[L.P_FLUX], p[L.P_POLES], p[L.P_GEAR]
    w_char = r / lph / (poles * gear)                     # rocker rate [rad/s]
    rates = w_char * np.array([0.5, 0.8, 0.9, 1.0, 1.1, 1.25, 2.0])
    sim = np.array([-_hold(p, 0.0, w, 0.05, mode=L.INV_SHORT)[0][-1] for w in rates])
    assert np.argmax(sim) == 3
    assert sim[3] == pytest.approx(gear * 1.5 * poles * psi**2 / (2 * lph), rel=1e-3)


def test_energy_balance_over_a_back_driven_run(p):
    """Electrical energy from the link = mechanical energy at the rocker + copper
    loss + the change of the magnetic energy, within 1 % of the energy turned
    over, while the rocker is back-driven through the field-weakening range."""
    def rate(t):
        return 6.8 * math.sin(2 * math.pi * 3.0 * t)
    torque, rates, aux, act = _hold(p, 250.0, rate, 0.5)
    e_el = np.sum(aux[:, L.O_PELEC]) * DT
    e_mech = np.sum(torque * rates) * DT
    e_loss = np.sum(aux[:, L.O_PLOSS]) * DT
    w_mag = 0.75 * (p[L.P_LD] * act[0, L.A_ID] ** 2 + p[L.P_LQ] * act[0, L.A_IQ] ** 2)
    assert np.all(aux[:, L.O_MODE] == L.INV_RUN)
    assert np.min(torque * rates) < -100.0, "the rocker back-drives the motor"
    turnover = np.sum(np.abs(aux[:, L.O_PELEC])) * DT + np.sum(np.abs(torque * rates)) * DT + e_loss
    assert abs(e_el - e_mech - e_loss - w_mag) <= 0.01 * turnover


@pytest.mark.parametrize("mode", [L.INV_RUN, L.INV_SHORT, L.INV_OPEN])
def test_currents_are_stable_at_every_rocker_speed(p, mode):
    """0-60 rad/s of rocker (the forward-Euler currents gave 3.5e8 N m at 25 rad/s):
    the torque stays inside what the machine can physically give, twice the short
    circuit's peak (its transient from zero current) or the rating."""
    peak_sc = p[L.P_GEAR] * 1.5 * p[L.P_POLES] * p[L.P_FLUX] ** 2 / (2 * p[L.P_LD])
    bound = max(2.0 * peak_sc, 1.05 * p[L.C_TPEAK])
    for rate in np.arange(0.0, 61.0, 5.0):
        torque, _, _, act = _hold(p, 273.0, rate, 0.1, mode=mode)
        assert np.all(np.isfinite(torque)) and np.max(np.abs(torque)) <= bound, rate
        assert abs(act[0, L.A_ID]) <= 2.0 * p[L.P_FLUX] / p[L.P_LD]


def test_delivered_torque_never_exceeds_the_rating_under_control_while_back_driven(p):
    """Back-driven at up to 60 rad/s either way, with either command: whenever the
    inverter is controlling the machine the delivered LSS torque is at most 1.05 x
    the rating; beyond control the over-current trip hands it to the fail-safe."""
    rating = p[L.C_TPEAK]
    worst = 0.0
    for amplitude in (4.0, 8.0, 20.0, 60.0):
        for command in (273.0, -273.0):
            torque, _, aux, _ = _hold(p, command, lambda t: amplitude * math.sin(2 * math.pi * 2.0 * t), 0.5)
            controlled = aux[:, L.O_MODE] == L.INV_RUN
            worst = max(worst, float(np.max(np.abs(torque[controlled]), initial=0.0)))
    assert worst <= 1.05 * rating


def test_a_divergence_keeps_the_last_good_state_and_the_run_before_it(pals, monkeypatch):
    """The compiled integrator checks every plant step: the state and time are
    the last good step's, and ``simulate``'s DivergenceError carries the run up
    to it (its rows and events), marked with the time it diverged."""
    from plant_sim.errors import DivergenceError
    from plant_sim.scenarios.manoeuvres import get_manoeuvre
    from plant_sim import sim as sim_module
    from plant_sim.sim import simulate
    from plant_sim.vehicle.model import physical
    from plant_sim.vehicle.plant import Plant

    plant = Plant(pals)
    plant.p[L.P_IXX] = 0.0             # a broken parameter vector: no roll inertia
    plant.p[L.P_HPHI] = 0.0
    plant.x[L.PHI] = 0.01
    with pytest.raises(DivergenceError) as exc:
        plant.step(1000)
    assert plant.t < 1.0 and plant.t == pytest.approx(exc.value.t)
    assert physical(plant.x, plant.act)

    real = sim_module._period                  # the batch loop's compiled period: it advances the plant

    def diverging_at_half_a_second(x, *args):
        ok, rolled, done, *obs = real(x, *args)
        return (ok, rolled, done - 1 if x[L.X] > 0.5 * 27.0 else done, *obs)     # ~0.5 s at 27 m/s
    monkeypatch.setattr(sim_module, "_period", diverging_at_half_a_second)
    with pytest.raises(DivergenceError) as exc:
        simulate(pals, get_manoeuvre("step-steer"))
    r = exc.value.result
    assert r is not None and r.t[-1] == pytest.approx(exc.value.t, abs=0.01)
    assert r.meta["diverged_at"] == exc.value.t and not r.rolled_over


@pytest.mark.parametrize("rocker_rate", [2.0, 5.0, 5.3, 5.4, 6.0, 10.0, 30.0, 60.0, -8.0])
def test_open_circuit_conducts_only_above_the_link(p, rocker_rate):
    """Switches off: no torque while the line-to-line back-EMF is below V_dc
    (sqrt(3) w_e psi < V_dc, 5.25 rad/s of rocker here); above it the diode
    bridge brakes the rotor as an uncontrolled generator, on its steady state,
    bounded by the short circuit's peak (the link acts as a series resistance,
    and no resistance brakes more than R = w_e L)."""
    from plant_sim.vehicle.actuator import open_circuit_torque
    torque, _, _, _ = _hold(p, 0.0, rocker_rate, 0.1, mode=L.INV_OPEN)
    w_e = p[L.P_POLES] * p[L.P_GEAR] * rocker_rate
    expected = open_circuit_torque(p, rocker_rate)
    if math.sqrt(3.0) * abs(w_e) * p[L.P_FLUX] < p[L.P_VDC]:
        assert torque[-1] == 0.0 and expected == 0.0
    else:
        assert expected * rocker_rate < 0.0
        peak_sc = p[L.P_GEAR] * 1.5 * p[L.P_POLES] * p[L.P_FLUX] ** 2 / (2 * p[L.P_LD])
        assert abs(expected) <= peak_sc
        assert torque[-1] == pytest.approx(expected, rel=2e-3)


@pytest.mark.slow
def test_the_fishhook_beyond_the_drive_stays_within_the_rating_under_control(pals):
    """The 55 mph fishhook back-drives the rockers past what the drive can hold
    (the corners trip to the active short circuit and restart): under control
    the delivered torque stays within 1.05 x the rating (it was 460 N m with the
    forward-Euler currents), beyond it the short circuit's own torque."""
    from plant_sim.scenarios.manoeuvres import get_manoeuvre
    from plant_sim.sim import simulate
    from plant_sim.controllers import make_controller
    from plant_sim.study.summary import actuator_use

    r = simulate(pals, get_manoeuvre("fishhook", mes_mph=55), controller=make_controller("FF_PID"))
    use = actuator_use(r)
    assert use["torque_peak_controlled_nm"] <= 1.05 * pals.front.lss_torque_peak
    assert use["fail_safe_corners"], "the drive tripped at least once"
    assert use["backdrive_energy_j"] > 0.0
