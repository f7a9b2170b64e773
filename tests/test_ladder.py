"""The degradation ladder, end to end in lockstep: each rung entered by removing
the input it cannot do without, every transition within the rate limit, the
supervisor's latch instead of flapping, loop timing (overruns vs late commands),
CAN error frames, and the virtual anti-roll bar's step steer on the simulated car."""

import math

import can
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from helpers import CONTRACT
from palsctl.config import parse
from palsctl.runtime.batch import BatchController
from palsctl.safety import LADDER, Fault
from test_daemon_node import CAL, DT, Rig, Unhealthy, _rolled

CAR = _rolled(math.radians(1.5), steering_wheel_angle=math.radians(25.0), vehicle_speed=27.0, accel_y=4.0,
              yaw_rate=4.0 / 27.0)      # a steady left turn: attitude, ride heights, IMU and steering agree
MODE = CONTRACT.mode_values
STATE = {name: k for k, name in enumerate(CONTRACT.states)}


def _max_step(rig, since=0.0, late=()):
    """The largest change of the command from one frame to the next, leaving out
    the frames of ``late`` cycles (their time since the last was longer)."""
    q = [(t, q) for t, q in rig.torques() if t >= since]
    return max(max(abs(a - b) for a, b in zip(q0, q1)) for (_, q0), (t, q1) in zip(q, q[1:]) if t not in late)


def _unhealthy_estimator(rig):
    rig.node.step.estimator = Unhealthy(rig.node.step.estimator)


@pytest.mark.parametrize("remove, rung", [
    (("Steering",), "PID"),                  # the feedforward's inputs
    (("IMU_Accel",), "PID"),                 # the estimator's
    ("estimator", "PID"),
    (("Ride_Height",), "PID"),               # beta(s) of the feedforward; the PID needs only attitude
    (("IMU_Rate",), "VIRTUAL_ARB"),          # the PID's
    (("IMU_Attitude",), "VIRTUAL_ARB"),
    (("IMU_Rate", "Ride_Height"), None),     # nothing left: zero
])
def test_each_rung_is_entered_by_removing_its_input_and_left_when_it_returns(remove, rung):
    r = Rig(mode="FF_PID")
    try:
        r.step(CAR, 300)
        assert r.node.decision.mode == "FF_PID" and r.node.decision.state.name == "ACTIVE"
        t_loss = r.k * DT
        estimator = r.node.step.estimator
        if remove == "estimator":
            _unhealthy_estimator(r)
        else:
            r.plant.drop = set(remove)
        r.step(CAR, 60)
        d, status = r.node.decision, r.statuses()[-1]
        if rung is None:
            assert d.state.name == "SAFE" and not any(r.node.torque)
            assert status["State"] == STATE["SAFE"]
        else:
            assert d.state.name == "DEGRADED" and d.mode == rung and d.scale == 1.0
            assert status["State"] == STATE["DEGRADED"] and status["Mode"] == MODE[rung]
            assert min(abs(x) for x in r.node.torque) > 5.0, "a rung that still holds the body"
        r.plant.drop = set()
        r.node.step.estimator = estimator
        r.step(CAR, 150)
        assert r.node.decision.mode == "FF_PID" and r.node.decision.state.name == "ACTIVE"
        assert r.statuses()[-1]["Mode"] == MODE["FF_PID"]
        assert _max_step(r, t_loss - DT) <= r.cfg.limits.rate_nm_per_s * DT + 1e-9
        messages = " | ".join(e.message for e in r.node.events)
        assert ("state DEGRADED -> ACTIVE" if rung else "state SAFE -> ACTIVE") in messages, messages
    finally:
        r.close()


def test_twenty_isolated_overruns_in_a_second_never_leave_active():
    """Each overrun skips one period (the next cycle comes 4 ms after the last):
    the actuators hold a command for 20 ms, so no command is late."""
    r = Rig(mode="FF_PID")
    try:
        r.step(CAR, 300)
        before = r.node.torque
        for _ in range(20):                                  # 20 over 1 s: one every 50 ms
            r.overruns = 1
            r.gap = DT
            r.step(CAR, 25)
            assert r.node.decision.state.name == "ACTIVE"
        assert r.node.torque == pytest.approx(before, abs=1.0)
        assert not any("SAFE" in e.message or "DEGRADED" in e.message for e in r.node.events)
        assert r.node.overruns == 20
    finally:
        r.close()


