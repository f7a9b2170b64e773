"""Sensor models: conventions, noise seeding, filter and delay."""

import math

import numpy as np
import pytest

from plant_sim import layout as L
from plant_sim.manoeuvres import StepSteer
from plant_sim.plant import Plant
from plant_sim.sensors import SensorModel, body_rates, specific_force
from plant_sim.sim import simulate


def test_specific_force_conventions():
    assert specific_force(0.0, 0.0, 0.0, 0.0, 0.0) == pytest.approx((0.0, 0.0, 9.81))
    # rolled right side down by 10 deg at rest: gravity appears on +y (left) axis
    fx, fy, fz = specific_force(0.0, 0.0, 0.0, math.radians(10), 0.0)
    assert fy == pytest.approx(9.81 * math.sin(math.radians(10)))
    # nose up by 5 deg at rest: the x axis tilts up and reads +g sin(pitch)
    fx, fy, fz = specific_force(0.0, 0.0, 0.0, 0.0, math.radians(5))
    assert fx == pytest.approx(9.81 * math.sin(math.radians(5)))
    # pure braking, level: -x
    assert specific_force(-5.0, 0.0, 0.0, 0.0, 0.0)[0] == pytest.approx(-5.0)


def test_body_rates_level():
    assert body_rates(0.0, 0.0, 0.1, 0.2, 0.3) == pytest.approx((0.1, 0.2, 0.3))


def test_noise_free_sensors_read_truth_at_rest(pals):
    plant = Plant(pals)
    m = SensorModel(pals.sensors, 2e-3, enabled=False).sample(plant, 0.0, 0.0, 0.0)
    assert m.accel_z == pytest.approx(9.81)
    assert m.roll == m.pitch == 0.0
    assert m.height_fl == pytest.approx(0.0, abs=1e-9)


def test_noise_is_seeded_and_bounded(pals):
    plant = Plant(pals)
    a = [SensorModel(pals.sensors, 2e-3, seed=3).sample(plant, 0.0, 0.0, 0.0) for _ in range(2)]
    b = SensorModel(pals.sensors, 2e-3, seed=4).sample(plant, 0.0, 0.0, 0.0)
    assert a[0] == a[1]
    assert a[0] != b
    s = SensorModel(pals.sensors, 2e-3, seed=5)
    az = np.array([s.sample(plant, 0.0, 0.0, 0.0).accel_z for _ in range(2000)])
    assert abs(az.mean() - 9.81) < 5 * pals.sensors.accel_bias
    assert 0.0 < az.std() < pals.sensors.accel_noise


class Recorder:
    def __init__(self):
        self.samples = []

    def update(self, m, t):
        self.samples.append((t, m))
        return (0.0, 0.0, 0.0, 0.0)


def test_measurements_lag_the_truth(pals):
    """The IMU's output filter and transport delay make its ay lag the noise-free,
    undelayed reading of the same run by about delay + filter time constant."""
    runs = {}
    for enabled in (True, False):
        rec = Recorder()
        simulate(pals, StepSteer(), controller=rec, seed=1, sensors=enabled)
        runs[enabled] = (np.array([s[0] for s in rec.samples]),
                         np.array([s[1].accel_y for s in rec.samples]),
                         np.array([s[1].steering_wheel_angle for s in rec.samples]))
    t, ay_meas, steer = runs[True]
    _, ay_true, _ = runs[False]
    half = 0.5 * ay_true[-1]
    lag = t[np.argmax(ay_meas > half)] - t[np.argmax(ay_true > half)]
    expected = pals.sensors.imu_delay + 1 / (2 * np.pi * pals.sensors.imu_filter_cutoff)
    assert lag == pytest.approx(expected, abs=0.003)
    assert np.max(steer) == pytest.approx(math.radians(48.6), abs=math.radians(0.2))
