"""palsctl foxglove: a real WebSocket client speaking the protocol the SDK
serves (foxglove.sdk.v1) sees one channel per zenoh key, topic '/' + key, with
the recorder's schemas, and receives the estimate telemetry."""

import asyncio
import json
import struct
import subprocess
import time
from pathlib import Path

import pytest

from helpers import PALSCTL, daemon_config, DaemonProcess
from palsctl.telemetry.schemas import SCHEMAS
from palsctl.telemetry.zenoh_io import free_loopback_port

SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA = 0x01       # server -> client binary opcode: u32 subscription id, u64 log time, payload


async def collect(url: str, topic: str, seconds: float) -> dict:
    """Connect, subscribe to ``topic`` once it is advertised, collect for ``seconds``."""
    from websockets.asyncio.client import connect

    async with connect(url, subprotocols=[SUBPROTOCOL], max_size=None) as ws:
        assert ws.subprotocol == SUBPROTOCOL
        channels, messages, first = {}, [], None
        end = time.monotonic() + 60.0
        while time.monotonic() < end:
            msg = await asyncio.wait_for(ws.recv(), timeout=max(0.1, end - time.monotonic()))
            if isinstance(msg, str):
                doc = json.loads(msg)
                if doc["op"] == "advertise":
                    for ch in doc["channels"]:
                        channels[ch["topic"]] = ch
                        if ch["topic"] == topic:
                            await ws.send(json.dumps({"op": "subscribe",
                                                      "subscriptions": [{"id": 1, "channelId": ch["id"]}]}))
            elif msg[0] == MESSAGE_DATA:
                sub, log_time = struct.unpack_from("<IQ", msg, 1)
                assert sub == 1
                messages.append((time.monotonic(), log_time, json.loads(msg[13:])))
                if first is None:
                    first = time.monotonic()
                    end = first + seconds
        return {"channels": channels, "messages": messages}


@pytest.mark.slow
def test_bridge_serves_the_estimate_channel(tmp_path):
    port = free_loopback_port()
    ws_port = free_loopback_port()
    topic = "/pals/pals-suv/telemetry/estimate"
    with DaemonProcess(daemon_config(tmp_path, port, "fox")):
        bridge = subprocess.Popen([PALSCTL, "foxglove", "--connect", f"tcp/127.0.0.1:{port}", "--port", str(ws_port),
                                   "--seconds", "60"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            line = bridge.stdout.readline()
            assert f"ws://127.0.0.1:{ws_port}" in line, line + bridge.stderr.read()
            got = asyncio.run(collect(f"ws://127.0.0.1:{ws_port}", topic, seconds=3.0))
        finally:
            bridge.terminate()
            out, err = bridge.communicate(timeout=30)
    assert bridge.returncode == 0, err
    ch = got["channels"][topic]
    assert ch["encoding"] == "json" and ch["schemaEncoding"] == "jsonschema" and ch["schemaName"] == "pals.Estimate"
    assert json.loads(ch["schema"]) == SCHEMAS["telemetry/estimate"]
    assert got["channels"]["/pals/pals-suv/status"]["schemaName"] == "pals.Status"
    msgs = got["messages"]
    assert len(msgs) > 50
    for _, log_time, m in msgs:
        assert {"t_ns", "wall_ns", "seq", "roll", "pitch", "ay_meas", "ay_est", "speed"} <= set(m)
        assert m["wall_ns"] <= log_time           # the bridge stamps receipt on the same wall clock
    span = msgs[-1][0] - msgs[0][0]
    print(f"\nfoxglove bridge: {len(msgs)} messages on {topic} in {span:.2f} s = {(len(msgs) - 1) / span:.0f} /s "
          "(daemon telemetry.rate_hz = 200)")
    assert "forwarded" in out


def test_shipped_layout_refers_to_fields_the_schemas_have():
    """Every message path of palsctl/data/foxglove-layout.json names a topic and a
    field that exist (a renamed field would leave an empty plot)."""
    import re
    layout = json.loads((Path(__file__).resolve().parent.parent / "palsctl" / "data" / "foxglove-layout.json")
                        .read_text())
    panels = layout["configById"]
    paths = [p["value"] for cfg in panels.values() for p in cfg.get("paths", [])]
    assert len(paths) >= 17      # roll/pitch vs truth, ay x3, 4 corners x 2 torques, state, mode
    for path in paths:
        m = re.fullmatch(r"/pals/pals-suv/(?P<key>[a-z/]+)\.(?P<field>\w+)(\[[0-3]\])?(\.@degrees)?", path)
        assert m, path
        assert m["field"] in SCHEMAS[m["key"]]["properties"], path
    logs = [cfg for pid, cfg in panels.items() if pid.startswith("RosOut!")]
    assert [c["topicToRender"] for c in logs] == ["/pals/pals-suv/events"]
    assert SCHEMAS["events"]["title"] == "foxglove.Log"

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])
    assert sorted(leaves(layout["layout"])) == sorted(panels)
