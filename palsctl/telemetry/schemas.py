"""JSON Schemas of the telemetry payloads, one per key (DESIGN.md s4).

The MCAP recorder and the Foxglove bridge carry them on their channels, so
recordings and live views open and plot in Foxglove. Every field has a
``description`` and a ``unit`` (an annotation keyword: SI, ``1`` for counts and
ratios, ``ns`` for stamps). Corner arrays are FL, FR, RL, RR.

Clocks (one domain for every process):

* ``t_ns`` -- the producer's control clock [ns]: on a lockstep bench
  (``clock = "frame"`` and the plant node) the simulated time since the run's
  start, the same in daemon and plant (the frame clock starts at 0 with the
  plant's first sensor set); otherwise CLOCK_MONOTONIC of the host, which the
  daemon's timer clock and a real-time plant node both read. The plant's
  ``plant/manoeuvre`` says which (``time_base``). Export writes it as a
  ``timestamp[ns]`` column ``t``.
* ``wall_ns`` -- CLOCK_REALTIME [ns] when the producer offered the sample,
  stamped at the publishing edge; comparable across processes and hosts with
  synchronised clocks. MCAP ``publish_time`` is ``wall_ns`` and ``log_time`` the
  recorder's CLOCK_REALTIME on receipt, so a file's timeline is wall time.

The events key is a real ``foxglove.Log`` (``timestamp`` {sec, nsec} = wall_ns,
``level`` as Foxglove's numeric LogLevel), so Foxglove's Log panel shows it.
"""

from __future__ import annotations

from ..safety import MODES, REQUESTABLE, State

DRAFT = "https://json-schema.org/draft/2020-12/schema"
CORNERS = "per corner FL, FR, RL, RR"

# Foxglove's LogLevel enum (foxglove.Log): UNKNOWN 0, DEBUG 1, INFO 2, WARNING 3, ERROR 4, FATAL 5
LOG_LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}


def num(unit: str, description: str) -> dict:
    """A number that may be null (not available: a strict-JSON NaN)."""
    return {"type": ["number", "null"], "unit": unit, "description": description}


def integer(unit: str, description: str) -> dict:
    return {"type": "integer", "unit": unit, "description": description}


def corners(unit: str, description: str) -> dict:
    return {"type": "array", "items": {"type": ["number", "null"]}, "minItems": 4, "maxItems": 4,
            "unit": unit, "description": f"{description}, {CORNERS}"}


def choice(values, description: str) -> dict:
    return {"enum": list(values), "unit": "", "description": description}


STAMPS = {
    "t_ns": integer("ns", "producer's control clock: simulated time on a lockstep bench, CLOCK_MONOTONIC otherwise"),
    "wall_ns": integer("ns", "CLOCK_REALTIME when the producer offered the sample"),
    "seq": integer("1", "per-key sequence number from 0; a gap is a sample dropped on the way"),
}


def _obj(title: str, description: str, props: dict, required) -> dict:
    return {"$schema": DRAFT, "title": title, "description": description, "type": "object",
            "properties": {**STAMPS, **props}, "required": ["t_ns", "wall_ns", "seq", *required]}


STATES = [s.name for s in State]
TIME_BASES = ("simulated", "monotonic")

