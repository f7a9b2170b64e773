"""The bench node's Actuator_Health, read back from the bus: an over-current
trip of a drive is OVERCURRENT on the next frame, even when the drive restarted
long before it went out, and clears on the frame after (the DBC's FaultFL
comment). The node runs its own lockstep loop in a thread on the in-process
virtual bus; the test is its controller, answering every sensor set, so the
plant steps only when the test lets it."""

import itertools
import threading

import can

from helpers import CODEC, CONTRACT
from palsctl.bus.port import BusPort
from plant_sim.bench.node import PlantNode
from plant_sim.study.loop import Straight
from plant_sim.vehicle import layout as L
from plant_sim.vehicle.params import load_vehicle

_channels = itertools.count()
BOUND_S = 300.0            # [s] wall: the longest silence of the node (numba's first compile on a loaded machine)
CORNER = "FR"


def test_an_overcurrent_trip_is_reported_on_the_next_actuator_health_and_clears():
    """A current spike of 1.5 x the trip level on FR at t = 20 ms (sensor set 10):
    the drive trips to its active short circuit and restarts within a few ms
    (L / R = 3 ms). Actuator_Health goes out every 100 ms (sets 0, 50, 100, 150):
    OK at 0 s, FR OVERCURRENT and the others OK at 0.1 s (the drive back in
    control by then), all OK at 0.2 s and 0.3 s."""
    ch = f"node-health-{next(_channels)}"
    plant_bus, ctl_bus = can.Bus(interface="virtual", channel=ch), can.Bus(interface="virtual", channel=ch)
    vehicle = load_vehicle("pals")
    node = PlantNode(vehicle, Straight(0.35), plant_bus, lockstep_wait=BOUND_S)
    i = CONTRACT.corners.index(CORNER)
    act = node.plant.act
    result, health, state_before_report = {}, [], {}
    th = threading.Thread(target=lambda: result.setdefault("r", node.run()), daemon=True)
    peer = BusPort.for_node(ctl_bus, CODEC, "PALSCTL")
    zero = CONTRACT.torque_values((0.0, 0.0, 0.0, 0.0))
    k, idle = 0, 0
    try:
        th.start()
        while th.is_alive():
            msg = peer.recv(1.0)
            if msg is None:
                idle += 1
                assert idle < BOUND_S, f"no frame from the node for {BOUND_S:.0f} s"
                continue
            idle = 0
            spec = CODEC.by_id(msg.arbitration_id)
            if spec.name == "Actuator_Health":
                health.append((k, CODEC.decode_spec(spec, msg.data)))
            elif spec.name == CONTRACT.trigger:
                # the node waits for this set's command before it steps the plant: its state is ours to touch
                if k == 10:
                    act[i, L.A_IQ] = 1.5 * vehicle.actuator.overcurrent_trip
                if k == 49:
                    state_before_report.update(tripped=act[i, L.A_TRIPPED], trips=act[i, L.A_TRIPS])
                peer.send("Rocker_Torque_Cmd", zero)
                k += 1
        th.join(BOUND_S)
    finally:
        plant_bus.shutdown()
        ctl_bus.shutdown()
    assert "r" in result, "the node's run ended"
    assert state_before_report == {"tripped": 0.0, "trips": 1.0}, "one trip, restarted before the next report"
    over = CONTRACT.actuator_fault_bits["OVERCURRENT"]
    faults = {k: {c: v[f"Fault{c}"] for c in CONTRACT.corners} for k, v in health}
    assert sorted(faults) == [0, 50, 100, 150]
    ok = dict.fromkeys(CONTRACT.corners, 0)
    assert faults[0] == ok
    assert faults[50] == {**ok, CORNER: over}, "the trip, on the next frame"
    assert faults[100] == ok and faults[150] == ok, "cleared: the drive restarted, no new trip"
    assert result["r"].meta["overcurrent_trips"] == [1 if c == CORNER else 0 for c in CONTRACT.corners]
