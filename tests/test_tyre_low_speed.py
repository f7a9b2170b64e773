"""Tyres at low speed: Pacejka's low-speed damping (Tyre and Vehicle Dynamics,
3rd ed., s7.2, faded out at the tyre file's VXLOW) and the signs when rolling
backwards. Without the damping the relaxed slips are undamped springs at
standstill: a car that stops keeps ringing on its tyres."""

import math

import numpy as np
import pytest

from plant_sim.vehicle import layout as L
from plant_sim.vehicle.model import rhs
from plant_sim.vehicle.params import load_vehicle
from plant_sim.vehicle.plant import Plant, pack, static_state
from plant_sim.vehicle.tyre import pneumatic_trail

DT = 1e-3


def _release(vx, vy, brake, seconds=6.0):
    """The passive car released at ``vx``, ``vy`` [m/s] (wheels rolling with vx),
    brake pedal held at ``brake``: time [s] and the state per step."""
    plant = Plant(load_vehicle("passive"), dt=DT)
    plant.x[L.VX] = vx
    plant.x[L.VY] = vy
    for i in range(4):
        plant.x[L.OMEGA + i] = vx / plant.p[L.C_RW + i]
    plant.set_inputs(0.0, 0.0, brake)
    n = int(round(seconds / DT))
    states = np.empty((n, L.N_STATE))
    for k in range(n):
        plant.step(1)
        states[k] = plant.x
    return np.arange(1, n + 1) * DT, states


def _spin_ringing(t, states, t0, t1, window=50):
    """Worst wheel's RMS of its spin less its 50 ms running mean over [t0, t1]
    [rad/s]: the wheel-spin oscillation without the wheel's slow roll-down."""
    m = (t >= t0) & (t <= t1)
    worst = 0.0
    for i in range(4):
        w = states[:, L.OMEGA + i]
        ringing = (w - np.convolve(w, np.ones(window) / window, mode="same"))[m][window:-window]
        worst = max(worst, float(np.sqrt(np.mean(ringing**2))))
    return worst


@pytest.mark.parametrize("vx,brake", [(0.0, 0.0), (-0.5, 0.2)], ids=["standing", "rolling-backwards"])
def test_car_released_sideways_comes_to_rest_without_ringing(vx, brake):
    """Released sideways at 0.5 m/s (standing, or rolling backwards at 0.5 m/s on
    a light brake): the wheel-spin oscillation dies out and the sideways motion
    decays. Measured with the damping (without it, today's model): wheel-spin
    ringing at 5-6 s 1.5e-6 rad/s (2.3e-4 standing, 2.0e-5 backwards), its decay
    from the first 0.5 s 140x / 1700x (4.4x / 210x); |v_y| peak at 1-2 s 0.044 /
    0.045 m/s (0.17 / 0.16), at 5-6 s 2.4 mm/s (8.3 / 8.0). What remains of the
    sideways motion is the body's own roll mode (1.4 Hz, its dampers' zeta 0.08)."""
    t, x = _release(vx, 0.5, brake)
    early, late = _spin_ringing(t, x, 0.0, 0.5), _spin_ringing(t, x, 5.0, 6.0)
    assert late < 5e-6, "the wheels stop ringing on their tyres"
    assert early / late > 50.0, "the wheel-spin oscillation decays"
    vy = np.abs(x[:, L.VY])
    assert vy[(t > 1.0) & (t < 2.0)].max() < 0.08, "the sideways slide stops at once"
    assert vy[t > 5.0].max() < 0.004, "and the car comes to rest sideways"
    if brake:
        assert abs(x[-1, L.VX]) < 1e-3, "the braked car stops rolling"


def _jacobian(vehicle, speed):
    """d rhs / d x [1/s] by central differences at the car rolling straight at ``speed``."""
    p = pack(vehicle)
    x0 = static_state(vehicle, p, speed)
    u, t_lss, aux = np.zeros(L.N_INPUT), np.zeros(4), np.zeros(L.N_AUX)
    jac = np.empty((L.N_STATE, L.N_STATE))
    fp, fm = np.empty(L.N_STATE), np.empty(L.N_STATE)
    for j in range(L.N_STATE):
        h = 1e-7 * max(1.0, abs(x0[j]))
        xp, xm = x0.copy(), x0.copy()
        xp[j] += h
        xm[j] -= h
        rhs(xp, u, t_lss, p, fp, aux)
        rhs(xm, u, t_lss, p, fm, aux)
        jac[:, j] = (fp - fm) / (2.0 * h)
    return jac


def _wheel_spin_damping(vehicle, speed):
    """Lowest damping ratio of the wheel-spin modes (the wheel inertia on the
    tyre's longitudinal stiffness, ~46 Hz: eigenvectors in wheel spin and slip)."""
    w, vec = np.linalg.eig(_jacobian(vehicle, speed))
    spin = list(range(L.OMEGA, L.OMEGA + 4)) + list(range(L.KAPPA, L.KAPPA + 4))
    zetas = []
    for k in range(len(w)):
        v = np.abs(vec[:, k]) / np.linalg.norm(vec[:, k])
        if w[k].imag > 2 * math.pi * 20.0 and np.sum(v[spin] ** 2) > 0.99:
            zetas.append(-w[k].real / abs(w[k]))
    assert len(zetas) == 4
    return min(zetas)


