"""``palsctl foxglove``: the live zenoh telemetry in Foxglove, over the WebSocket
protocol the foxglove-sdk serves (subprotocol ``foxglove.sdk.v1``).

Every ``pals/<vid>/**`` key becomes one channel, topic ``/`` + key, with the
same JSON schema the recorder writes (``schemas``): a layout made on a
recording works live and the other way round. The daemon's keys (events
included) of the configured vehicle are advertised from the start, before any
sample: a client that connects early subscribes to every panel's topic at
once; keys of other vehicles get their channel with their first sample. Payloads are passed through as
they arrived (already JSON); ``log_time`` is CLOCK_REALTIME on receipt, as in
the recorder. The bridge is a zenoh client, so it survives daemon restarts;
the daemon's liveliness token drives a status banner in Foxglove ("daemon
gone"). Needs the ``tools`` extra (foxglove-sdk): a daemon on an ECU does not.
"""

from __future__ import annotations

import json
import logging
import threading
import time

from .schemas import parse, schema_for

log = logging.getLogger("palsctl.foxglove")

DAEMON_KEYS = ("telemetry/estimate", "telemetry/torque", "telemetry/loop", "status", "events")
PLANT_KEYS = ("plant/manoeuvre", "plant/truth", "plant/summary")


class FoxgloveBridge:
    """zenoh subscriber -> foxglove-sdk channels on a WebSocket server at ``host:port``
    (``port`` 0: any free port, see ``.port``)."""

    def __init__(self, session, vehicle_id: str = "*", host: str = "127.0.0.1", port: int = 8765,
                 advertise: dict | None = None):
        """``advertise``: vehicle id -> key suffixes whose channels exist from the
        start (``DAEMON_KEYS``, the plant's too on a bench), so a client sees
        them all at once, events included, whatever has been published yet."""
        import foxglove
        from foxglove.websocket import StatusLevel

        self._foxglove = foxglove
        self._warning = StatusLevel.Warning
        self.context = foxglove.Context()
        self.channels: dict = {}
        self.forwarded = 0
        self._lock = threading.Lock()
        for vid, keys in (advertise or {}).items():      # before the server: its first client sees every one
            for key in keys:
                self._channel(f"/pals/{vid}/{key}", key)
        self.server = foxglove.start_server(name="palsctl", host=host, port=port, context=self.context)
        self.port = self.server.port
        self.session = session
        self._sub = session.declare_subscriber(f"pals/{vehicle_id}/**", self._on_sample)
        self._alive = session.liveliness().declare_subscriber(f"pals/{vehicle_id}/alive/*", self._on_alive,
                                                              history=True)

    def _channel(self, topic: str, suffix: str):
        with self._lock:
            ch = self.channels.get(topic)
            if ch is None:
                schema = schema_for(suffix)
                fx = self._foxglove
                ch = fx.Channel(topic, message_encoding="json", context=self.context,
                                schema=fx.Schema(name=schema["title"], encoding="jsonschema",
                                                 data=json.dumps(schema).encode()))
                self.channels[topic] = ch
            return ch

    def _on_sample(self, sample) -> None:
        key = str(sample.key_expr)
        parts = key.split("/", 2)
        if len(parts) < 3:
            return
        payload = sample.payload.to_bytes()
        if parse(payload) is None:      # not telemetry (a mode request's bare name)
            return
        self._channel("/" + key, parts[2]).log(payload, log_time=time.time_ns())
        self.forwarded += 1

    def _on_alive(self, sample) -> None:
        import zenoh

        key = str(sample.key_expr)
        vid, who = key.split("/")[1], key.rsplit("/", 1)[-1]       # pals/<vid>/alive/<palsctl | recorder | ...>
        what = "daemon" if who == "palsctl" else who
        if sample.kind == zenoh.SampleKind.DELETE:
            log.warning("%s: %s gone (liveliness token dropped)", key, what)
            self.server.publish_status(f"{who} on {vid}: {what} gone", self._warning, f"alive-{vid}-{who}")
        else:
            log.info("%s: %s alive", key, what)
            self.server.remove_status([f"alive-{vid}-{who}"])

    def app_url(self) -> str:
        return self.server.app_url() or f"ws://127.0.0.1:{self.port}"

    def close(self) -> None:
        self._sub.undeclare()
        self._alive.undeclare()
        self.server.stop()
