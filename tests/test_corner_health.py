"""Per-corner health in the ladder (issue 18 item 1): one failed actuator is one
corner's problem. A corner reported OVERCURRENT/SENSOR, silent, or whose
measured torque disagrees with the command is taken out; the running law's roll
and pitch moments go to the three others (``control.allocation``)."""

import math

import pytest

from helpers import CONTRACT
from palsctl.control.allocation import allocate, body_loads
from palsctl.safety import DISAGREE_S, REARM_CLEAR_S, SILENT_FRAMES, Fault
from test_daemon_node import CAL, DT, Rig, _rolled

CORNERS = CONTRACT.corners
LEFT = _rolled(math.radians(1.0), steering_wheel_angle=math.radians(25.0), vehicle_speed=27.0, accel_y=4.0,
               yaw_rate=4.0 / 27.0)      # a steady left turn, right side down: FL, RL pull down, FR, RR push up
LIMITS = (273.0,) * 4
HEIGHTS = (0.0,) * 4


def _roll(q):
    return body_loads(CAL.facts, HEIGHTS, q)[1]


class Car:
    """The lockstep rig with a plant whose measured torques follow the commands
    (+ a little noise, as a current-based estimate has) except the corners in
    ``bad``: corner -> what its measurement reads (a value, "frozen", or a
    function of its command, the noise added)."""

    def __init__(self, mode="FF_PID"):
        self.r = Rig(mode=mode)
        self.bad: dict = {}
        self.frozen: dict = {}

    def run(self, n):
        r = self.r
        for _ in range(n):
            cmd = r.reader.last("Rocker_Torque_Cmd") if "Rocker_Torque_Cmd" in r.reader.frames else None
            q = [cmd[s] if cmd else 0.0 for s in CONTRACT.torque_signals]
            meas = [v + (0.2 if r.k % 3 else -0.2) for v in q]
            for c, how in self.bad.items():
                i = CORNERS.index(c)
                meas[i] = (self.frozen.setdefault(c, meas[i]) if how == "frozen" else how(q[i]) + meas[i] - q[i] if callable(how)
                           else how)
            r.step(LEFT._replace(meas_torque_fl=meas[0], meas_torque_fr=meas[1], meas_torque_rl=meas[2],
                                 meas_torque_rr=meas[3]))

    def frames(self, since):
        return [(t, q) for t, q in self.r.torques() if t >= since - 1e-9]


def test_allocation_keeps_the_roll_moment_within_the_limits_and_counts_a_stuck_corner():
    law = (-120.0, 120.0, -100.0, 100.0)            # roll-resisting, no pitch
    want = _roll(law)
    for k in range(4):
        q = allocate(CAL.facts, HEIGHTS, law, {k}, (0.0,) * 4, LIMITS)
        assert q[k] == 0.0 and all(abs(x) <= 273.0 + 1e-9 for x in q)
        assert _roll(q) == pytest.approx(want, rel=0.05), (CORNERS[k], q)      # room below the limits: all of it
    stuck = [0.0] * 4
    stuck[0] = -120.0                               # FL stuck where the law wants it: the others need not change
    q = allocate(CAL.facts, HEIGHTS, law, {0}, stuck, LIMITS)
    assert _roll(q[:0] + (-120.0,) + q[1:]) == pytest.approx(want, rel=0.02)
    big = tuple(3 * x for x in law)                 # beyond what three corners can do: the most they can
    q = allocate(CAL.facts, HEIGHTS, big, {1}, (0.0,) * 4, LIMITS)
    assert all(abs(x) <= 273.0 + 1e-9 for x in q) and abs(_roll(q)) > 0.5 * abs(_roll((-273.0, 273.0) * 2))


