"""The bus port: what it lets through, what it counts, when a receive error is
fatal; the one send path."""

import itertools

import can
import pytest

from palsctl.bus.port import BusPort
from palsctl.bus.receive import FrameResult, Receiver, Transmitter
from palsctl.errors import BusFatalError
from helpers import CODEC

_ch = itertools.count()
IMU = CODEC.spec("IMU_Accel")
CMD = CODEC.spec("Rocker_Torque_Cmd")


@pytest.fixture
def pair():
    ch = f"port-{next(_ch)}"
    a, b = can.Bus(interface="virtual", channel=ch), can.Bus(interface="virtual", channel=ch)
    yield BusPort.for_node(a, CODEC, "PALSCTL"), b
    a.shutdown()
    b.shutdown()


def imu_frame(is_extended_id=False, **kw):
    data = Transmitter(CODEC).payload("IMU_Accel", {"AccelX": 1.0, "AccelY": 2.0, "AccelZ": 9.81})
    return can.Message(arbitration_id=IMU.frame_id, data=data, is_extended_id=is_extended_id, **kw)


def test_only_standard_data_frames_of_others_get_through(pair):
    port, peer = pair
    peer.send(imu_frame(is_extended_id=True))          # 0x100 as a 29-bit ID: not the contract's 0x100
    peer.send(can.Message(arbitration_id=IMU.frame_id, is_extended_id=False, is_remote_frame=True))
    peer.send(can.Message(arbitration_id=0, is_error_frame=True))
    peer.send(can.Message(arbitration_id=CMD.frame_id, data=bytes(8), is_extended_id=False))   # our ID, not sent by us
    peer.send(imu_frame())
    rx = Receiver.for_node(CODEC, "PALSCTL")
    assert port.drain(rx, 0.0) == 1
    assert rx.states["IMU_Accel"].accepted == 1
    assert (port.extended, port.remote_frames, port.error_frames, port.foreign, port.received) == (1, 1, 1, 1, 1)
    assert port.echoes == 0, "a frame with our ID whose bytes we never sent is a foreign sender's"


class Flaky:
    """A bus whose recv raises ``errors`` times (None: for good), then reads the inner bus."""

    def __init__(self, inner, errors):
        self.inner, self.errors = inner, errors

    def recv(self, timeout=None):
        if self.errors is None or self.errors > 0:
            if self.errors is not None:
                self.errors -= 1
            raise can.CanOperationError("could not unpack received message")
        return self.inner.recv(timeout)


def test_one_bad_datagram_is_counted_and_reading_goes_on(pair):
    port, peer = pair
    flaky = BusPort(Flaky(port.bus, 1), CODEC)
    peer.send(imu_frame())
    assert flaky.recv(0.0) is None and flaky.receive_errors == 1       # this poll failed
    msg = flaky.recv(1.0)
    assert msg is not None and msg.arbitration_id == IMU.frame_id
    assert "could not unpack" in flaky.last_receive_error


def test_receive_errors_that_persist_are_fatal(pair):
    port, _ = pair
    flaky = BusPort(Flaky(port.bus, None), CODEC, fatal_after_s=0.02)
    with pytest.raises(BusFatalError, match="receive keeps failing"):
        flaky.recv(1.0)                                  # a blocking read on a dead interface
    polls = BusPort(Flaky(port.bus, None), CODEC, fatal_after_s=0.02)
    with pytest.raises(BusFatalError):
        for _ in range(100000):                          # the loop's non-blocking polls, cycle after cycle
            polls.recv(0.0)
    assert polls.receive_errors > 1


def test_one_send_path_with_e2e_and_no_raise(pair):
    port, peer = pair
    assert port.send("Rocker_Torque_Cmd", {s: 10.0 for s in CMD.signals})
    msg = peer.recv(1.0)
    assert msg.arbitration_id == CMD.frame_id and not msg.is_extended_id
    rx = Receiver(CODEC, ("Rocker_Torque_Cmd",))
    assert rx.on_frame(msg.arbitration_id, msg.data, 0.0) == FrameResult.ACCEPTED

    class Full:
        def send(self, msg, timeout=None):
            raise can.CanOperationError("Transmit buffer full")

    full = BusPort(Full(), CODEC)
    assert not full.send("Rocker_Torque_Cmd", {s: 0.0 for s in CMD.signals}) and full.tx_errors == 1


def test_listeners_get_time_and_direction(pair):
    port, peer = pair
    seen = []

    class Listener:
        def on_message_received(self, msg):
            seen.append((msg.timestamp, msg.is_rx, msg.arbitration_id))

    port.listeners.append(Listener())
    port.send("Controller_Status", {"Mode": 0, "State": 0, "Faults": 0, "Overruns": 0, "LostCorners": 0}, t=1.5)
    peer.send(imu_frame())
    port.recv(1.0, t=1.502)
    assert seen == [(1.5, False, CODEC.spec("Controller_Status").frame_id), (1.502, True, IMU.frame_id)]


def test_drain_counts_good_frames_towards_leaving_bus_off(pair):
    """The drain's inline path for plain data frames still feeds the CAN state:
    a bus-off controller is taken as back after BACK_AFTER_FRAMES good frames."""
    from palsctl.bus.canerror import BACK_AFTER_FRAMES, BUS_OFF
    port, peer = pair
    port.can.state = BUS_OFF
    rx = Receiver.for_node(CODEC, "PALSCTL")
    for _ in range(BACK_AFTER_FRAMES - 1):
        peer.send(imu_frame())
    assert port.drain(rx, 0.0) == BACK_AFTER_FRAMES - 1 and port.can.state == BUS_OFF
    peer.send(imu_frame())
    assert port.drain(rx, 0.0) == 1 and port.can.state != BUS_OFF
    assert port.received == BACK_AFTER_FRAMES
