"""Safety supervisor: states, ramps, recovery, mode requests, deny by default;
the gate (property tests)."""

import math
from dataclasses import replace

import pytest
from hypothesis import given, settings, strategies as st

from palsctl.bus.receive import Health, MessageHealth
from palsctl.config import Config
from palsctl.contract import contract
from palsctl.control.gate import gate
from palsctl.safety import REARM_CLEAR_S, WATCHED, Fault, State, Supervisor

NAMES = tuple(WATCHED)
LIMITS = (166.0, 166.0, 165.0, 165.0)


def supervisor(requested="PID", calibrated=True, **safety):
    """The supervisor the daemon builds (``Supervisor.from_config``) from the
    shipped safety configuration with ``safety`` replacing some of its fields."""
    return Supervisor.from_config(replace(Config().safety, **safety), Config().loop.period, calibrated, requested)


def test_the_supervisor_is_built_from_the_configuration_alone():
    """One set of defaults: the configuration's (it had its own, ramp 0.05 s against
    the configuration's 0.04 s; the daemon and the study always passed 0.04)."""
    cfg = Config()
    sup = Supervisor.from_config(cfg.safety, cfg.loop.period, True)
    assert sup.ramp_time == cfg.safety.ramp_time_s == 0.04 and sup.recovery_cycles == cfg.safety.recovery_cycles
    assert sup.command_deadline == cfg.safety.command_timeout_s - cfg.loop.period
    assert (sup.latch_trips, sup.latch_window) == (cfg.safety.latch_trips, cfg.safety.latch_window_s)
    with pytest.raises(TypeError):
        Supervisor()                                 # no second set of defaults


def health(bad=(), crc=0, counter=0, missing=(), range_errors=None):
    range_errors = range_errors or {}
    msgs = {n: MessageHealth(n, n not in bad, n in bad, True, 0.0, 1, 1, 0, 0, 0, 0, range_errors.get(n, 0))
            for n in NAMES if n not in missing}
    if "IMU_Accel" in msgs:
        msgs["IMU_Accel"] = msgs["IMU_Accel"]._replace(crc_errors=crc, counter_errors=counter)
    return Health(0.0, msgs, 0, 0)


def run(sup, cycles, dt=0.002, t0=0.0, **kw):
    d = None
    for k in range(cycles):
        d = sup.step(t0 + k * dt, dt, health(**kw), True)
    return d


def test_names_come_from_the_dbc():
    c = contract()
    assert [s.name for s in State] == list(c.states) and [int(s) for s in State] == list(range(len(c.states)))
    raised = set(WATCHED.values()) | {"CRC_ERROR", "COUNTER_ERROR", "INPUT_RANGE", "OVERRUN", "ESTIMATOR",
                                       "ACTUATOR_FAULT", "TORQUE_INVALID", "CALIBRATION_INVALID", "MODE_REJECTED",
                                       "LATE_COMMAND", "LATCHED", "CAN_ERROR_PASSIVE", "CAN_BUS_OFF",
                                       "FOREIGN_SENDER"}
    assert raised == set(c.fault_bits), "every fault the supervisor raises has a bit, and every bit a cause"


def test_init_needs_n_healthy_cycles_then_ramps_up():
    sup = supervisor("PID", recovery_cycles=50, ramp_time_s=0.04)
    d = run(sup, 49)
    assert d.state == State.INIT and d.scale == 0.0
    d = run(sup, 1)
    assert d.state == State.ACTIVE
    scales = [sup.step(k * 0.002, 0.002, health(), True).scale for k in range(25)]
    assert scales[-1] == 1.0 and all(b - a <= 0.05 + 1e-12 for a, b in zip([d.scale] + scales, scales))


def test_a_required_message_missing_from_the_report_is_a_fault():
    """Deny by default: no report for IMU_Attitude is as bad as a stale one (the
    ladder starts on the rung that does not need it); an empty report is no rung."""
    sup = supervisor("PID", recovery_cycles=5)
    d = run(sup, 20, missing=("IMU_Attitude",))
    assert d.mode == "VIRTUAL_ARB" and d.state == State.DEGRADED and Fault.ATTITUDE_STALE in d.faults
    sup = supervisor("PID", recovery_cycles=5)
    d = run(sup, 20, missing=tuple(NAMES))
    assert d.state == State.INIT and d.scale == 0.0
    assert Fault.IMU_STALE | Fault.ATTITUDE_STALE | Fault.RIDE_HEIGHT_STALE in d.faults
    run(sup, 10)
    d = run(sup, 1, missing=("IMU_Rate", "Ride_Height"))
    assert d.state == State.SAFE