@pytest.mark.parametrize("corner", CORNERS)
def test_overcurrent_on_one_corner_zeroes_it_within_170ms_and_the_others_keep_resisting_roll(corner):
    """OVERCURRENT reported on ``corner`` (Actuator_Health, every 100 ms): that
    corner's command is at zero within 170 ms and stays there, the three
    others keep a roll-resisting torque (the roll moment keeps its sign and at
    least half its size), never all four at zero; DEGRADED, ACTUATOR_FAULT,
    LostCorners on Controller_Status, an event."""
    car = Car()
    r = car.r
    try:
        car.run(401)                         # Actuator_Health just went out: the report waits 98 ms for the next
        before = r.node.torque
        assert r.node.decision.state.name == "ACTIVE" and _roll(before) < 0 and min(map(abs, before)) > 20
        t0 = r.k * DT
        r.plant.override = {"Actuator_Health": {f"Fault{corner}": CONTRACT.actuator_fault_bits["OVERCURRENT"]}}
        car.run(200)
        i = CORNERS.index(corner)
        frames = car.frames(t0)
        nonzero = [t for t, q in frames if abs(q[i]) > 0.05]
        t_zero = (nonzero[-1] + DT if nonzero else t0) - t0
        assert t_zero <= 0.170, t_zero
        assert all(max(map(abs, q)) > 5.0 for _, q in frames), "never all four at zero"
        after = r.node.torque
        assert _roll(after) < 0.5 * _roll(before), (before, after)
        d, st = r.node.decision, r.statuses()[-1]
        assert d.state.name == "DEGRADED" and d.mode == "FF_PID" and Fault.ACTUATOR_FAULT in d.faults
        assert st["LostCorners"] == 1 << i and st["State"] == CONTRACT.states.index("DEGRADED")
        assert any(f"corner {corner} lost: OVERCURRENT reported" in e.message for e in r.node.events)
        print(f"{corner}: zero after {1000 * t_zero:.0f} ms; torque {before} -> {after}")
    finally:
        r.close()


@pytest.mark.parametrize("how, within", [(0.0, DISAGREE_S + 0.03), ("frozen", SILENT_FRAMES * 0.010 + 0.03)])
def test_an_unreported_open_or_silent_corner_is_found_and_taken_out(how, within):
    """FR's measured torque reads zero while it is commanded (open, or an
    inverter in its fail-safe, unreported), or stays frozen while the others
    move (the drive stopped answering): lost within the stated time; the law
    runs re-allocated. A mode request re-arms the corner."""
    car = Car()
    r = car.r
    try:
        car.run(400)
        t0 = r.k * DT
        car.bad = {"FR": how}
        car.run(100)
        lost = r.node.supervisor.corners.lost
        assert list(lost) == [1], lost
        ev = next(e for e in r.node.events if "corner FR lost" in e.message)
        assert ev.t - t0 <= within, (ev.t - t0, ev.message)
        assert r.node.torque[1] == 0.0 and _roll(r.node.torque) < 0
        car.bad = {}
        r.reader.port.send("Controller_Mode_Request", {"RequestedMode": CONTRACT.mode_values["FF_PID"]})
        car.run(60)
        assert not r.node.supervisor.corners.lost and r.node.decision.state.name == "ACTIVE"
    finally:
        r.close()


def test_a_corner_lost_on_the_pid_and_the_virtual_bar_rungs():
    """The ladder's other rungs run re-allocated too: PID (steering lost) and the
    virtual bar (attitude lost), each with RL reported SENSOR."""
    for drop, rung in ((("Steering",), "PID"), (("IMU_Attitude",), "VIRTUAL_ARB")):
        car = Car()
        r = car.r
        try:
            car.run(300)
            r.plant.drop = set(drop)
            car.run(200)
            assert r.node.decision.mode == rung
            r.plant.override = {"Actuator_Health": {"FaultRL": CONTRACT.actuator_fault_bits["SENSOR"]}}
            car.run(150)
            d = r.node.decision
            assert d.mode == rung and d.state.name == "DEGRADED" and r.node.torque[2] == 0.0
            assert _roll(r.node.torque) < -100.0, (rung, r.node.torque)
        finally:
            r.close()


def test_two_corners_left_run_three_lost_is_a_fault():
    """FL and RR lost by their reports, FR open (unreported: it will not come
    back by itself): two corners would be left, FAULT, zero torque."""
    car = Car()
    r = car.r
    try:
        car.run(400)
        bits = CONTRACT.actuator_fault_bits["OVERCURRENT"]
        r.plant.override = {"Actuator_Health": {"FaultFL": bits, "FaultRR": bits}}
        car.run(100)
        assert r.node.decision.state.name == "DEGRADED" and _roll(r.node.torque) < 0
        car.bad = {"FR": 0.0}
        car.run(100)
        assert r.node.decision.state.name == "FAULT" and not any(r.node.torque)
    finally:
        r.close()


