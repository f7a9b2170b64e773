"""Sensor models: conventions, noise seeding, filter and delay."""

import math

import numpy as np
import pytest

from plant_sim.scenarios.manoeuvres import StepSteer
from plant_sim.vehicle.plant import Plant
from plant_sim.vehicle.sensors import SensorModel, body_rates, specific_force
from plant_sim.sim import MeasurementLog, simulate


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


def _lag_samples(x, y, lo=200, hi=1500, max_lag=12):
    """Integer shift k minimising the squared difference of x[k:] and y[:-k]."""
    return min(range(max_lag), key=lambda k: float(np.sum((x[lo + k:hi] - y[lo:hi - k]) ** 2)))


def test_measurements_lag_the_truth(pals):
    """The output filters and transport delays make the IMU's ay and the AHRS roll
    lag the noise-free, undelayed readings of the same run by delay + the discrete
    first-order filter's ramp lag (1 - a) / a samples."""
    runs = {}
    for enabled in (True, False):
        rec = MeasurementLog()
        simulate(pals, StepSteer(angle=math.radians(20)), controller=rec, seed=1, sensors=enabled)
        runs[enabled] = rec.samples
    dt = 2e-3
    s = pals.sensors
    for field, cutoff, delay in (("accel_y", s.imu_filter_cutoff, s.imu_delay),
                                 ("roll", s.attitude_filter_cutoff, s.attitude_delay)):
        x = np.array([getattr(m, field) for _, m in runs[True]])
        y = np.array([getattr(m, field) for _, m in runs[False]])
        a = 1 - np.exp(-2 * np.pi * cutoff * dt)
        expected = round(delay / dt) + (1 - a) / a
        assert _lag_samples(x, y) == pytest.approx(expected, abs=1.0), field
    steer = np.array([m.steering_wheel_angle for _, m in runs[True]])
    assert np.mean(steer[-200:]) == pytest.approx(math.radians(20), abs=math.radians(0.02))


def test_sample_is_the_reference_chain_across_noise_blocks(pals):
    """Each sample is truth + bias + noise * the next standard normal of the
    seed's one stream (after the bias draws), filtered and delayed, written out
    here in plain numpy over more than two noise blocks (the block refills) with
    a moving steering wheel and plant; equal to the last bit."""
    from plant_sim.vehicle import sensors as S

    dt, seed, n = 2e-3, 11, 2 * S.SensorModel._BLOCK + 50
    plant = Plant(pals, speed=15.0)
    model = S.SensorModel(pals.sensors, dt, seed)
    rng = np.random.default_rng(seed)
    for _ in range(np.count_nonzero(model.bias)):    # normal(0, b) takes one standard normal
        rng.standard_normal()
    draws = rng.standard_normal((n, S.N_CHANNELS))
    m = model._m
    bias, noise, alpha, delay = m[S.R_BIAS].copy(), m[S.R_NOISE].copy(), m[S.R_ALPHA].copy(), m[S.R_DELAY].astype(int)
    depth = int(delay.max()) + 1
    y, ring, filtered, prev = np.zeros(S.N_CHANNELS), None, None, None
    for k in range(n):
        steer, throttle = 0.2 * math.sin(0.01 * k), 0.3 if k % 40 < 20 else 0.0
        plant.set_inputs(steer, throttle, 0.0, (20.0, -20.0, 10.0, -10.0))
        rate = 0.0 if prev is None else (steer - prev) / dt
        prev = steer
        S._truth(plant.x, plant.aux, plant.p, steer, rate, throttle, 0.0, y)
        if filtered is None:
            filtered = y + bias
            ring = np.tile(filtered, (depth, 1))
        filtered += alpha * (y + bias + noise * draws[k] - filtered)
        ring[k % depth] = filtered
        expected = ring[(k - delay) % depth, np.arange(S.N_CHANNELS)]
        assert np.array_equal(model.sample_vector(plant, steer, throttle, 0.0), expected), k
        plant.step(2)
