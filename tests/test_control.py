"""Control laws: signs of eqs. (17)-(19), anti-windup, limits, bad input,
calibration refusals, compensation models, driver-input accelerations."""

import json
import math

import pytest
from hypothesis import given, settings, strategies as st

from palsctl.control.controller import MODES, Controller, TorqueLimits
from palsctl.control.gate import GatedLaw
from palsctl.control.feedforward import (CalibrationError, default_calibration_path, load_calibration,
                                         parse_calibration)
from palsctl.control.gains import DEFAULT, GAIN_SETS, TABLE_II, TUNED, PID, AttitudeGains
from palsctl.control.inputs import FIELDS, ControllerInputs, kinematic_accelerations

CAL = load_calibration(default_calibration_path(), "pals-suv")


def inputs(**kw):
    base = dict.fromkeys(FIELDS, 0.0)
    base.update(accel_z=9.81, vehicle_speed=27.0)
    base.update(kw)
    return ControllerInputs(**base)


def gated(law, limits=TorqueLimits()):
    """The law behind the gate (full scale, its own clock): ``update(m, t)``."""
    return GatedLaw(law, limits)


def p_only(kp_pitch=0.0, kp_roll=0.0):
    return {"PID": AttitudeGains(PID(kp_pitch, 0, 0), PID(kp_roll, 0, 0))}


def test_table_two_gains_are_kept_and_the_tuned_set_is_the_default():
    pid, ff = TABLE_II["PID"], TABLE_II["FF_PID"]
    assert (pid.pitch.kp, pid.pitch.ki, pid.pitch.kd) == (1000.0, 20000.0, 4.0)
    assert (pid.roll.kp, pid.roll.ki, pid.roll.kd) == (500.0, 5000.0, 4.0)
    assert (ff.pitch.kp, ff.pitch.ki, ff.pitch.kd) == (100.0, 2500.0, 2.0)
    assert (ff.roll.kp, ff.roll.ki, ff.roll.kd) == (50.0, 1500.0, 2.0)
    assert TABLE_II["FF_SS_PID"] == ff
    assert DEFAULT is TUNED and GAIN_SETS == {"tuned": TUNED, "table-ii": TABLE_II}
    assert Controller("PID").pid.gains == TUNED["PID"]
    assert PID.per_degree(1.0, 0, 0).kp == pytest.approx(180 / math.pi)
    with pytest.raises(ValueError, match="kp: gains must be finite and non-negative"):
        PID(-1.0, 0, 0)
    with pytest.raises(ValueError, match="d_filter_hz: must be positive"):
        PID(1.0, 0, 0, 0.0)


def test_a_mode_without_gains_is_refused_not_given_another_modes():
    only_pid = {"PID": TUNED["PID"]}
    with pytest.raises(ValueError, match="no gains for mode FF_PID"):
        Controller("FF_PID", CAL, gains=only_pid)
    assert gated(Controller("OFF", gains=only_pid)).update(inputs(roll=0.1), 0.0).total == (0.0,) * 4


def test_the_d_filter_frequency_is_the_gain_sets():
    """A rate step reaches the D term through the first-order filter at the set's
    d_filter_hz: after one 2 ms period, 1 - exp(-2 pi f dt) of it."""
    for f in (30.0, 100.0):
        g = {"PID": AttitudeGains(PID(0, 0, 0, f), PID(0, 0, 100.0, f))}
        c = gated(Controller("PID", gains=g), TorqueLimits((273.0,) * 4, rate=1e9))
        c.update(inputs(), 0.0)
        out = c.update(inputs(roll_rate=1.0), 0.002)
        assert -out.pid[0] == pytest.approx(100.0 * (1 - math.exp(-2 * math.pi * f * 0.002)), rel=1e-9)


def test_roll_signs_of_eq18():
    """Right side down (roll > 0): pull the left corners down, push the right up."""
    c = gated(Controller("PID", gains=p_only(kp_roll=1000.0)))
    t = c.update(inputs(roll=0.01), 0.0).total
    assert t[0] == pytest.approx(-10.0) and t[1] == pytest.approx(10.0)
    assert t[2] == pytest.approx(-10.0) and t[3] == pytest.approx(10.0)


def test_pitch_signs_of_eq17():
    """Nose down (pitch < 0, braking): lift the front, pull the rear down."""
    c = gated(Controller("PID", gains=p_only(kp_pitch=1000.0)))
    t = c.update(inputs(pitch=-0.01), 0.0).total
    assert t[0] == t[1] == pytest.approx(10.0)
    assert t[2] == t[3] == pytest.approx(-10.0)