def test_a_late_command_drops_the_torque_and_repeated_ones_latch_onto_the_virtual_bar():
    """A cycle 22 ms after the last (> 20 ms timeout - 2 ms period) is a late
    command: SAFE. The third within 10 s latches the timing cause: the ladder
    stays on the virtual bar, which later late commands do not drop; a mode
    request re-arms the latch."""
    r = Rig(mode="FF_PID", recovery_cycles=25)
    try:
        r.step(CAR, 300)
        r.gap = 0.016                                        # 18 ms: not late
        r.step(CAR, 5)
        assert r.node.decision.state.name == "ACTIVE"
        late = []
        for trip in range(3):
            r.gap = 0.020                                    # 22 ms
            late.append(r.k * DT)
            r.step(CAR, 1)
            assert Fault.LATE_COMMAND in r.node.decision.faults
            if trip < 2:
                assert r.node.decision.state.name == "SAFE"
                r.step(CAR, 60)
                assert r.node.decision.state.name == "ACTIVE"
        r.step(CAR, 60)
        d = r.node.decision
        assert d.mode == "VIRTUAL_ARB" and d.state.name == "DEGRADED" and Fault.LATCHED in d.faults
        assert r.statuses()[-1]["Faults"] & CONTRACT.fault_bits["LATCHED"]
        assert any("latched out: LATE_COMMAND tripped 3 times" in e.message for e in r.node.events)
        held = r.node.torque
        r.gap = 0.030                                        # beyond the 20 ms timeout: the actuators sit at zero
        late.append(r.k * DT)
        r.step(CAR, 1)
        assert r.node.decision.mode == "VIRTUAL_ARB" and max(map(abs, r.node.torque)) <= 6.0 + 1e-9
        r.step(CAR, 25)             # back from zero at the bar's rung's own rate (3000 N m/s: 6 N m a frame)
        assert r.node.decision.mode == "VIRTUAL_ARB" and r.node.torque == pytest.approx(held, abs=1.0)
        r.reader.port.send("Controller_Mode_Request", {"RequestedMode": MODE["FF_PID"]})
        r.step(CAR, 60)
        assert r.node.decision.mode == "FF_PID" and Fault.LATCHED not in r.node.decision.faults
        rate = r.cfg.limits.rate_nm_per_s
        assert _max_step(r, late=set(late)) <= rate * DT + 1e-9
        first = [q for t, q in r.torques() if any(abs(t - x) < 1e-9 for x in late)]
        assert len(first) == len(late) and max(max(map(abs, q)) for q in first) <= rate * DT + 1e-9, \
            "after a gap beyond the 20 ms command timeout: one rate step from the actuators' zero"
    finally:
        r.close()


def test_a_flapping_imu_latches_onto_the_virtual_bar_instead_of_flapping():
    r = Rig(mode="FF_PID", recovery_cycles=25)
    try:
        r.step(CAR, 300)
        modes = []
        for _ in range(8):                                   # the IMU drops out for 40 ms every 200 ms
            r.plant.drop = {"IMU_Rate"}
            for _ in range(20):
                r.step(CAR)
                modes.append(r.node.decision.mode)
            r.plant.drop = set()
            for _ in range(80):
                r.step(CAR)
                modes.append(r.node.decision.mode)
        drops = sum(a == "FF_PID" and b != "FF_PID" for a, b in zip(modes, modes[1:]))
        assert drops == 3, "three trips, then the latch"
        assert modes[-1] == "VIRTUAL_ARB" and Fault.LATCHED in r.node.decision.faults
        assert _max_step(r) <= r.cfg.limits.rate_nm_per_s * DT + 1e-9
    finally:
        r.close()


def _error_frame(rig, error_class, crtl=0):
    rig.plant.port.bus.send(can.Message(is_error_frame=True, arbitration_id=error_class,
                                        data=bytes([0, crtl, 0, 0, 0, 0, 0, 0])))


def test_can_error_passive_degrades_and_bus_off_is_safe_until_the_controller_restarts():
    """SocketCAN error frames (linux/can/error.h) on the virtual bus: error-passive
    keeps the torque with a warning; bus-off (no frames either way) ramps it out
    until the restart report (restart-ms), then the ladder comes back up; the loop
    telemetry counts both."""
    r = Rig(mode="FF_PID")
    try:
        r.step(CAR, 300)
        _error_frame(r, 0x004, 0x20)                         # CAN_ERR_CRTL, TX passive
        r.step(CAR, 10)
        assert r.node.decision.state.name == "DEGRADED" and min(abs(x) for x in r.node.torque) > 5.0
        assert r.statuses()[-1]["Faults"] & CONTRACT.fault_bits["CAN_ERROR_PASSIVE"]
        _error_frame(r, 0x004, 0x40)                         # back to error-active
        r.step(CAR, 10)
        assert r.node.decision.state.name == "ACTIVE"
        _error_frame(r, 0x040)                               # CAN_ERR_BUSOFF
        t_off = r.k * DT
        r.plant.drop = set(CONTRACT.input_messages) | {"Actuator_Health"}
        r.step(CAR, 30)
        assert r.node.decision.state.name == "SAFE" and not any(r.node.torque)
        assert all(s["Faults"] & CONTRACT.fault_bits["CAN_BUS_OFF"] for s in r.statuses(t_off + 0.01))
        _error_frame(r, 0x100)                               # CAN_ERR_RESTARTED
        r.plant.drop = set()
        r.step(CAR, 100)
        assert r.node.decision.state.name == "ACTIVE"
        assert (r.node.port.error_passive, r.node.port.bus_off, r.node.port.error_frames) == (1, 1, 4)
        loop = [p for k, p, *_ in r.node.sink.take(0.0) if k == "telemetry/loop"]
        assert loop[-1]["bus_off"] == 1 and loop[-1]["error_passive"] == 1
    finally:
        r.close()


