"""The Kalman acceleration estimator: accuracy and lead against the plant's
truth, health, and its plumbing into the controller and the supervisor."""

import math

import numpy as np
import pytest

from palsctl.config import parse
from palsctl.control.controller import Controller, LawInputs, TorqueLimits
from palsctl.control.gate import GatedLaw
from palsctl.control.feedforward import default_calibration_path, load_calibration
from palsctl.control.inputs import kinematic_accelerations
from palsctl.estimation.kalman import AccelerationKF, from_calibration
from palsctl.safety import Fault, State
from helpers import measurements
from kalman_oracle import on_filterpy

CAL = load_calibration(default_calibration_path(), "pals-suv")


def test_converges_to_the_measured_steady_state():
    kf = from_calibration(CAL)
    m = measurements(accel_y=4.0, yaw_rate=4.0 / 27.0, vehicle_speed=27.0,
                     steering_wheel_angle=math.radians(20.0))
    for k in range(2000):
        ax, ay = kf.update(m, k * 0.002)
    assert ay == pytest.approx(4.0, abs=0.05)
    assert ax == pytest.approx(0.0, abs=0.05)
    assert kf.healthy


def _first_crossing(t, y, level):
    k = int(np.argmax(y >= level))
    return t[k - 1] + (t[k] - t[k - 1]) * (level - y[k - 1]) / (y[k] - y[k - 1])


@pytest.fixture(scope="module")
def step_steer():
    """A closed-loop FF-PID-non step steer on the plant, with every measurement
    the controller saw (bus-like: noisy, biased, filtered, delayed)."""
    from plant_sim.scenarios.manoeuvres import StepSteer
    from plant_sim.vehicle.params import load_vehicle
    from plant_sim.sim import MeasurementLog, simulate

    rec = MeasurementLog(GatedLaw(Controller("FF_PID", CAL), TorqueLimits((273.0,) * 4)))
    r = simulate(load_vehicle("pals"), StepSteer(hold=1.5), controller=rec, seed=2)
    return r, rec.samples


def test_beats_the_raw_imu_and_leads_it_in_the_step_steer(step_steer):
    r, samples = step_steer
    t = np.array([s[0] for s in samples])
    truth = r["ay"][:len(t)]
    kf = from_calibration(CAL)
    est = np.array([kf.update(m, tt)[1] for tt, m in samples])
    imu = np.array([kinematic_accelerations(m)[1] for _, m in samples])
    after = t > 0.5
    rmse_kf = np.sqrt(np.mean((est[after] - truth[after]) ** 2))
    rmse_imu = np.sqrt(np.mean((imu[after] - truth[after]) ** 2))
    assert rmse_kf < 0.95 * rmse_imu
    half = 0.5 * truth.max()
    lead = _first_crossing(t, imu, half) - _first_crossing(t, est, half)
    assert lead > 0.003                       # [s]: the IMU's own lag is ~6 ms
    assert kf.healthy


@pytest.fixture(scope="module")
def replays(step_steer):
    """What the controller saw in closed-loop FF-PID-non runs: the step steer, the
    50 mph fishhook (tyres at their limit, a wheel lifts) and straight-line
    acceleration and braking (the speed changes: the model is re-discretised)."""
    from plant_sim.scenarios.manoeuvres import AccelerationBraking, make_fishhook
    from plant_sim.vehicle.params import load_vehicle
    from plant_sim.sim import MeasurementLog, simulate

    runs = {"step steer": step_steer[1]}
    for name, man in (("fishhook 50 mph", make_fishhook(50)), ("acceleration-braking", AccelerationBraking())):
        rec = MeasurementLog(GatedLaw(Controller("FF_PID", CAL), TorqueLimits((273.0,) * 4)))
        simulate(load_vehicle("pals"), man, controller=rec, seed=3)
        runs[name] = rec.samples
    return runs


def _trace(kf, samples):
    """Per cycle: the estimate, the smoothed NIS, health, the state and the covariance."""
    rows = []
    for t, m in samples:
        ax, ay = kf.update(m, t)
        rows.append(np.concatenate(([ax, ay, kf.nis, kf.healthy], kf.x, kf.P.ravel())))
    return np.array(rows)