def test_lost_imu_and_ride_heights_ramp_to_zero_within_the_ramp_time_and_recover():
    sup = supervisor("PID", recovery_cycles=20, ramp_time_s=0.04)
    run(sup, 100)
    d = None
    scales = []
    for k in range(30):
        d = sup.step(1.0 + k * 0.002, 0.002, health(bad=("IMU_Rate", "Ride_Height")), True)
        scales.append(d.scale)
    assert d.state == State.SAFE and Fault.IMU_STALE in d.faults
    assert scales[19] == 0.0, "zero within 40 ms"
    assert all(a - b <= 0.05 + 1e-12 for a, b in zip([1.0] + scales, scales)), "a ramp, not a step"
    d = run(sup, 19, t0=2.0)
    assert d.state == State.SAFE
    d = run(sup, 1, t0=2.1)
    assert d.state == State.ACTIVE


def test_a_range_error_is_reported_and_only_staleness_drives_safe():
    sup = supervisor("PID", recovery_cycles=5)
    run(sup, 20)
    d = run(sup, 1, range_errors={"IMU_Attitude": 1})
    assert Fault.INPUT_RANGE in d.faults and d.state == State.ACTIVE
    d = run(sup, 1, range_errors={"IMU_Attitude": 1})
    assert Fault.INPUT_RANGE not in d.faults, "raised in the cycle the bad frame came"
    d = run(sup, 1, bad=("IMU_Attitude",), range_errors={"IMU_Attitude": 2})
    assert Fault.INPUT_RANGE | Fault.ATTITUDE_STALE in d.faults, "a stale message's bad frames are reported too"
    d = sup.step(1.0, 0.002, health(), False)            # non-finite inputs reached the step
    assert Fault.INPUT_RANGE in d.faults and d.state == State.SAFE


def test_missing_steering_degrades_ff_to_pid():
    sup = supervisor("FF_PID", recovery_cycles=5)
    run(sup, 40)
    d = run(sup, 1, bad=("Steering",))
    assert d.state == State.DEGRADED and d.mode == "PID" and d.scale == 1.0
    d = run(sup, 4)
    assert d.state == State.DEGRADED, "up the ladder only after recovery_cycles healthy cycles"
    d = run(sup, 1)
    assert d.state == State.ACTIVE and d.mode == "FF_PID"


def test_stale_actuator_health_degrades_with_its_own_fault():
    sup = supervisor("FF_PID", recovery_cycles=5)
    run(sup, 40)
    d = run(sup, 1, bad=("Actuator_Health",))
    assert d.state == State.DEGRADED and Fault.ACTUATOR_HEALTH_STALE in d.faults
    assert d.mode == "FF_PID" and d.scale == 1.0, "the mode keeps running; the state says its faults are unseen"
    assert run(sup, 1).state == State.ACTIVE


def test_actuator_derating_degrades():
    sup = supervisor("PID", recovery_cycles=5)
    run(sup, 40)
    d = sup.step(1.0, 0.002, health(), True, actuator_faults=contract().actuator_fault_bits["OVERTEMP"])
    assert d.state == State.DEGRADED and d.scale == 1.0


def test_mode_requests_are_checked():
    sup = supervisor("PID", calibrated=False)
    assert not sup.request_mode("FF_PID", 0.0, "CAN")
    assert not sup.request_mode("TURBO", 0.0, "CAN")
    d = sup.step(0.0, 0.002, health(), True)
    assert Fault.MODE_REJECTED in d.faults and Fault.CALIBRATION_INVALID in d.faults and sup.requested == "PID"
    assert any("known: OFF, PID, FF_PID, FF_SS_PID" in e.message for e in d.events)
    assert Fault.MODE_REJECTED not in sup.step(0.002, 0.002, health(), True).faults
    assert sup.request_mode("OFF", 0.0, "CAN") and sup.requested == "OFF"


