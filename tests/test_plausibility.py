"""Plausibility in time (issue 18 item 2): a received value that moved further
from the last accepted one than a real signal can (the contract's physical
rate bounds times the frames passed) is rejected and counted like an
out-of-range one; the plant's own hard manoeuvres are never rejected; and no
single frame that passes E2E moves the command by more than one rate step."""

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from helpers import CODEC, CONTRACT
from palsctl.bus.receive import FrameResult, Receiver, RxLimits, Transmitter
from palsctl.config import parse
from palsctl.contract import MAX_RATE
from palsctl.runtime.batch import BatchController
from test_daemon_node import CAL, DT, Rig, _rolled

CAR = _rolled(0.0, vehicle_speed=27.0)    # straight ahead: the torque near zero, free to move either way
STEP = 10000.0 * DT                     # one rate step [N m]: the shipped limits.rate_nm_per_s x the period


def _attitude_rx():
    rx = Receiver(CODEC, ("IMU_Attitude",), RxLimits(), CONTRACT.ranges, CONTRACT.steps)
    return rx, Transmitter(CODEC), CODEC.spec("IMU_Attitude").frame_id


def test_a_frame_beyond_the_rate_bound_is_rejected_and_counted_as_a_range_error():
    """0.6 deg per 2 ms frame (300 deg/s): 0.5 deg passes, 2 deg is rejected; the
    next frame is judged against the last accepted value over the frames since
    (two: 1.2 deg); a wrong sequence drops the reference."""
    rx, tx, fid = _attitude_rx()
    assert CONTRACT.steps["IMU_Attitude"]["Roll"] == pytest.approx(0.6)

    def send(roll, t, counter=None):
        values = {"Roll": roll, "Pitch": 0.0}
        data = tx.payload("IMU_Attitude", values) if counter is None else \
            CODEC.encode("IMU_Attitude", values, counter)
        return rx.on_frame(fid, data, t)

    assert send(0.0, 0.000) == FrameResult.ACCEPTED
    assert send(0.5, 0.002) == FrameResult.ACCEPTED
    assert send(2.0, 0.004) == FrameResult.IMPLAUSIBLE_CHANGE
    st_ = rx.states["IMU_Attitude"]
    assert st_.range_errors == 1 and st_.change_errors == 1 and rx.values("IMU_Attitude")["Roll"] == pytest.approx(0.5)
    assert send(1.6, 0.006) == FrameResult.ACCEPTED        # 1.1 deg over two frames
    assert send(-1.6, 0.008, counter=(tx._counters["IMU_Attitude"] + 7) % 15) == FrameResult.WRONG_SEQUENCE
    assert send(20.0, 0.010, counter=(tx._counters["IMU_Attitude"] + 8) % 15) == FrameResult.ACCEPTED


def test_the_reference_goes_with_staleness():
    rx, tx, fid = _attitude_rx()
    rx.on_frame(fid, tx.payload("IMU_Attitude", {"Roll": 0.0, "Pitch": 0.0}), 0.0)
    assert rx.on_frame(fid, tx.payload("IMU_Attitude", {"Roll": 10.0, "Pitch": 0.0}), 0.1) == FrameResult.ACCEPTED


class _Recorder:
    """Drives the plant with ``inner``'s torques (None: the passive car's zero)
    while a BatchController receives every sensor frame (its receive states
    count the rejections)."""

    def __init__(self, inner):
        self.inner = inner
        self.watch = inner if inner is not None else BatchController(mode="PID")

    def update(self, m, t):
        q = self.watch.update(m, t)
        return q if self.inner is not None else (0.0,) * 4


@pytest.mark.slow
@pytest.mark.parametrize("car", ["pals", "passive"])
@pytest.mark.parametrize("manoeuvre", ["fishhook-55", "fishhook-45", "step-steer"])
def test_the_plants_hard_manoeuvres_are_never_rejected(car, manoeuvre):
    """The fishhook at 45 and 55 mph (the passive car to two-wheel lift) and the
    ISO step steer, sensors on, through the BatchController: no frame rejected
    by the rate bounds, none out of range."""
    from plant_sim.scenarios.manoeuvres import StepSteer, make_fishhook
    from plant_sim.sim import simulate
    from plant_sim.vehicle.params import load_vehicle
    man = StepSteer() if manoeuvre == "step-steer" else make_fishhook(float(manoeuvre.split("-")[1]))
    rec = _Recorder(BatchController(mode="FF_PID") if car == "pals" else None)
    simulate(load_vehicle(car), man, rec)
    states = rec.watch.reader.rx.states
    assert sum(s.accepted for s in states.values()) > 1000
    assert {n: s.range_errors for n, s in states.items() if s.range_errors} == {}


