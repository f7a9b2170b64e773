"""palsctl replay: a candump log (a bench's bus.log) reaches a daemon in another
process. ``--daemon`` starts ``palsctl run`` on a private bus (vcan0, else
udp_multicast in a private network namespace) and replays into it from a third
process; the daemon's stop line counts the frames it decoded per message."""

import re
import subprocess
from pathlib import Path

import can
import pytest

from helpers import PALSCTL
from palsctl.bus.codec import BusCodec
from palsctl.bus.netns import netns_available
from palsctl.bus.replay import read_log
from palsctl.bus.transport import vcan_available
from plant_sim.bench.node import PlantNode
from plant_sim.scenarios.manoeuvres import StepSteer

STEPS = 250          # the node's progress callback comes every 250 steps: 0.5 s of bus at 2 ms


def bus_log(path: Path, vehicle) -> None:
    """A plant node's bus as the bench logs it (can.Logger, frames stamped with
    the simulated time), 0.5 s of it: the plant on its real-time clock with no
    controller on the bus (nothing to answer; the log only needs its frames)."""
    bus = can.Bus(interface="virtual", channel="replay-log")
    node = PlantNode(vehicle, StepSteer(), bus, clock="realtime")
    with can.Logger(str(path)) as logger:
        node.listeners.append(logger)
        node.run(progress=lambda share: node.request_stop() if share > 0 else None)
    bus.shutdown()


@pytest.mark.slow
@pytest.mark.skipif(not (vcan_available("vcan0") or netns_available()),
                    reason="needs vcan0 or a private network namespace")
def test_a_replayed_bus_log_reaches_a_daemon_in_another_process(pals, tmp_path):
    log = tmp_path / "bus.log"
    bus_log(log, pals)
    codec = BusCodec()
    want: dict = {}
    for _, frame_id, _ in read_log(codec, log):
        name = codec.by_id(frame_id).name
        want[name] = want.get(name, 0) + 1
    assert want["Ride_Height"] >= STEPS and "Rocker_Torque_Cmd" not in want
    out = subprocess.run([PALSCTL, "replay", str(log), "--daemon"], capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stderr
    print("\n" + out.stdout)
    rows = re.findall(r"^\s+(\w+)\s+replayed\s+(\d+)\s+decoded by the daemon\s+(\d+)$", out.stdout, re.M)
    assert {name: int(sent) for name, sent, _ in rows} == want        # every frame of the log went out
    assert {name: int(got) for name, _, got in rows} == want         # and the daemon decoded every one
    assert "stopped (no trigger frame for" in out.stdout