def test_actuator_fault_waits_for_the_restart_and_latches_on_the_third():
    """OVERCURRENT with no per-corner report (every corner has it): SAFE, zero
    torque, until a valid report has been clear REARM_CLEAR_S (the drives
    restarted), then the ladder's recovery and ACTIVE; the third time within the latch window
    it is FAULT, which only an OFF request acknowledges."""
    sup = supervisor("PID", recovery_cycles=1)
    run(sup, 5)
    t = 1.0
    for n in range(3):
        d = sup.step(t, 0.002, health(), True, actuator_faults=0x2)
        if n < 2:
            assert d.state == State.SAFE and d.mode == "PID", n
            clear = [sup.step(t + k * 0.002, 0.002, health(), True, corner_faults=(0,) * 4)     # a valid report
                     for k in range(1, int(REARM_CLEAR_S / 0.002) + 20)]
            assert clear[-30].state == State.SAFE and clear[-30].scale == 0.0, n
            assert clear[-1].state == State.ACTIVE, n
            assert run(sup, 20, t0=t + 0.5).state == State.ACTIVE, n      # a stale report (None) keeps it
            t += 1.0
    assert d.state == State.FAULT and d.mode == "OFF"
    d = run(sup, 500, t0=t + 0.1)
    assert d.state == State.FAULT and d.scale == 0.0
    assert not sup.request_mode("PID", t + 2.0, "CAN")
    assert sup.request_mode("OFF", t + 2.0, "CAN") and sup.state == State.INIT
    assert sup.request_mode("PID", t + 2.0, "CAN")
    assert run(sup, 3, t0=t + 2.1).state == State.ACTIVE


def test_an_invalid_torque_drives_safe():
    sup = supervisor("PID", recovery_cycles=5)
    run(sup, 40)
    d = sup.step(1.0, 0.002, health(), True, torque_valid=False)
    assert d.state == State.SAFE and Fault.TORQUE_INVALID in d.faults


# --- the gate -------------------------------------------------------------------
torque = st.floats(allow_nan=True, allow_infinity=True, width=64)
finite = st.floats(-400.0, 400.0)


@settings(max_examples=500, deadline=None)
@given(st.lists(torque, min_size=4, max_size=4), st.floats(0.0, 1.0),
       st.lists(st.floats(-166.0, 166.0), min_size=4, max_size=4), st.floats(0.0, 50.0))
def test_gate_bounds_every_command(proposed, scale, last, max_step):
    out, ok, sat = gate(proposed, scale, LIMITS, last, max_step)
    assert ok == all(math.isfinite(p) for p in proposed)
    for o, p, lim, prev, s in zip(out, proposed, LIMITS, last, sat):
        # saturation: the proposal beyond its limit, before the ramp's scale (the PID's anti-windup reads it)
        assert s == (0 if not math.isfinite(p) or abs(p) <= lim else 1 if p > 0 else -1)
        assert math.isfinite(o) and abs(o) <= lim + 1e-9
        assert abs(o - prev) <= max_step + 1e-9 or abs(prev) > lim, "the rate limit is the gate's too"
        target = 0.0 if not math.isfinite(p) else max(-lim, min(lim, p)) * scale     # the ramp scales the limit
        # it moves toward the target (zero for a non-finite proposal), never past it
        assert min(prev, target) - 1e-9 <= o <= max(prev, target) + 1e-9 or abs(prev) > lim


@settings(max_examples=300, deadline=None)
@given(st.one_of(st.floats(0.0, 1.0), st.floats(allow_nan=True, allow_infinity=True)))
def test_gate_refuses_a_broken_scale(scale):
    """A scale outside 0..1 (NaN included) zeroes the command and is reported;
    one inside scales it, and is not."""
    out, ok, _ = gate((100.0,) * 4, scale, LIMITS, (0.0,) * 4, 1000.0)
    if 0.0 <= scale <= 1.0:
        assert ok and out == (100.0 * scale,) * 4, (scale, out)
    else:
        assert not ok and out == (0.0,) * 4


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.lists(st.sampled_from(NAMES), max_size=3), st.booleans()), min_size=1, max_size=80))
def test_the_ramp_scale_never_steps(seq):
    """The supervisor's own share of 'the torque never steps' (the gate's is
    test_gate_bounds_every_command): whatever the health and the input validity
    do, the scale stays in 0..1, moves at most dt / ramp_time per cycle, and
    only falls while the state does not run a law."""
    ramp, dt = 0.04, 0.002
    sup = supervisor("FF_PID", recovery_cycles=3, ramp_time_s=ramp)
    prev = 0.0
    for k, (bad, valid) in enumerate(seq):
        d = sup.step(k * dt, dt, health(bad=tuple(bad)), valid)
        assert 0.0 <= d.scale <= 1.0
        assert abs(d.scale - prev) <= dt / ramp + 1e-12, (k, prev, d.scale)
        if d.state not in (State.ACTIVE, State.DEGRADED):
            assert d.scale <= prev, (k, d.state, prev, d.scale)
        prev = d.scale