def _run(perturb=None, k0=300, n=420):
    """FF_PID on the steady turn for ``n`` frames; at frame ``k0`` the inputs
    carry ``perturb`` (field -> SI value) for that one frame."""
    c = BatchController(parse({"control": {"mode": "FF_PID"}, "safety": {"recovery_cycles": 5}}), CAL)
    out = []
    for k in range(n):
        m = CAR._replace(**perturb) if perturb and k == k0 else CAR
        out.append(c.update(m, k * DT))
    return out, c


BASE, _ = _run()
SIGNALS = {f.field: f for f in CONTRACT.inputs if (f.message, f.signal) in MAX_RATE}


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(sorted(SIGNALS)), st.floats(0.0, 1.0), st.integers(0, 4))
def test_no_single_frame_moves_the_command_by_more_than_one_rate_step(field, where, shift):
    """One frame (it stands for one that passed E2E: the batch bus cannot be
    corrupted) carries any value in its accept range of an attitude, an
    acceleration or the steering angle: every frame-to-frame step stays within
    one rate step, and the command never departs from the unperturbed run's by
    more than one rate step (+ 1 N m: what the integrator and the estimator keep
    of a frame at the rate bound). A body rate frame (IMU_Rate) at its bound
    departs by up to two rate steps: the D term's 100 Hz filter spreads the
    kick over the next frames (80 N m without the bound)."""
    s = SIGNALS[field]
    lo, hi = CONTRACT.ranges[s.message][s.signal]
    k0 = 300 + (5 * shift if s.message == "Steering" else shift)      # Steering goes out every 5th frame
    run, c = _run({field: (lo + where * (hi - lo)) * s.factor}, k0)
    steps = [max(abs(a - b) for a, b in zip(q0, q1)) for q0, q1 in zip(run, run[1:])]
    assert max(steps[k0 - 5:]) <= STEP + 1e-9
    departure = max(max(abs(a - b) for a, b in zip(q, p)) for q, p in zip(run, BASE))
    steps = 2 if s.message == "IMU_Rate" else 1
    assert departure <= steps * STEP + 1.0, (field, lo + where * (hi - lo), departure)


def test_the_issue_probe_a_30_degree_roll_frame_every_200_ms():
    """The independent peer's probe, on the bus in lockstep: an E2E-valid
    IMU_Attitude with Roll = 30 deg once every 200 ms (the car at 0 deg)
    moved the command by 78 N m each time; now the frame is rejected (INPUT_RANGE
    on Controller_Status) and the command stays within one rate step of the
    unperturbed run's."""
    runs = []
    for probe in (False, True):
        r = Rig(mode="FF_PID")
        try:
            r.step(CAR, 300)
            for k in range(500):
                if probe and k % 100 == 50:
                    r.plant.override = {"IMU_Attitude": {"Roll": 30.0}}
                r.step(CAR, 1)
                r.plant.override = {}
            runs.append([q for _, q in r.torques()])
            faults = 0
            for v in r.statuses():
                faults |= int(v["Faults"])
            rejected = r.node.rx.states["IMU_Attitude"].change_errors
        finally:
            r.close()
    assert rejected == 5 and faults & CONTRACT.fault_bits["INPUT_RANGE"]
    departure = max(max(abs(a - b) for a, b in zip(q, p)) for q, p in zip(*runs))
    assert departure <= STEP + 1.0, departure


@pytest.mark.parametrize("field, dbc_value, steps", [("roll", 0.59, 1), ("pitch", -0.59, 1), ("accel_y", 0.99, 1), ("accel_x", -0.99, 1),
                                                      ("accel_z", 1.99, 1),
                                                      ("roll_rate", 11.4, 2), ("pitch_rate", -11.4, 2)])
def test_one_frame_just_inside_the_bound(field, dbc_value, steps):
    """A frame just inside its rate bound is accepted and moves the command by
    at most ``steps`` rate steps (the D term spreads a gyro frame over two)."""
    s = SIGNALS[field]
    run, c = _run({field: getattr(CAR, field) + dbc_value * s.factor})      # a change from the car's value
    assert c.reader.rx.states[s.message].range_errors == 0
    departure = max(max(abs(a - b) for a, b in zip(q, p)) for q, p in zip(run, BASE))
    assert departure <= steps * STEP + 1.0, departure
