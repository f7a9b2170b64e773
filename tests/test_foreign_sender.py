"""A foreign sender of the daemon's own IDs (issue 18 item 4): frames with our
Rocker_Torque_Cmd ID whose bytes we did not send (their counter/CRC sequence is
not ours) are not echoes: a fault bit on Controller_Status and an event."""

import itertools

import can

from helpers import CODEC, CONTRACT
from palsctl.bus.port import BusPort
from palsctl.safety import Fault
from test_daemon_node import DT, TURN, Rig

_channels = itertools.count()


def test_echoes_are_ours_and_other_frames_with_our_id_are_foreign():
    ch = f"foreign-{next(_channels)}"
    ours = BusPort.for_node(can.Bus(interface="virtual", channel=ch, receive_own_messages=True), CODEC, "PALSCTL")
    other = BusPort.for_node(can.Bus(interface="virtual", channel=ch), CODEC, "PLANT")
    try:
        for _ in range(20):
            ours.send("Rocker_Torque_Cmd", CONTRACT.torque_values((10.0, -10.0, 10.0, -10.0)))
        while ours.recv(0.0) is not None:
            pass
        assert (ours.echoes, ours.foreign) == (20, 0)
        other.send("Rocker_Torque_Cmd", CONTRACT.torque_values((10.0, -10.0, 10.0, -10.0)))   # its own counter
        other.send("Rocker_Torque_Cmd", CONTRACT.torque_values((99.0, 0.0, 0.0, 0.0)))
        while ours.recv(0.0) is not None:
            pass
        assert (ours.echoes, ours.foreign) == (20, 2)
    finally:
        ours.bus.shutdown()
        other.bus.shutdown()


def test_a_second_torque_sender_is_a_fault_bit_and_an_event_and_the_torque_stays():
    r = Rig()
    try:
        r.step(TURN, 300)
        assert r.node.decision.state.name == "ACTIVE"
        held = r.node.torque
        t0 = r.k * DT
        for _ in range(50):
            r.plant.port.send("Rocker_Torque_Cmd", CONTRACT.torque_values((0.0,) * 4))
            r.step(TURN, 1)
        d = r.node.decision
        assert Fault.FOREIGN_SENDER in d.faults and d.state.name == "DEGRADED" and d.mode == "FF_PID"
        assert r.node.torque == held, "the torque is kept: zero would leave the actuators to the other sender"
        assert all(s["Faults"] & CONTRACT.fault_bits["FOREIGN_SENDER"] for s in r.statuses(t0 + 0.01))
        events = [e for e in r.node.events if "foreign sender" in e.message]
        assert len(events) == 1 and events[0].level == "error", events
        r.step(TURN, 600)                    # quiet for 1.2 s: the fault clears
        assert Fault.FOREIGN_SENDER not in r.node.decision.faults and r.node.decision.state.name == "ACTIVE"
    finally:
        r.close()