def test_three_corners_lost_by_their_reports_wait_for_their_drives_and_come_back():
    """Three drives report OVERCURRENT at once (each tripped; the plant's restart
    themselves): SAFE, zero torque, not the latched FAULT; once the reports have
    been clear for REARM_CLEAR_S the corners are back, each with an event, and
    the requested law runs on all four again without a mode request."""
    car = Car()
    r = car.r
    try:
        car.run(400)
        bits = CONTRACT.actuator_fault_bits["OVERCURRENT"]
        r.plant.override = {"Actuator_Health": {"FaultFL": bits, "FaultFR": bits, "FaultRR": bits}}
        car.run(100)
        assert r.node.decision.state.name == "SAFE" and not any(r.node.torque)
        t_clear = r.k * DT
        r.plant.override = {}
        car.run(int((REARM_CLEAR_S + 0.5) / DT))
        assert not r.node.supervisor.corners.lost and r.node.decision.state.name == "ACTIVE"
        assert all(abs(q) > 50.0 for q in r.node.torque), r.node.torque
        back = [e for e in r.node.events if " back: " in e.message]
        assert sorted(e.message.split()[1] for e in back) == ["FL", "FR", "RR"]
        assert all(e.t - t_clear >= REARM_CLEAR_S for e in back)
    finally:
        r.close()


def test_a_corner_whose_drive_keeps_tripping_stays_lost():
    """FR reports OVERCURRENT, clears, reports again: back twice, the third loss
    within the latch window keeps it out (never flap) until a mode request."""
    car = Car()
    r = car.r
    try:
        car.run(400)
        bits = CONTRACT.actuator_fault_bits["OVERCURRENT"]
        mon = r.node.supervisor.corners
        for n in range(3):
            r.plant.override = {"Actuator_Health": {"FaultFR": bits}}
            car.run(60)                                          # the next 100 ms Actuator_Health frame
            assert 1 in mon.lost, n
            r.plant.override = {}
            car.run(int((REARM_CLEAR_S + 0.2) / DT))
            assert (1 in mon.lost) == (n == 2), (n, mon.lost)
        assert r.node.torque[1] == 0.0 and _roll(r.node.torque) < 0
        assert "kept out" in mon.lost[1]
        r.reader.port.send("Controller_Mode_Request", {"RequestedMode": CONTRACT.mode_values["FF_PID"]})
        car.run(60)
        assert not mon.lost and r.node.decision.state.name == "ACTIVE"
    finally:
        r.close()


def test_a_derated_corner_stays_in_at_what_it_gives_and_the_others_take_the_rest():
    """FR gives at most 60 N m (a drive derating unreported, or a half-rated
    actuator): after DISAGREE_S it is derated, not lost, and its command stays
    within what it gives; the roll moment of the four keeps its sign; DEGRADED,
    no corner lost, an event. A mode request re-arms it."""
    car = Car()
    r = car.r
    try:
        car.run(400)
        before = r.node.torque
        assert abs(before[1]) > 120.0, before                # the steady turn asks more than 60 N m of FR
        car.bad = {"FR": lambda q: max(-60.0, min(60.0, q))}
        car.run(100)
        mon = r.node.supervisor.corners
        assert not mon.lost and set(mon.derated) == {1} and 55.0 <= mon.derated[1] <= 61.0, mon.derated
        after = r.node.torque
        assert abs(after[1]) <= mon.derated[1] + 1e-9 and _roll(after) < 0, after
        assert r.node.decision.state.name == "DEGRADED"
        assert any("corner FR derated to" in e.message for e in r.node.events)
        car.bad = {}
        r.reader.port.send("Controller_Mode_Request", {"RequestedMode": CONTRACT.mode_values["FF_PID"]})
        car.run(60)
        assert not mon.derated and r.node.decision.state.name == "ACTIVE"
    finally:
        r.close()