def test_a_bus_off_whose_restart_report_is_lost_ends_with_a_stream_of_valid_frames():
    from palsctl.bus.canerror import BACK_AFTER_FRAMES, CanState
    s = CanState()
    s.on_error_frame(0x040, bytes(8))
    for _ in range(BACK_AFTER_FRAMES - 1):
        s.on_good_frame()
    assert s.state == "bus-off"
    s.on_good_frame()
    assert s.state == "error-active" and s.bus_off == 1


def test_stopping_is_a_state_of_the_contract():
    assert "STOPPING" in CONTRACT.states and "VIRTUAL_ARB" in CONTRACT.modes
    assert "VIRTUAL_ARB" not in CONTRACT.requestable_modes, "a rung is entered, never requested"


# --- property tests on the bus-less control step ----------------------------------------

DROPPABLE = ("IMU_Accel", "IMU_Rate", "IMU_Attitude", "Ride_Height", "Steering", "Driver_Pedals")


def _batch(mode, **safety):
    cfg = parse({"control": {"mode": mode}, "safety": {"recovery_cycles": 5, **safety}})
    return BatchController(cfg, CAL)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.integers(1, 40), st.sets(st.sampled_from(DROPPABLE)), st.booleans()),
                min_size=1, max_size=20))
def test_no_sequence_of_lost_inputs_and_late_cycles_steps_the_torque(segments):
    """Whatever inputs come and go, and whatever cycles are late, every command
    moves at most the rate limit times the nominal period from what the
    actuators apply (the last command, or zero after a gap longer than their
    command timeout) and stays inside the torque limits."""
    c = _batch("FF_PID")
    limits, rate = c.config.limits.torque_nm, c.config.limits.rate_nm_per_s
    t, last = 0.0, (0.0,) * 4
    for cycles, drop, late in segments:
        for k in range(cycles):
            c.withheld = dict.fromkeys(drop, 0.0)
            dt = 0.025 if late and k == 0 else DT
            t += dt
            q = c.update(CAR, t)
            assert all(abs(x) <= lim + 1e-9 for x, lim in zip(q, limits))
            applied = (0.0,) * 4 if dt > c.config.safety.command_timeout_s else last
            assert max(abs(a - b) for a, b in zip(q, applied)) <= rate * DT + 1e-9
            last = q


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(("IMU_Rate", "IMU_Attitude")), st.lists(st.integers(1, 30), min_size=2, max_size=40))
def test_one_flapping_input_drops_the_rung_at_most_latch_trips_times(message, durations):
    """``message`` alternates lost / back for the given numbers of cycles: the
    running law leaves its rung at most ``latch_trips`` times within the latch
    window (the whole sequence here), never faster than the latch allows."""
    c = _batch("PID", latch_trips=3, latch_window_s=10.0)
    chain = LADDER["PID"]
    t, ranks = 0.0, []
    for n in range(30):                                      # into ACTIVE first
        t += DT
        c.update(CAR, t)
    for k, cycles in enumerate(durations):
        c.withheld = {message: 0.0} if k % 2 == 0 else {}
        for _ in range(cycles):
            t += DT
            c.update(CAR, t)
            d = c.step.decision
            ranks.append(chain.index(d.mode) if d.state.name in ("ACTIVE", "DEGRADED") else len(chain))
    drops = sum(b > a for a, b in zip(ranks, ranks[1:]))
    assert drops <= 3


def test_the_virtual_bar_keeps_the_step_steer_near_the_passive_car():
    """ISO 7401 step steer (100 km/h, 48.6 deg at 500 deg/s) on the simulated car;
    the IMU (rate and acceleration) lost at 0.5 s, before the steer: the ladder
    runs the virtual anti-roll bar. Its roll RMS stays within 10 % of the passive
    car's (measured: 3.33 deg against 3.62, -7.9 %)."""
    from plant_sim.scenarios.manoeuvres import get_manoeuvre
    from plant_sim.sim import simulate
    from plant_sim.vehicle.params import load_vehicle

    def rms(r):
        return float(np.sqrt(np.mean(np.degrees(r["roll"]) ** 2)))

    man = get_manoeuvre("step-steer")
    passive = rms(simulate(load_vehicle("passive"), man, None))
    c = BatchController(mode="PID", calibration=CAL)
    c.withheld = {"IMU_Rate": 0.5, "IMU_Accel": 0.5}
    bar = simulate(load_vehicle("pals"), man, c)
    assert c.step.decision.mode == "VIRTUAL_ARB"
    assert rms(bar) <= 1.10 * passive, (rms(bar), passive)
    torque = bar.corners("t_cmd")
    steps = np.max(np.abs(np.diff(torque, axis=0)))
    assert steps <= c.config.limits.rate_nm_per_s * 0.002 + 1e-9