SCHEMAS = {
    "telemetry/estimate": _obj("pals.Estimate", "what the controller measured and estimated, at telemetry.rate_hz", {
        "ax_meas": num("m/s^2", "longitudinal acceleration, IMU (specific force, vehicle frame)"),
        "ay_meas": num("m/s^2", "lateral acceleration, IMU, left positive"),
        "ax_est": num("m/s^2", "longitudinal acceleration the feedforward uses (estimator); null without one"),
        "ay_est": num("m/s^2", "lateral acceleration the feedforward uses (estimator); null without one"),
        "roll": num("rad", "roll angle, right side down positive"),
        "pitch": num("rad", "pitch angle, nose up positive"),
        "roll_rate": num("rad/s", "roll rate"),
        "pitch_rate": num("rad/s", "pitch rate"),
        "yaw_rate": num("rad/s", "yaw rate, left positive"),
        "speed": num("m/s", "vehicle speed"),
        "ride_height": corners("m", "suspension compression from design height (Ride_Height), compression "
                               "positive")}, ["ay_meas", "ay_est", "roll", "pitch"]),
    "telemetry/torque": _obj("pals.Torque", "low-speed-shaft rocker torques, positive pushes the body up", {
        "ff": corners("N m", "feedforward part of the proposal"),
        "pid": corners("N m", "PID part of the proposal"),
        "arb": corners("N m", "virtual anti-roll bar part of the proposal (the ladder's VIRTUAL_ARB rung)"),
        "commanded": corners("N m", "torque sent on the bus after the safety gate"),
        "measured": corners("N m", "torque the actuators report (Actuator_Status)")},
        ["ff", "pid", "commanded", "measured"]),
    "telemetry/loop": _obj("pals.Loop", "loop timing and bus health counters since start", {
        "cycles": integer("1", "cycles run"),
        "overruns": integer("1", "periods missed"),
        "compute_us": num("us", "compute time of the last cycle"),
        "wake_latency_us": num("us", "how late the last cycle woke (timer clock)"),
        "telemetry_dropped": integer("1", "samples the bounded telemetry queue dropped"),
        "crc_errors": integer("1", "received frames with a bad E2E CRC"),
        "counter_errors": integer("1", "received frames with a bad E2E counter"),
        "unknown_ids": integer("1", "received frames with an ID not in the DBC"),
        "error_frames": integer("1", "CAN error frames received (SocketCAN)"),
        "error_passive": integer("1", "times the CAN controller became error-passive"),
        "bus_off": integer("1", "times the CAN controller went bus-off (SAFE until it is back)"),
        "range_errors": integer("1", "received frames with a signal outside its believable range"),
        "receive_errors": integer("1", "bus receive calls that failed"),
        "extended": integer("1", "received frames with an extended (29-bit) ID"),
        "remote_frames": integer("1", "remote frames received"),
        "tx_errors": integer("1", "frames the bus refused to send")},
        ["cycles", "overruns", "telemetry_dropped"]),
    "status": _obj("pals.Status", "supervisor state, on change and at 1 Hz (also the status queryable)", {
        "state": choice(STATES, "supervisor state"),
        "mode": choice(MODES, "control law running: the requested mode or the degradation ladder's rung"),
        "requested_mode": choice(REQUESTABLE, "mode last requested (config, CAN or zenoh)"),
        "faults": {"type": "array", "items": {"type": "string"}, "unit": "", "description": "active fault names"},
        "scale": num("1", "torque scale of the gate, 0 (off) .. 1 (full)"),
        "overruns": integer("1", "periods missed"),
        "cycles": integer("1", "cycles run")},
        ["state", "mode", "faults"]),
    "plant/truth": _obj("pals.PlantTruth", "the simulated car's ground truth (bench only), 50 Hz", {
        "roll": num("rad", "roll angle, right side down positive"),
        "pitch": num("rad", "pitch angle, nose up positive"),
        "ax": num("m/s^2", "longitudinal acceleration at the CG"),
        "ay": num("m/s^2", "lateral acceleration at the CG, left positive"),
        "vx": num("m/s", "longitudinal speed"),
        "yaw_rate": num("rad/s", "yaw rate, left positive"),
        "steer": num("rad", "steering-wheel angle"),
        "fz": corners("N", "tyre vertical load (0 when the wheel is off the ground)"),
        "torque_applied": corners("N m", "rocker torque command the plant applied")},
        ["roll", "pitch", "ay", "fz"]),
    "plant/summary": _obj("pals.PlantSummary", "the plant node's summary at the end of a run (bench only): "
                          "the end-of-run marker `palsctl record --until-end` stops on", {
        "manoeuvre": {"type": "string", "unit": "", "description": "manoeuvre name"},
        "duration": num("s", "simulated time the run reached (shorter than declared after a rollover)"),
        "rolled_over": {"type": "boolean", "unit": "", "description": "the run ended in a rollover"},
        "roll_rms_deg": num("deg", "RMS roll angle over the run"),
        "two_wheel_lifts": {"type": "array", "unit": "[side, s, s]",
                            "description": "two-wheel lift intervals: side, start, end"},
        "lockstep_misses": integer("1", "steps without a torque command in time"),
        "command_timeouts": integer("1", "times the plant zeroed torque for a stale command")},
        ["manoeuvre", "rolled_over"]),
    "plant/manoeuvre": _obj("pals.PlantManoeuvre", "the manoeuvre the plant node starts (bench only), once per run", {
        "name": {"type": "string", "unit": "", "description": "manoeuvre name (plant-sim list)"},
        "duration": num("s", "simulated duration of the run"),
        "time_base": choice(TIME_BASES, "what every t_ns of the run counts: simulated = the lockstep bench's "
                            "simulated time from 0 (daemon on the frame clock), monotonic = CLOCK_MONOTONIC"),
        "rates_hz": {"type": "object", "unit": "Hz", "description": "rate of each key the plant publishes"},
        "windows": {"type": "object", "unit": "s", "description": "named evaluation windows: [start, end]"},
        "parameters": {"type": "object", "unit": "SI",
                       "description": "the manoeuvre's parameters (m/s, rad, rad/s, s, m/s^2)"}},
        ["name", "duration", "windows", "parameters"]),
    "events": _obj("foxglove.Log", "mode and state transitions and faults, with their reasons", {
        "timestamp": {"type": "object", "unit": "", "description": "wall_ns as {sec, nsec}",
                      "properties": {"sec": integer("s", "seconds since the epoch"),
                                     "nsec": integer("ns", "nanoseconds within the second")},
                      "required": ["sec", "nsec"]},
        "level": {"type": "integer", "enum": [0, 1, 2, 3, 4, 5], "unit": "",
                  "description": "foxglove LogLevel: 0 unknown, 1 debug, 2 info, 3 warning, 4 error, 5 fatal"},
        "message": {"type": "string", "unit": "", "description": "what happened and why"},
        "name": {"type": "string", "unit": "", "description": "the process that logged it"},
        "file": {"type": "string", "unit": "", "description": "source (unused: empty)"},
        "line": integer("1", "source line (unused: 0)")},
        ["timestamp", "level", "message", "name"]),
}