@pytest.mark.parametrize("compiled", [False, True], ids=["daemon", "batch"])
def test_the_filter_matches_filterpy_over_closed_loop_replays(replays, compiled):
    """The kernels as the daemon and the batch run them here (the Cython
    extension where built; else interpreted, and numba for the batch)."""
    for name, samples in replays.items():
        oracle = on_filterpy(from_calibration(CAL))
        ref = _trace(oracle, samples)
        got = _trace(from_calibration(CAL, compiled=compiled), samples)
        assert np.isfinite(ref).all() and ref[:, 3].all(), name          # healthy throughout: no reset to hide in
        assert np.abs(got[:, :2] - ref[:, :2]).max() < 1e-9, name        # ax, ay [m/s^2]
        scale = np.abs(ref).max(axis=0) + 1e-12
        assert (np.abs(got - ref) / scale).max() < 1e-9, name            # NIS, state, covariance


def test_an_accelerometer_jump_nothing_else_confirms_makes_it_unhealthy():
    kf = from_calibration(CAL)
    straight = measurements(vehicle_speed=25.0)
    for k in range(500):
        kf.update(straight, k * 0.002)
    assert kf.healthy
    jumped = straight._replace(accel_y=6.0)            # no steering, no yaw rate
    for k in range(500, 525):                          # 50 ms
        kf.update(jumped, k * 0.002)
    assert not kf.healthy


def test_divergence_resets_reports_unhealthy_and_settles_again():
    kf = from_calibration(CAL)
    m = measurements(vehicle_speed=25.0)
    kf.update(m, 0.0)
    kf.P[:] = np.nan                               # numerical blow-up
    assert all(math.isnan(a) for a in kf.update(m, 0.002))
    assert not kf.healthy
    t = 0.002
    while not kf.healthy and t < 1.0:
        t += 0.002
        ax, ay = kf.update(m, t)
    assert kf.healthy and t >= kf.settle_time and math.isfinite(ay)


def test_a_nan_estimate_adds_no_feedforward():
    c = Controller("FF_PID", CAL)
    out = c.update(LawInputs(measurements(vehicle_speed=25.0), (math.nan, math.nan)), 0.002)
    assert out.ff == (0.0,) * 4 and all(math.isfinite(x) for x in out.total)


def test_an_unhealthy_estimator_degrades_feedforward_to_pid():
    from test_supervisor import health, supervisor
    sup = supervisor("FF_PID", recovery_cycles=2)
    ok = health()
    for k in range(3):
        d = sup.step(k * 0.002, 0.002, ok, True)
    assert d.state == State.ACTIVE and d.mode == "FF_PID"
    d = sup.step(0.008, 0.002, ok, True, estimator_ok=False)
    assert d.state == State.DEGRADED and d.mode == "PID" and Fault.ESTIMATOR in d.faults
    assert any("ESTIMATOR" in e.message for e in d.events)
    d = sup.step(0.010, 0.002, ok, True)          # up a rung only after recovery_cycles of health
    assert d.state == State.DEGRADED and d.mode == "PID"
    d = sup.step(0.012, 0.002, ok, True)
    assert d.state == State.ACTIVE and d.mode == "FF_PID"


def test_kalman_source_runs_in_the_node_every_cycle():
    """The node's FF_PID controller takes its accelerations from the shared
    Kalman filter, which runs once per cycle in every mode and state (so a switch
    to a feedforward mode finds it converged)."""
    import can
    from palsctl.telemetry.sink import NullSink
    from helpers import ScriptedPlant, make_node
    cfg = parse({"control": {"mode": "FF_PID", "accel_source": "kalman"}, "bus": {"channel": "kf"},
                 "safety": {"recovery_cycles": 25}})
    a, b = can.Bus(interface="virtual", channel="kf"), can.Bus(interface="virtual", channel="kf")
    try:
        node = make_node(cfg, a, NullSink(), CAL)
        kf = node.step.estimator
        assert isinstance(kf, AccelerationKF) and node.step.laws["FF_PID"].estimator is kf
        calls = []                  # the filter's own clock after each cycle (the step's kernel runs it in C)
        plant = ScriptedPlant(b)
        m = measurements(steering_wheel_angle=math.radians(25.0), vehicle_speed=27.0, accel_y=4.0,
                         yaw_rate=4.0 / 27.0)
        for k in range(300):
            requests = ()
            if k == 200:
                ay_ff = node.step.output.ay
                requests = (("PID", "test"),)                        # the filter keeps running under PID
            plant.send(m)
            node.drain(k * 0.002)
            node.cycle(k * 0.002, 0.002, requests=requests)
            calls.append(kf.t_last)
    finally:
        a.shutdown()
        b.shutdown()
    assert calls == [k * 0.002 for k in range(300)], "once per cycle, with the cycle's time, in every mode"
    assert node.decision.mode == "PID" and node.decision.state == State.ACTIVE
    assert ay_ff == pytest.approx(kf.update(m, 0.4)[1], abs=0.3), "the feedforward used its estimate"
