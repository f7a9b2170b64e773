"""Per-corner health in the ladder (issue 18 item 1): one failed actuator is one
corner's problem. A corner reported OVERCURRENT/SENSOR, silent, or whose
measured torque disagrees with the command is taken out; the running law's roll
and pitch moments go to the three others (``control.allocation``)."""

import math

import pytest

from helpers import CONTRACT
from palsctl.control.allocation import allocate, body_loads
from palsctl.safety import DISAGREE_S, SILENT_FRAMES, Fault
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
    ``bad``: corner -> what its measurement reads (a value, or "frozen")."""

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
                meas[i] = self.frozen.setdefault(c, meas[i]) if how == "frozen" else how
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
    car = Car()
    r = car.r
    try:
        car.run(400)
        bits = CONTRACT.actuator_fault_bits["OVERCURRENT"]
        r.plant.override = {"Actuator_Health": {"FaultFL": bits, "FaultRR": bits}}
        car.run(100)
        assert r.node.decision.state.name == "DEGRADED" and _roll(r.node.torque) < 0
        r.plant.override["Actuator_Health"]["FaultFR"] = bits
        car.run(100)
        assert r.node.decision.state.name == "FAULT" and not any(r.node.torque)
    finally:
        r.close()