def to_ns(t: float) -> int:
    """The ``t_ns`` of a time ``t`` [s]: rounded, not truncated, so a frame
    clock's sum of periods lands on the plant's k x period (2.02 s was
    2019999999 ns) and tables join on it."""
    return int(round(t * 1e9))


def schema_for(key_suffix: str) -> dict:
    """The schema of ``pals/<vid>/<key_suffix>``; an unknown key gets an open
    object schema named after it (a newer producer's key still records)."""
    return SCHEMAS.get(key_suffix, {"$schema": DRAFT, "title": key_suffix, "type": "object"})


def parse(payload: bytes) -> dict | None:
    """A telemetry payload as a dict, or None for anything else (a
    ``mode_request`` is a bare mode name, not telemetry)."""
    import json
    try:
        doc = json.loads(payload)
    except ValueError:
        return None
    return doc if isinstance(doc, dict) else None


def stamp(key_suffix: str, payload: dict, wall_ns: int, seq: int) -> dict:
    """The payload as published: ``wall_ns`` and ``seq`` added; an event becomes a
    ``foxglove.Log`` (its level name mapped to the numeric LogLevel, ``timestamp``
    from ``wall_ns``)."""
    out = dict(payload, wall_ns=wall_ns, seq=seq)
    if key_suffix == "events":
        level = out.get("level", 0)
        out["level"] = LOG_LEVELS.get(level, 0) if isinstance(level, str) else level
        out["timestamp"] = {"sec": wall_ns // 1_000_000_000, "nsec": wall_ns % 1_000_000_000}
        out.setdefault("name", "palsctl")
        out.setdefault("file", "")
        out.setdefault("line", 0)
    return out