def test_wheel_spin_mode_is_damped_at_low_speed(passive):
    """At 0.85 m/s the wheel-spin modes had zeta 0.015 (the relaxation's |V_x| /
    sigma alone); the low-speed damping lifts it to 0.067 (0.49 at 0.5 m/s, 0.97
    at standstill), fading to the undamped model's value above VXLOW (1 m/s)."""
    assert _wheel_spin_damping(passive, 0.85) > 0.06
    undamped = load_vehicle("passive", overrides={"tyre.low_speed_damping": 0.0})
    assert _wheel_spin_damping(undamped, 0.85) < 0.02
    assert _wheel_spin_damping(passive, 1.5) == pytest.approx(_wheel_spin_damping(undamped, 1.5), rel=1e-3)


def test_pneumatic_trail_reverses_rolling_backwards(passive):
    p = pack(passive)
    fz = passive.tyre.nominal_load
    for alpha in (0.0, 0.02, 0.1):
        forward = pneumatic_trail(p, alpha, fz, 5.0)
        assert forward > 0.0
        assert pneumatic_trail(p, alpha, fz, -5.0) == pytest.approx(-forward, rel=1e-4)
    assert pneumatic_trail(p, 0.02, fz, 0.0) == 0.0


def _front_compliance_steer(vehicle, vx, vy):
    """Mean front road-wheel angle [rad] with the steering wheel straight, the car
    sliding at ``vx``, ``vy`` [m/s] with its slips at their kinematic values."""
    p = pack(vehicle)
    x = static_state(vehicle, p, 0.0)
    x[L.VX], x[L.VY] = vx, vy
    for i in range(4):
        x[L.OMEGA + i] = vx / p[L.C_RW + i]
        x[L.ALPHA + i] = -vy / abs(vx)
    dx, aux = np.empty(L.N_STATE), np.zeros(L.N_AUX)
    rhs(x, np.zeros(L.N_INPUT), np.zeros(4), p, dx, aux)
    assert np.all(aux[L.O_FY:L.O_FY + 4] * vy < 0.0), "the lateral forces oppose the slide either way"
    return aux[L.O_DELTA]


def test_aligning_moment_reverses_rolling_backwards(passive):
    """The aligning moment twists the compliant steering: forwards the pneumatic
    trail adds to the caster trail, backwards it subtracts (this tyre's 25.6 mm
    against the 25 mm caster trail: the front wheels hardly steer)."""
    forward = _front_compliance_steer(passive, 5.0, 0.1)
    backward = _front_compliance_steer(passive, -5.0, 0.1)
    tp, tm = passive.tyre.trail_nominal, passive.steering.caster_trail
    assert forward > 0.0, "the side force, behind the steering axis, turns the wheels towards the slide"
    assert backward / forward == pytest.approx((tm - tp) / (tm + tp), abs=0.02)


def test_the_braked_car_stands_still_at_the_plant_step():
    """Full brake from 3 m/s at the shipped plant step: the car stops and stays.
    Measured: |v_x| 5e-5 m/s at 4 s, 2.0 mm moved in the last 2 s (at a 2 ms
    step, before it was refused: 0.13 m/s and 0.25 m, the wheels limit-cycling
    at 0.75 rad/s: RK4 beyond its stability limit on the braked wheel,
    ``plant.PLANT_DT``)."""
    from plant_sim.vehicle.plant import PLANT_DT
    assert PLANT_DT <= 1e-3
    plant = Plant(load_vehicle("passive"))
    assert plant.dt == PLANT_DT
    plant.x[L.VX] = 3.0
    for i in range(4):
        plant.x[L.OMEGA + i] = 3.0 / plant.p[L.C_RW + i]
    plant.set_inputs(0.0, 0.0, 1.0)
    half = int(round(2.0 / plant.dt))
    plant.step(half)
    x_mid = plant.x[L.X]
    plant.step(half)
    assert abs(plant.x[L.VX]) < 1e-3, "the braked car has stopped"
    assert abs(plant.x[L.X] - x_mid) < 0.01, "and does not creep"


@pytest.mark.parametrize("dt", [2e-3, 1.5e-3, 1e-6])
def test_a_plant_step_outside_its_range_is_refused_naming_the_field(dt):
    from plant_sim.errors import InputError
    with pytest.raises(InputError, match=r"^dt: plant step .* outside \[1e-05, 0\.001\] s"):
        Plant(load_vehicle("passive"), dt=dt)


def test_every_runner_defaults_to_the_plant_step():
    """The batch simulator and the bench node take the plant's own step (no
    second default that could drift above 1 ms)."""
    import inspect

    from plant_sim.bench.node import PlantNode
    from plant_sim.sim import simulate
    from plant_sim.vehicle.plant import PLANT_DT
    for runner in (simulate, PlantNode, Plant):
        assert inspect.signature(runner).parameters["dt"].default == PLANT_DT, runner
