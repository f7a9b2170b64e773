"""``palsctl record``: zenoh -> MCAP, one channel per key with its JSON schema
(Foxglove opens and plots the files; the events channel is foxglove.Log-shaped).

Small zstd chunks (``chunk_bytes``, default 32 KiB: a fraction of a second of
full-rate telemetry) are flushed as they fill, so a recorder killed with SIGKILL
leaves a file the mcap reader opens, missing at most the last chunk. Files
rotate by size and age. ``check`` summarises a recording: topics, counts, gaps.
"""

from __future__ import annotations

import json
import logging
import signal
import threading
import time
from collections import defaultdict
from pathlib import Path

from mcap.writer import CompressionType, Writer

from ..config import TelemetryConfig
from .schemas import SCHEMAS
from .zenoh_io import open_with_retry, zenoh_config

log = logging.getLogger("palsctl.record")


def _schema_for(key_suffix: str) -> dict:
    return SCHEMAS.get(key_suffix, {"type": "object", "title": key_suffix})


class McapFile:
    """One MCAP file: channels registered on first use."""

    def __init__(self, path: Path, chunk_bytes: int):
        self.path = path
        self._fh = path.open("wb")
        self.writer = Writer(self._fh, chunk_size=chunk_bytes, compression=CompressionType.ZSTD)
        self.writer.start(profile="", library="palsctl-record")
        self.channels: dict = {}
        self.count = 0
        self.opened = time.monotonic()
        self._flushed = self.opened

    def write(self, topic: str, suffix: str, payload: bytes, log_time_ns: int, pub_time_ns: int) -> None:
        ch = self.channels.get(topic)
        if ch is None:
            schema = _schema_for(suffix)
            sid = self.writer.register_schema(name=schema.get("title", suffix), encoding="jsonschema",
                                              data=json.dumps(schema).encode())
            ch = self.writer.register_channel(topic=topic, message_encoding="json", schema_id=sid)
            self.channels[topic] = ch
        self.writer.add_message(channel_id=ch, log_time=log_time_ns, data=payload, publish_time=pub_time_ns)
        self.count += 1
        now = time.monotonic()
        if now - self._flushed >= 0.2:      # finished chunks reach the OS within 0.2 s
            self._fh.flush()
            self._flushed = now

    @property
    def size(self) -> int:
        return self._fh.tell()

    def close(self) -> None:
        self.writer.finish()
        self._fh.close()


class Recorder:
    def __init__(self, telemetry: TelemetryConfig, vehicle_id: str, out_dir: Path, chunk_bytes: int = 32 * 1024,
                 rotate_bytes: int = 256 * 1024 * 1024, rotate_seconds: float = 3600.0, connect=None):
        self.prefix = f"pals/{vehicle_id}"
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.chunk_bytes, self.rotate_bytes, self.rotate_seconds = chunk_bytes, rotate_bytes, rotate_seconds
        conf = zenoh_config(telemetry)
        if not telemetry.zenoh_config:
            conf.insert_json5("mode", '"client"' if connect else json.dumps(telemetry.mode))
            conf.insert_json5("listen/endpoints", "[]")
            conf.insert_json5("connect/endpoints", json.dumps(list(connect or telemetry.connect or telemetry.listen)))
        self.session = open_with_retry(conf, 15.0)
        self._lock = threading.Lock()
        self.file = None
        self.files: list[Path] = []
        self.received = 0
        self._rotate()
        self._sub = self.session.declare_subscriber(f"{self.prefix}/**", self._on_sample)

    def _rotate(self) -> None:
        if self.file is not None:
            self.file.close()
        path = self.out_dir / f"pals-{time.strftime('%Y%m%d-%H%M%S')}-{len(self.files):03d}.mcap"
        self.file = McapFile(path, self.chunk_bytes)
        self.files.append(path)
        log.info("recording to %s", path)

    def _on_sample(self, sample) -> None:
        key = str(sample.key_expr)
        suffix = key[len(self.prefix) + 1:] if key.startswith(self.prefix + "/") else key
        payload = sample.payload.to_bytes()
        now = time.time_ns()
        try:
            pub = int(json.loads(payload).get("t_ns", now))
        except (ValueError, AttributeError):
            pub = now
        with self._lock:
            self.file.write(key, suffix, payload, now, pub)
            self.received += 1
            if self.file.size >= self.rotate_bytes or time.monotonic() - self.file.opened >= self.rotate_seconds:
                self._rotate()

    def close(self) -> None:
        self._sub.undeclare()
        self.session.close()
        with self._lock:
            if self.file is not None:
                self.file.close()
                self.file = None


def run(recorder: Recorder, seconds: float | None = None) -> None:
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    stop.wait(seconds)
    recorder.close()


def read_messages(path: str | Path):
    """Yield (topic, schema dict, log_time_ns, payload bytes) of every complete
    message, also from a file whose writer was killed (no summary section, a
    truncated last record): reading stops at the damaged tail."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Chunk, Message, Schema
    from mcap.stream_reader import StreamReader

    schemas, channels = {}, {}
    with open(path, "rb") as fh:
        try:
            for rec in StreamReader(fh, emit_chunks=False).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = json.loads(rec.data) if rec.data else {}
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    ch = channels[rec.channel_id]
                    yield ch.topic, schemas.get(ch.schema_id, {}), rec.log_time, rec.data
                elif isinstance(rec, Chunk):
                    pass
        except (McapError, EOFError, ValueError) as exc:
            log.warning("%s: stopped at a damaged or truncated record (%s)", path, type(exc).__name__)


def check(path: str | Path) -> dict:
    """Topics, message counts and the largest gap between messages per topic."""
    stats: dict = defaultdict(lambda: {"count": 0, "first": None, "last": None, "max_gap_s": 0.0})
    for topic, _, log_time, _ in read_messages(path):
        s = stats[topic]
        t = log_time / 1e9
        if s["last"] is not None:
            s["max_gap_s"] = max(s["max_gap_s"], t - s["last"])
        s["first"] = t if s["first"] is None else s["first"]
        s["last"] = t
        s["count"] += 1
    return {k: {"count": v["count"], "duration_s": (v["last"] - v["first"]) if v["count"] else 0.0,
                "max_gap_s": v["max_gap_s"]} for k, v in sorted(stats.items())}
