"""The control node against a scripted CAN peer on the in-process virtual bus, in
lockstep (the test owns the clock, so results do not depend on machine load).
Everything is read back from the bus: the commands and Controller_Status the
plant would see."""

import itertools
import math
from types import SimpleNamespace

import can
import pytest

from palsctl.config import parse
from palsctl.control import law_kernel
from palsctl.control.feedforward import default_calibration_path, load_calibration
from palsctl.telemetry.sink import QueueSink
from helpers import CONTRACT, BusReader, ScriptedPlant, make_node, measurements, raw_payload

DT = 0.002
CAL = load_calibration(default_calibration_path(), "pals-suv")
_channels = itertools.count()
# a steady left turn: IMU, gyro and steering agree (the Kalman source checks them against each other)
TURN = measurements(roll=math.radians(1.0), steering_wheel_angle=math.radians(25.0), vehicle_speed=27.0,
                    accel_y=4.0, yaw_rate=4.0 / 27.0)


class Rig:
    def __init__(self, mode="FF_PID", **safety):
        ch = f"node-test-{next(_channels)}"
        self.cfg = parse({"bus": {"channel": ch}, "control": {"mode": mode},
                          "safety": {"recovery_cycles": 25, "ramp_time_s": 0.04, "stale_periods": 5, **safety}})
        self.buses = [can.Bus(interface="virtual", channel=ch) for _ in range(2)]
        self.node = make_node(self.cfg, self.buses[0], QueueSink(64), CAL)
        self.plant = ScriptedPlant(self.buses[1])
        self.reader = BusReader(self.buses[1])
        self.k = 0
        self.gap = 0.0                # extra time before the next cycle [s] (a late command)
        self.overruns = 0             # periods the loop skipped before the next cycle (as the daemon passes it)
        self.requests = []            # ((mode, source), ...) for the next cycle (as from zenoh)

    def step(self, m, n=1):
        for _ in range(n):
            t = self.k * DT
            self.plant.send(m)
            self.node.drain(t)
            dt, self.gap = DT + self.gap, 0.0
            self.node.cycle(t, dt, self.overruns, tuple(self.requests))
            self.overruns, self.requests = 0, []
            self.reader.read(t)
            self.k += 1
        return self.node.torque

    def torques(self):
        return [(t, tuple(v[s] for s in CONTRACT.torque_signals)) for t, v in self.reader.frames["Rocker_Torque_Cmd"]]

    def statuses(self, since=0.0):
        return [v for t, v in self.reader.frames.get("Controller_Status", []) if t >= since]

    def close(self):
        for b in self.buses:
            b.shutdown()


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


def test_commands_follow_the_inputs(rig):
    rig.step(TURN, 300)
    cmd = rig.reader.last("Rocker_Torque_Cmd")
    assert rig.node.decision.state.name == "ACTIVE" and rig.node.decision.mode == "FF_PID"
    # left turn + right-down roll: pull the left corners down, push the right up
    assert cmd["TorqueFL"] < -10 and cmd["TorqueFR"] > 10 and cmd["TorqueRL"] < -10 and cmd["TorqueRR"] > 10
    status = rig.statuses()
    assert status[-1]["State"] == 1 and status[-1]["Mode"] == CONTRACT.mode_values["FF_PID"]


def _rolled(phi, **kw):
    """A body rolled by ``phi`` [rad]: attitude and ride heights that agree."""
    f, r = CAL.facts.track_front / 2 * math.sin(phi), CAL.facts.track_rear / 2 * math.sin(phi)
    return measurements(roll=phi, height_fl=-f, height_fr=f, height_rl=-r, height_rr=r, **kw)