def test_integral_does_not_wind_up_against_the_limit():
    lim = TorqueLimits((50.0,) * 4, rate=1e6)
    c = gated(Controller("PID", gains={"PID": AttitudeGains(PID(0, 0, 0), PID(0, 10000.0, 0))}), lim)
    for k in range(500):                                   # 1 s of 2 deg roll: saturated early
        out = c.update(inputs(roll=math.radians(2.0)), k * 0.002)
    assert out.total[0] == -50.0 and c.saturated[0] == -1, "the gate saturates and says so"
    assert abs(c.law.pid.integral[2]) * 10000.0 < 60.0, "integrator stopped near the limit (the gate's flags)"
    for k in range(500, 600):                              # error reverses: leaves saturation at once
        out = c.update(inputs(roll=math.radians(-2.0)), k * 0.002)
    assert out.total[0] > -50.0


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.floats(-0.5, 0.5), st.floats(-0.3, 0.3), st.floats(-3, 3), st.floats(-12, 12),
                          st.floats(-10, 10)), min_size=1, max_size=40),
       st.sampled_from(["PID", "FF_PID", "FF_SS_PID"]))
def test_output_never_exceeds_limits_or_slew(seq, mode):
    lim = TorqueLimits((166.0, 166.0, 165.0, 165.0), rate=5000.0)
    c = gated(Controller(mode, CAL), lim)
    prev = (0.0,) * 4
    for k, (roll, pitch, rate, ay, ax) in enumerate(seq):
        out = c.update(inputs(roll=roll, pitch=pitch, roll_rate=rate, accel_y=ay, accel_x=ax,
                              steering_wheel_angle=ay / 10), k * 0.002)
        for i in range(4):
            assert abs(out.total[i]) <= lim.torque[i] + 1e-9
            assert abs(out.total[i] - prev[i]) <= lim.rate * 0.002 + 1e-9
        prev = out.total


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_inputs_never_reach_the_output(bad):
    c = gated(Controller("FF_PID", CAL), TorqueLimits(rate=10000.0))
    for k in range(50):
        c.update(inputs(roll=0.05, steering_wheel_angle=0.5), k * 0.002)
    integral = list(c.law.pid.integral)
    before = c.last[0]
    out = c.update(inputs(roll=bad), 0.1)
    assert not out.valid
    assert all(math.isfinite(x) for x in out.total)
    assert abs(out.total[0]) == pytest.approx(max(abs(before) - 20.0, 0.0))   # ramps towards zero
    assert c.law.pid.integral == integral


def test_limits_are_validated():
    with pytest.raises(ValueError, match="limits.torque"):
        TorqueLimits((300.0, 166.0, 165.0, 165.0))
    with pytest.raises(ValueError, match="limits.rate"):
        TorqueLimits(rate=0.0)
    with pytest.raises(ValueError, match="mode: 'SPORT' not one of OFF, PID, FF_PID, FF_SS_PID"):
        Controller("SPORT")
    assert MODES == ("OFF", "PID", "FF_PID", "FF_SS_PID")


def test_feedforward_needs_a_calibration():
    with pytest.raises(CalibrationError, match="mode FF_PID needs a valid calibration"):
        Controller("FF_PID")
    assert gated(Controller("PID")).update(inputs(), 0.0).valid
    assert gated(Controller("OFF")).update(inputs(roll=0.1), 0.0).total == (0.0,) * 4


def _doc():
    return json.loads(default_calibration_path().read_text())


@pytest.mark.parametrize("edit,match", [
    (lambda d: d.update(version=1), "version 1, this palsctl reads version 3"),
    (lambda d: d["estimator"].update(imu_lag=-0.006), "estimator.imu_lag must be positive"),
    (lambda d: d["estimator"].pop("relaxation_length"), "missing field 'relaxation_length'"),
    (lambda d: d["vehicle"].update(id="other-suv"), "fitted for vehicle 'other-suv'"),
    (lambda d: d["fit"]["ay"]["coefficients"]["RL"].__setitem__(1, float("nan")), r"fit.ay.RL\[1\]: non-finite"),
    (lambda d: d["vehicle"]["facts"].pop("beta0"), "missing field 'beta0'"),
    (lambda d: d.update(format="something"), "not a pals-calibration file"),
])
def test_bad_calibration_is_refused(edit, match):
    doc = _doc()
    edit(doc)
    with pytest.raises(CalibrationError, match=match):
        parse_calibration(doc, "pals-suv")


def test_missing_calibration_file(tmp_path):
    with pytest.raises(CalibrationError, match="not found"):
        load_calibration(tmp_path / "nope.json", "pals-suv")
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(CalibrationError, match="unreadable"):
        load_calibration(tmp_path / "bad.json", "pals-suv")


@pytest.mark.parametrize("model", [CAL.fitted, CAL.steady_state])
def test_compensation_signs_and_mirror(model):
    fl, fr, rl, rr = model.delta_fz(0.0, 4.0, 0.0)          # left turn loads the right
    assert fr > 0 > fl and rr > 0 > rl
    assert model.delta_fz(0.0, -4.0, 0.0) == pytest.approx((fr, fl, rr, rl), abs=1e-6)
    fl, fr, rl, rr = model.delta_fz(-5.0, 0.0, 0.0)         # braking loads the front
    assert fl == fr > 0 > rl == rr


