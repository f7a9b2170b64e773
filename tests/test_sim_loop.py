"""The batch loop's compiled period (``sim._period``: plant inputs, log row,
rollover check, the plant's sub-steps in one call) gives, bit for bit, the
rows of the plain loop it replaced: the plant's own methods one by one
(``Plant.set_inputs``, ``_fill_row``, ``RolloverDetector.check``,
``Plant.step``), kept here as the reference. And the plant step's shortcut --
the rocker rates at a step's start from the kinematics alone -- equals what a
whole ``rhs`` evaluation gives."""

import math

import numpy as np
import pytest

from plant_sim.scenarios.driver import Observation
from plant_sim.scenarios.manoeuvres import make_fishhook
from plant_sim.sim import LOG_CHANNELS, _fill_row, simulate
from plant_sim.vehicle import layout as L
from plant_sim.vehicle.events import RolloverDetector
from plant_sim.vehicle.faults import HEALTHY, ActuatorFault, ActuatorSetup
from plant_sim.vehicle.model import rhs, rocker_rates
from plant_sim.vehicle.params import load_vehicle
from plant_sim.vehicle.plant import Plant, apply_inputs
from plant_sim.vehicle.sensors import SensorModel

PERIOD = 0.002


def reference_rows(vehicle, manoeuvre, controller=None, stop_on_rollover=True, actuators=HEALTHY):
    """The log rows of ``simulate``'s loop written out with the plant's methods
    (defaults: PMSM, 1 ms plant steps, sensors on, seed 0)."""
    n_sub = 2
    plant = Plant(vehicle, 1e-3, "pmsm", speed=manoeuvre.initial_speed, actuators=actuators)
    program = manoeuvre.driver(vehicle, PERIOD)
    sense = SensorModel(vehicle.sensors, PERIOD, 0) if controller else None
    rollover = RolloverDetector(vehicle)
    n = int(math.ceil(manoeuvre.duration / PERIOD)) + 1
    data = np.zeros((n, len(LOG_CHANNELS)))
    x, aux = plant.x, plant.aux
    for k in range(n):
        t = k * PERIOD
        cmd = program.command(t, Observation(x[L.VX], x[L.R], x[L.DPHI], aux[L.O_AY]))
        torque = (0.0, 0.0, 0.0, 0.0)
        if controller is not None:
            torque = tuple(float(v) for v in controller.update(sense.sample(plant, cmd.steer, cmd.throttle,
                                                                            cmd.brake), t))
        plant.set_inputs(cmd.steer, cmd.throttle, cmd.brake, torque)
        _fill_row(data[k], t, x, aux, plant.act, plant.p, plant.u, plant.t_cmd)
        lifted = (aux[L.O_FZ] <= 0 and aux[L.O_FZ + 2] <= 0) or (aux[L.O_FZ + 1] <= 0 and aux[L.O_FZ + 3] <= 0)
        if rollover.check(x[L.PHI], x[L.DPHI], lifted) and stop_on_rollover:
            return data[:k + 1]
        if k == n - 1:
            break
        plant.step(n_sub)
    return data


class RollDamper:
    """A controller of plain arithmetic on the measurements: torque against the
    roll rate and the lateral acceleration, alternating in sign by corner."""

    period = PERIOD

    def update(self, m, t):
        u = 400.0 * m.roll_rate + 15.0 * m.accel_y
        return (u, -u, 0.5 * u, -0.5 * u)


def test_passive_car_rows_are_the_plain_loops():
    passive, man = load_vehicle("passive"), make_fishhook(45)
    assert np.array_equal(simulate(passive, man).data, reference_rows(passive, man))


@pytest.mark.parametrize("stop", [True, False])
def test_rollover_rows_are_the_plain_loops(stop):
    """The high-grip tyre's passive car rolls over in the 40 mph fishhook: the
    run stops at the same row, or (not stopping) goes on identically."""
    grip, man = load_vehicle("passive", tyre="high-grip"), make_fishhook(40, tyre="high-grip")
    r = simulate(grip, man, stop_on_rollover=stop)
    assert r.rolled_over
    assert np.array_equal(r.data, reference_rows(grip, man, stop_on_rollover=stop))


def test_controlled_car_with_actuator_faults_rows_are_the_plain_loops():
    """Sensors, a controller's torques, and faults starting mid-run (a stuck
    corner holds the torque it had at onset, an open one none)."""
    pals, man = load_vehicle("pals"), make_fishhook(45)
    faults = ActuatorSetup(faults=(ActuatorFault("FR", "stuck", start=1.5), ActuatorFault("RL", "open", start=3.0)))
    got = simulate(pals, man, controller=RollDamper(), actuators=faults).data
    ref = reference_rows(pals, man, controller=RollDamper(), actuators=faults)
    assert np.array_equal(got, ref)
    healthy = simulate(pals, man, controller=RollDamper()).data      # the faults took effect at 1.5 s
    before = got[:, 0] <= 1.5
    assert np.array_equal(got[before], healthy[before]) and not np.array_equal(got, healthy)


def test_rocker_rates_equal_the_full_right_hand_sides():
    rng = np.random.default_rng(3)
    plant = Plant(load_vehicle("pals"), speed=25.0)
    x0 = plant.x.copy()
    dx, aux, got = np.zeros(L.N_STATE), np.zeros(L.N_AUX), np.zeros(4)
    for _ in range(200):
        x = x0.copy()
        x[[L.Z, L.VZ, L.PHI, L.DPHI, L.THETA, L.DTHETA]] += rng.normal(0, [0.05, 0.3, 0.1, 0.5, 0.05, 0.3])
        x[L.ZU:L.ZU + 4] += rng.normal(0, 0.03, 4)
        x[L.VZU:L.VZU + 4] += rng.normal(0, 0.5, 4)
        rhs(x, plant.u, rng.normal(0, 200.0, 4), plant.p, dx, aux)
        rocker_rates(plant.p, x, got)
        assert np.array_equal(got, aux[L.O_ROCKER_RATE:L.O_ROCKER_RATE + 4])


@pytest.mark.parametrize("pedal", [-0.0, 0.0, -1e-300, 0.3, 1.0, 1.0 + 1e-15, 7.0, -3.0])
def test_pedals_are_clipped_as_pythons_min_max(pedal):
    u, t_cmd = np.zeros(L.N_INPUT), np.zeros(4)
    assert apply_inputs(u, t_cmd, 0.1, pedal, pedal, 1.0, 2.0, 3.0, 4.0)
    want = min(max(pedal, 0.0), 1.0)
    for got in (u[L.U_THROTTLE], u[L.U_BRAKE]):
        assert got == want and math.copysign(1.0, got) == math.copysign(1.0, want)
    assert list(t_cmd) == [1.0, 2.0, 3.0, 4.0] and u[L.U_STEER] == 0.1


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_plant_inputs_are_refused_unwritten(bad):
    u, t_cmd = np.zeros(L.N_INPUT), np.zeros(4)
    for args in ((bad, 0.1, 0.0, 1.0), (0.1, bad, 0.0, 1.0), (0.1, 0.1, 0.0, bad)):
        steer, throttle, brake, torque = args
        assert not apply_inputs(u, t_cmd, steer, throttle, brake, torque, 0.0, 0.0, 0.0)
        assert not u.any() and not t_cmd.any()