def test_lost_imu_zeroes_the_pid_and_feedforward_within_50ms_and_the_bar_carries_on(rig):
    """The stale IMU's laws (FF_PID here) are out of the command within 50 ms of
    the first missing frame: the command is then the virtual anti-roll bar's, from
    the ride heights; every step within the rate limit; back to FF_PID when the
    IMU returns."""
    from palsctl.control.virtual_arb import bar_torques
    m = _rolled(math.radians(2.0), steering_wheel_angle=math.radians(60.0), vehicle_speed=27.0)
    rig.step(m, 400)
    assert min(abs(x) for x in rig.node.torque) > 20.0
    rig.plant.drop = {"IMU_Accel", "IMU_Rate"}
    t_loss = rig.k * DT            # the first period without IMU frames
    rig.step(m, 100)
    gain = rig.cfg.control.virtual_arb_gain
    heights = (m.height_fl, m.height_fr, m.height_rl, m.height_rr)
    lim = rig.cfg.limits.torque_nm
    bar = [max(-a, min(a, x)) for x, a in zip(bar_torques(CAL.facts, (gain * 80000.0, gain * 40000.0), heights), lim)]
    after = [(t, q) for t, q in rig.torques() if t >= t_loss - DT]
    max_step = rig.cfg.limits.rate_nm_per_s * DT
    assert all(max(abs(a - b) for a, b in zip(q0, q1)) <= max_step + 1e-9
               for (_, q0), (_, q1) in zip(after, after[1:])), "crossfades, never steps"
    for t, q in after:
        if t >= t_loss + 0.050 - 1e-9:
            assert q == pytest.approx(bar, abs=0.3), (t - t_loss, q, bar)    # 0.1 mm / 0.1 N m quantisation
    d = rig.node.decision
    assert d.state.name == "DEGRADED" and d.mode == "VIRTUAL_ARB"
    status = rig.statuses()[-1]
    assert status["State"] == 2 and status["Mode"] == CONTRACT.mode_values["VIRTUAL_ARB"]
    assert int(status["Faults"]) & CONTRACT.fault_bits["IMU_STALE"]
    assert any("rung FF_PID -> VIRTUAL_ARB" in e.message and "IMU_Rate" in e.message for e in rig.node.events)
    rig.plant.drop = set()
    rig.step(m, 100)
    assert rig.node.decision.state.name == "ACTIVE" and rig.node.decision.mode == "FF_PID"


def test_bad_crc_frames_never_move_the_torque(rig):
    m = measurements()
    rig.step(m, 300)
    before = rig.node.torque
    rig.plant.corrupt = {"IMU_Attitude"}
    big = measurements(roll=math.radians(10.0))
    rig.step(big, 3)                  # shorter than the staleness window
    assert rig.node.torque == pytest.approx(before, abs=1.0)
    assert rig.node.rx.health(rig.k * DT).messages["IMU_Attitude"].crc_errors == 3
    rig.step(big, 37)                 # persisting: stale -> the virtual bar (level heights: zero torque)
    assert rig.node.decision.mode == "VIRTUAL_ARB" and not any(rig.node.torque)


@pytest.mark.parametrize("message, signal, value, rung", [("IMU_Attitude", "Roll", -150.0, "VIRTUAL_ARB"),
                                                          ("IMU_Accel", "AccelY", -40.9, "PID"),
                                                          ("IMU_Attitude", "Roll", -50.0, "VIRTUAL_ARB")])
def test_out_of_range_values_never_drive_the_torque(rig, message, signal, value, rung):
    """The integrator's probe (issue 10): E2E-valid frames with a value outside
    the DBC range or the plausibility limits (-50 deg roll is in the DBC, not
    plausible). The torque never follows the bad value, INPUT_RANGE reaches
    Controller_Status, and when the bad frames persist past the stale limit the
    ladder leaves the laws that need them (the virtual bar of this level car:
    the torque fades to zero, never reversing; PID: it runs on the attitude)."""
    rig.step(TURN, 300)
    before = rig.node.torque
    t_bad = rig.k * DT
    rig.plant.override = {message: {signal: value}}
    rig.step(TURN, 3)                 # shorter than the staleness window: held, never followed
    assert rig.node.torque == pytest.approx(before, abs=2.0)
    assert rig.node.rx.states[message].range_errors == 3
    assert any(s["Faults"] & CONTRACT.fault_bits["INPUT_RANGE"] for s in rig.statuses(t_bad))
    rig.step(TURN, 60)
    assert rig.node.decision.mode == rung and rig.node.decision.state.name == "DEGRADED"
    if rung == "VIRTUAL_ARB":
        for _, q in rig.torques():
            assert all(abs(x) <= abs(b) + 2.0 and x * b >= 0 for x, b in zip(q, before)), q
        assert not any(rig.node.torque)
    rig.plant.override = {}
    rig.step(TURN, 100)
    assert rig.node.decision.state.name == "ACTIVE"


def test_mode_request_over_can(rig):
    m = measurements()
    rig.step(m, 100)
    rig.reader.port.send("Controller_Mode_Request", {"RequestedMode": CONTRACT.mode_values["OFF"]})
    rig.step(m, 40)
    assert rig.node.supervisor.requested == "OFF" and not any(rig.node.torque)
    assert any("FF_PID -> OFF (requested by CAN" in e.message for e in rig.node.events)