def test_steady_state_model_is_eqs_3_to_5():
    f = CAL.facts
    m = f.sprung_mass * f.cg_height + 2 * (f.unsprung_mass_front * f.wheel_radius_front
                                           + f.unsprung_mass_rear * f.wheel_radius_rear)
    d = CAL.steady_state.delta_fz(-1.0, 1.0, 10.0)
    aero_f = 0.5 * f.downforce_front * 100.0
    assert d[1] - aero_f == pytest.approx(m / (2 * (f.a_front + f.b_rear)) + (1 - f.ocd_rear) * m / f.track_front)
    assert sum(d) == pytest.approx(2 * aero_f + 2 * 0.5 * f.downforce_rear * 100.0)


def test_feedforward_torque_is_load_over_beta():
    c = gated(Controller("FF_SS_PID", CAL, accel_source="imu"), TorqueLimits((273.0,) * 4, rate=1e9))
    out = c.update(inputs(accel_y=3.0, height_fr=0.02), 0.0)
    df = CAL.steady_state.delta_fz(*kinematic_accelerations(inputs(accel_y=3.0)), 27.0)
    assert out.ff[1] == pytest.approx(df[1] / CAL.facts.beta(0.02))


def test_driver_input_accelerations():
    im = CAL.inputs
    a10, a40 = im.lateral(math.radians(10), 27.8), im.lateral(math.radians(40), 27.8)
    assert 0 < a10 < a40 <= im.f.ay_max
    assert im.lateral(math.radians(-10), 27.8) == pytest.approx(-a10)
    assert im.lateral(math.radians(400), 27.8) == im.f.ay_max
    assert im.longitudinal(0.0, 1.0, 27.8) < -9.0
    assert im.longitudinal(0.0, 1.0, 0.0) == 0.0
    assert im.longitudinal(1.0, 0.0, 5.0) > 3.0


def test_inputs_match_the_simulators_measurements():
    from plant_sim.vehicle.sensors import Measurements
    assert Measurements._fields == FIELDS


def test_shipped_config_daemon_defaults_and_study_share_gains_and_limits():
    """One truth for gains and torque limits: systemd/palsctl.toml, the daemon's
    defaults and the study's controllers."""
    from dataclasses import replace
    from pathlib import Path

    from palsctl.config import Config, load
    from plant_sim.controllers import make_controller
    from plant_sim.study.runs import study_controller

    shipped = load(Path(__file__).resolve().parents[1] / "systemd" / "palsctl.toml")
    assert shipped.gains == Config().gains and shipped.limits == Config().limits
    assert shipped.gains.attitude_gains() == DEFAULT
    assert tuple(shipped.limits.torque_nm) == TorqueLimits().torque == (273.0,) * 4
    from palsctl.control.gains import TABLE_II
    for mode in ("PID", "FF_PID"):
        for c in (study_controller(mode), make_controller(mode)):     # the study's; the bench's and campaigns'
            assert c.step.laws[mode].pid.gains == DEFAULT[mode] and c.step.limits == TorqueLimits()
            assert c.config.control.mode == mode
            assert replace(c.config, control=replace(c.config.control, mode=Config().control.mode)) == Config()
        paper = study_controller(mode, gains=TABLE_II, limit=166.0)   # the study's comparisons override both
        assert paper.step.laws[mode].pid.gains == TABLE_II[mode]
        assert paper.step.limits.torque == (166.0,) * 4


def test_the_steps_law_output_is_a_view_of_the_running_laws_parts():
    """The control step's ``output`` (StepOutput.law) is built from the step kernel's arrays when read:
    FF_PID's total is its feedforward plus its PID at the estimator's accelerations; the virtual bar's rung
    (the IMU's rates withheld) gives its intent as total and arb, no feedforward, PID or accelerations;
    OFF runs no law (None). A view: read after the next cycle it shows that cycle."""
    from palsctl.config import Config
    from palsctl.runtime.batch import BatchController
    b = BatchController(Config(), mode="FF_PID")
    turn = inputs(roll=0.03, roll_rate=0.01, pitch=-0.01, accel_y=4.0, yaw_rate=0.15,
                  steering_wheel_angle=0.4, height_fl=-0.01, height_fr=0.01)
    k, dt = 0, b.step.period

    def run(n, m=turn, **kw):
        nonlocal k
        for _ in range(n):
            k += 1
            b.update(m, k * dt, **kw)
    run(600)
    d, o = b.step.decision, b.step.output
    assert d.mode == "FF_PID" and d.state.name == "ACTIVE"
    assert o.valid and math.isfinite(o.ax) and o.ay > 1.0 and o.arb == (0.0,) * 4
    assert o.total == tuple(f + p for f, p in zip(o.ff, o.pid)) and any(o.ff) and any(o.pid)
    before = o.pid
    run(1, turn._replace(roll_rate=0.05))
    assert b.step.output is o and o.pid != before          # the same view, now the next cycle's parts
    b.withheld = {"IMU_Rate": k * dt}
    run(100)
    o = b.step.output
    assert b.step.decision.mode == "VIRTUAL_ARB"
    assert o.valid and o.arb == o.total and any(o.total) and o.ff == o.pid == (0.0,) * 4 and math.isnan(o.ax)
    b.withheld = {}
    run(1, requests=(("OFF", "test"),))
    run(50)
    assert b.step.decision.mode == "OFF" and b.step.output is None
