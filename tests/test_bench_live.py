"""``plant-sim bench --live``: the bench watchable while it runs. A Foxglove
client (independent: websockets) connecting to the printed URL sees the daemon's
and the plant's channels at once and gets data on them; Ctrl-C ends the run
early and the recording is still whole (the plant's end marker with the time
reached, every declared topic within 1 %)."""

import asyncio
import json
import queue
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from palsctl.telemetry.recorder import check
from palsctl.telemetry.zenoh_io import free_loopback_port

PLANT_SIM = str(Path(sys.executable).with_name("plant-sim"))
WANT = {f"/pals/pals-suv/{k}" for k in ("plant/truth", "telemetry/estimate", "status")}


async def watch(url: str, timeout: float = 120.0, reached_s: float = 0.2) -> set:
    """Subscribe to WANT once advertised; return the topics that delivered, once
    each has and the plant's messages are stamped past ``reached_s`` of
    simulated time (a loaded machine can take seconds to start the clock: a
    Ctrl-C before that ends a run that never began)."""
    from websockets.asyncio.client import connect

    async with connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None) as ws:
        channels, subs, got, latest = {}, {}, set(), 0
        end = time.monotonic() + timeout
        while time.monotonic() < end and (got != WANT or latest <= reached_s * 1e9):
            msg = await asyncio.wait_for(ws.recv(), timeout=max(0.1, end - time.monotonic()))
            if isinstance(msg, str):
                doc = json.loads(msg)
                if doc["op"] == "advertise":
                    channels.update({c["topic"]: c["id"] for c in doc["channels"]})
                    if not subs and WANT <= set(channels):
                        subs = {i + 1: t for i, t in enumerate(sorted(WANT))}
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                            {"id": i, "channelId": channels[t]} for i, t in subs.items()]}))
            elif msg[0] == 0x01:           # message data: op, subscription id (u32), log time (u64 ns), payload
                sub = struct.unpack_from("<I", msg, 1)[0]
                got.add(subs[sub])
                if subs[sub].endswith("plant/truth"):        # the payload's stamp: the bench's simulated time
                    latest = max(latest, json.loads(bytes(msg[13:]))["t_ns"])
        return got


@pytest.mark.slow
def test_live_bench_serves_foxglove_and_ends_on_ctrl_c(tmp_path):
    fox, zport = free_loopback_port(), free_loopback_port()
    proc = subprocess.Popen([PLANT_SIM, "bench", "--live", "-m", "standstill", "--mode", "PID", "--out", str(tmp_path),
                             "--foxglove-port", str(fox), "--zenoh-port", str(zport)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: queue.Queue = queue.Queue()
    reader = threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout] + [lines.put(None)], daemon=True)
    reader.start()
    seen = []
    try:
        while not seen or seen[-1] is not None and "ws://" not in seen[-1]:
            seen.append(lines.get(timeout=120))         # the URL is printed once the daemon and plant run
        assert seen[-1] is not None and f"ws://127.0.0.1:{fox}" in seen[-1], seen
        got = asyncio.run(watch(f"ws://127.0.0.1:{fox}"))
        proc.send_signal(signal.SIGINT)          # Ctrl-C: the run ends early, normally
        proc.wait(timeout=300)
        reader.join(timeout=30)                  # its output read to the end (a None last)
        while seen[-1] is not None:
            seen.append(lines.get(timeout=30))
        out = "".join(seen[:-1])
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
    assert got == WANT
    assert proc.returncode == 0, out
    assert "outcome:" in out and "Traceback" not in out
    (rec,) = sorted(tmp_path.glob("bench-*/pals-*.mcap"))
    c = check(rec)
    assert c["problems"] == [], c["problems"]
    (run,) = c["declared"]
    assert run["ended"] and 0 < run["duration_s"] < run["declared_duration_s"], run
    print(f"\nlive bench: ended by Ctrl-C at {run['duration_s']:.2f} of {run['declared_duration_s']:.1f} s simulated; "
          + ", ".join(f"{t.split('/', 3)[3]}: {v['count']}" for t, v in run["topics"].items()))