def test_mode_handover_never_steps_the_torque(rig):
    """PID -> FF_PID -> PID while ACTIVE with torque: the new controller starts
    from the last command and the gate's rate limit holds every cycle."""
    turn = TURN._replace(roll=math.radians(0.1))       # the PID's integral stays off the torque limit
    rig.requests.append(("PID", "test"))
    rig.step(turn, 300)
    assert rig.node.decision.mode == "PID" and 5 < min(abs(x) for x in rig.node.torque)
    assert max(abs(x) for x in rig.node.torque) < 0.5 * min(rig.cfg.limits.torque_nm)
    for mode in ("FF_PID", "PID"):
        rig.reader.port.send("Controller_Mode_Request", {"RequestedMode": CONTRACT.mode_values[mode]})
        rig.step(turn, 100)
        assert rig.node.decision.mode == mode
    max_step = rig.cfg.limits.rate_nm_per_s * DT
    q = [q for _, q in rig.torques()][250:]
    steps = [max(abs(a - b) for a, b in zip(q0, q1)) for q0, q1 in zip(q, q[1:])]
    assert max(steps) <= max_step + 1e-9
    assert max(steps) > 0.05 * max_step, "the feedforward did change the command (the test sees a handover)"


def test_actuator_derating_degrades_and_keeps_torque(rig):
    rig.step(TURN, 300)
    rig.plant.actuator_faults = CONTRACT.actuator_fault_bits["OVERTEMP"]
    rig.step(TURN, 60)
    assert rig.node.decision.state.name == "DEGRADED" and min(abs(x) for x in rig.node.torque) > 5
    assert rig.statuses()[-1]["State"] == 2
    rig.plant.actuator_faults = 0
    rig.step(TURN, 60)
    assert rig.node.decision.state.name == "ACTIVE"


def test_overruns_degrade_but_keep_the_torque(rig):
    rig.step(TURN, 300)
    before = rig.node.torque
    rig.overruns = 60                                  # 60 missed periods within a second > the limit of 50
    rig.step(TURN, 30)
    assert rig.node.decision.state.name == "DEGRADED" and rig.node.torque == pytest.approx(before, abs=2.0)
    assert rig.statuses()[-1]["Faults"] & CONTRACT.fault_bits["OVERRUN"]
    rig.step(TURN, 600)                                # a second later the window is clear again
    assert rig.node.decision.state.name == "ACTIVE"


class Unhealthy:
    """An estimator that reports itself unhealthy (and otherwise passes through)."""

    healthy = False

    def __init__(self, inner):
        self.inner = inner

    def update(self, m, t):
        return self.inner.update(m, t)


def _nan_controller(rig):
    """The running law's pitch gain NaN: its intent is NaN at every corner (the step kernel runs the law's
    parameter row), which the gate refuses."""
    law = rig.node.step.laws["FF_PID"]
    pitch = SimpleNamespace(**dict(vars(law.pid.gains.pitch), kp=math.nan))     # (gains.PID refuses NaN)
    law_kernel.pack_gains(law.params, pitch, law.pid.gains.roll)


