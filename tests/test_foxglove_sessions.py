"""palsctl foxglove under many sessions of an independent client (the
``websockets`` library speaking the Foxglove WebSocket protocol, not the SDK):
in each of 20 consecutive sessions every daemon channel is advertised at once
(events included, before any event), the subscriptions are accepted whenever
they are sent (at once or up to 0.5 s later), and every channel delivers."""

import asyncio
import json
import struct
import subprocess
import time

import pytest

from helpers import PALSCTL, daemon_config, DaemonProcess
from palsctl.telemetry.foxglove_bridge import DAEMON_KEYS
from palsctl.telemetry.zenoh_io import connect, free_loopback_port, put_json

SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA = 0x01
SESSIONS = 20
TOPICS = {f"/pals/pals-suv/{k}" for k in DAEMON_KEYS}


async def session(url: str, delay: float, poke, timeout: float = 15.0) -> dict:
    """One client session: wait for every topic in TOPICS to be advertised,
    subscribe to them after ``delay`` s, ``poke()`` (an event over zenoh, every
    0.5 s until one arrives), then wait for a message on each. Returns what it saw."""
    from websockets.asyncio.client import connect as ws_connect

    async with ws_connect(url, subprotocols=[SUBPROTOCOL], max_size=None) as ws:
        channels, got, errors = {}, set(), []
        subs: dict = {}
        advertised_at = None
        next_poke = 0.0
        end = time.monotonic() + timeout
        while time.monotonic() < end and (len(subs) < len(TOPICS) or got != set(subs.values())):
            if advertised_at is None and TOPICS <= set(channels):
                advertised_at = time.monotonic()
            if advertised_at is not None and not subs and time.monotonic() >= advertised_at + delay:
                subs = {i + 1: t for i, t in enumerate(sorted(TOPICS))}
                await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                    {"id": i, "channelId": channels[t]["id"]} for i, t in subs.items()]}))
            if subs and time.monotonic() >= next_poke and not any(t.endswith("/events") for t in got):
                poke()                      # again until it arrives: a put is best effort (congestion DROP)
                next_poke = time.monotonic() + 0.5
            try:
                msg = await asyncio.wait_for(ws.recv(), timeout=0.05)
            except asyncio.TimeoutError:
                continue
            if isinstance(msg, str):
                doc = json.loads(msg)
                if doc["op"] == "advertise":
                    channels.update({c["topic"]: c for c in doc["channels"]})
                elif doc["op"] == "status":
                    errors.append(doc.get("message", ""))
            elif msg[0] == MESSAGE_DATA:
                sid = struct.unpack_from("<I", msg, 1)[0]
                got.add(subs.get(sid, f"unknown subscription {sid}"))
        return {"advertised": set(channels) & TOPICS, "subscribed": set(subs.values()), "got": got,
                "errors": errors}


@pytest.mark.slow
def test_every_channel_advertised_and_subscribed_in_20_sessions(tmp_path):
    port, ws_port = free_loopback_port(), free_loopback_port()
    with DaemonProcess(daemon_config(tmp_path, port, "foxsessions")):
        bridge = subprocess.Popen([PALSCTL, "foxglove", "--connect", f"tcp/127.0.0.1:{port}", "--port", str(ws_port)],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        z = connect([f"tcp/127.0.0.1:{port}"], seconds=30)
        seq = iter(range(10**6))
        try:
            line = bridge.stdout.readline()
            assert f"ws://127.0.0.1:{ws_port}" in line, line
            results = []
            for i in range(SESSIONS):
                delay = 0.5 * (i % 5) / 4          # 0, 0.125, ... 0.5 s between advertise and subscribe
                poke = lambda: put_json(z, "pals/pals-suv", "events",                      # noqa: E731
                                        {"t_ns": 0, "level": "info", "message": "test poke", "name": "test"}, next(seq))
                results.append(asyncio.run(session(f"ws://127.0.0.1:{ws_port}", delay, poke)))
        finally:
            z.close()
            bridge.terminate()
            bridge.communicate(timeout=30)
    bad = {i: {"not advertised": sorted(TOPICS - r["advertised"]), "not subscribed": sorted(TOPICS - r["subscribed"]),
               "no data": sorted(TOPICS - r["got"]), "errors": r["errors"]}
           for i, r in enumerate(results) if not (r["advertised"] == r["subscribed"] == r["got"] == TOPICS)
           or r["errors"]}
    print(f"\n{SESSIONS} sessions: {SESSIONS - len(bad)} with every channel advertised, subscribed and delivering")
    assert not bad, bad
