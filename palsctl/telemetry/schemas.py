"""JSON Schemas of the telemetry payloads, one per key (DESIGN.md s4). MCAP
channels carry them so recordings open and plot in Foxglove; the events key is
shaped like foxglove.Log."""

from __future__ import annotations

NUM = {"type": ["number", "null"]}
ARR4 = {"type": "array", "items": NUM, "minItems": 4, "maxItems": 4}
BASE = {"t_ns": {"type": "integer"}, "seq": {"type": "integer"}}


def _obj(title, props, required):
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title, "type": "object",
            "properties": {**BASE, **props}, "required": ["t_ns", "seq", *required]}


SCHEMAS = {
    "telemetry/estimate": _obj("pals.Estimate", {
        k: NUM for k in ("ax_meas", "ay_meas", "ax_est", "ay_est", "roll", "pitch", "roll_rate", "pitch_rate",
                         "yaw_rate", "speed")}, ["ay_meas", "ay_est", "roll", "pitch"]),
    "telemetry/torque": _obj("pals.Torque", {"ff": ARR4, "pid": ARR4, "commanded": ARR4, "measured": ARR4},
                             ["ff", "pid", "commanded", "measured"]),
    "telemetry/loop": _obj("pals.Loop", {
        "cycles": {"type": "integer"}, "overruns": {"type": "integer"}, "compute_us": NUM,
        "wake_latency_us": NUM, "telemetry_dropped": {"type": "integer"}, "crc_errors": {"type": "integer"},
        "counter_errors": {"type": "integer"}, "unknown_ids": {"type": "integer"}},
        ["cycles", "overruns", "telemetry_dropped"]),
    "status": _obj("pals.Status", {
        "state": {"enum": ["INIT", "ACTIVE", "DEGRADED", "SAFE", "FAULT"]},
        "mode": {"enum": ["OFF", "PID", "FF_PID", "FF_SS_PID"]},
        "requested_mode": {"enum": ["OFF", "PID", "FF_PID", "FF_SS_PID"]},
        "faults": {"type": "array", "items": {"type": "string"}}, "scale": NUM,
        "overruns": {"type": "integer"}, "cycles": {"type": "integer"}},
        ["state", "mode", "faults"]),
    "plant/truth": _obj("pals.PlantTruth", {
        **{k: NUM for k in ("roll", "pitch", "ax", "ay", "vx", "yaw_rate", "steer")},
        "fz": ARR4, "torque_applied": ARR4}, ["roll", "pitch", "ay", "fz"]),
    "plant/summary": {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": "pals.PlantSummary",
                      "type": "object", "required": ["t_ns", "manoeuvre", "rolled_over"],
                      "properties": {"t_ns": {"type": "integer"}, "manoeuvre": {"type": "string"},
                                     "rolled_over": {"type": "boolean"}, "roll_rms_deg": NUM}},
    "events": _obj("foxglove.Log-like", {
        "level": {"enum": ["info", "warning", "error"]}, "message": {"type": "string"},
        "name": {"type": "string"}}, ["level", "message", "name"]),
}