FAULT_CAUSES = {
    "IMU_STALE": lambda r: r.plant.drop.add("IMU_Rate"),
    "ATTITUDE_STALE": lambda r: r.plant.drop.add("IMU_Attitude"),
    "RIDE_HEIGHT_STALE": lambda r: r.plant.drop.add("Ride_Height"),
    "STEERING_STALE": lambda r: r.plant.drop.add("Steering"),
    "PEDALS_STALE": lambda r: r.plant.drop.add("Driver_Pedals"),
    "ACTUATOR_STALE": lambda r: r.plant.drop.add("Actuator_Status"),
    "ACTUATOR_HEALTH_STALE": lambda r: r.plant.drop.add("Actuator_Health"),
    "CRC_ERROR": lambda r: r.plant.corrupt.add("IMU_Accel"),
    "COUNTER_ERROR": lambda r: [r.plant.port.tx.next_counter("IMU_Accel") for _ in range(3)],   # a jump of 4
    "ESTIMATOR": lambda r: setattr(r.node.step, "estimator", Unhealthy(r.node.step.estimator)),
    "ACTUATOR_FAULT": lambda r: setattr(r.plant, "actuator_faults", CONTRACT.actuator_fault_bits["OVERCURRENT"]),
    "OVERRUN": lambda r: setattr(r, "overruns", 60),
    "INPUT_RANGE": lambda r: r.plant.override.update({"IMU_Accel": {"AccelX": 35.0}}),
    "MODE_REJECTED": lambda r: r.reader.port.send_frame(
        CONTRACT.codec.spec("Controller_Mode_Request").frame_id,
        raw_payload(r.reader.port.tx, "Controller_Mode_Request", {"RequestedMode": 7})),     # no such mode
    "TORQUE_INVALID": _nan_controller,
    "LATE_COMMAND": lambda r: setattr(r, "gap", 0.03),             # one cycle 30 ms after the last
    "LATCHED": lambda r: (setattr(r.node.supervisor, "latch_trips", 1), r.plant.drop.add("IMU_Rate")),
    "CAN_ERROR_PASSIVE": lambda r: r.plant.port.bus.send(can.Message(
        is_error_frame=True, arbitration_id=0x004, data=bytes([0, 0x20, 0, 0, 0, 0, 0, 0]))),
    "CAN_BUS_OFF": lambda r: r.plant.port.bus.send(can.Message(is_error_frame=True, arbitration_id=0x040,
                                                               data=bytes(8))),
    "FOREIGN_SENDER": lambda r: r.plant.port.send("Rocker_Torque_Cmd", CONTRACT.torque_values((0.0,) * 4)),
}


@pytest.mark.parametrize("fault", sorted(CONTRACT.fault_bits))
def test_each_fault_bit_reaches_controller_status(fault):
    """Every bit of the DBC's Faults table is raised by its cause and seen on the
    bus, also the one-cycle ones (latched until the next Controller_Status)."""
    if fault == "CALIBRATION_INVALID":
        r = Rig(mode="PID")
        r.node = make_node(r.cfg, r.buses[0], QueueSink(64), None)
    else:
        r = Rig()
    try:
        r.step(TURN, 302)                    # the cause comes on a cycle without a Controller_Status
        before = r.statuses()[-1]["Faults"]
        t0 = r.k * DT
        if fault != "CALIBRATION_INVALID":
            assert not before & CONTRACT.fault_bits[fault], "not set before its cause"
            FAULT_CAUSES[fault](r)
        one_cycle = fault in ("CRC_ERROR", "COUNTER_ERROR", "MODE_REJECTED")
        # the stale limit is 5 periods: 500 ms for the 100 ms Actuator_Health
        # (and Actuator_Health goes out every 100 ms)
        r.step(TURN, 1 if one_cycle else 300 if fault == "ACTUATOR_HEALTH_STALE" else
               60 if fault == "ACTUATOR_FAULT" else 30)
        r.plant.drop, r.plant.corrupt, r.plant.override = set(), set(), {}
        r.step(TURN, 5)                      # the next Controller_Status goes out within 10 ms
        bits = [s["Faults"] for s in r.statuses(t0)]
        assert any(b & CONTRACT.fault_bits[fault] for b in bits), (fault, bits)
    finally:
        r.close()


def test_controller_status_on_its_own_10ms_grid():
    """With cycle times that do not divide 10 ms the status keeps its grid: the
    mean period is 10 ms (the old schedule, next = now + 10 ms, gave ~12 ms)."""
    r = Rig()
    try:
        t = 0.0
        for k in range(1500):
            t += 0.0023 if k % 2 else 0.0017            # 2 ms on average, never a multiple of 10 ms
            r.plant.send(TURN)
            r.node.drain(t)
            r.node.cycle(t, 0.002)
            r.reader.read(t)
        times = [t for t, _ in r.reader.frames["Controller_Status"]]
        assert (times[-1] - times[0]) / (len(times) - 1) == pytest.approx(0.010, rel=0.01)
    finally:
        r.close()


def test_telemetry_overflow_drops_the_oldest_instead_of_blocking(rig):
    """Nobody drains the queue: every cycle still runs, the queue keeps the newest
    64 samples and counts every one it dropped."""
    offered = []

    class Recording(QueueSink):
        def offer(self, key, payload):
            offered.append((key, payload))
            super().offer(key, payload)

    sink = rig.node.sink = Recording(64)
    rig.step(measurements(), 1000)
    kept = sink.take(0.0)
    assert len(kept) == 64 and sink.dropped == sink.offered - 64 == len(offered) - 64 > 0
    assert [(k, p) for k, p, *_ in kept] == offered[-64:], "the newest samples are kept, in order (drop-oldest)"
