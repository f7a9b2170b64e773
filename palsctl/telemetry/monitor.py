"""``palsctl monitor``: a live terminal dashboard over zenoh (rich).

Shows mode, state and faults, roll and pitch, the lateral acceleration estimate
against the measurement (and the plant's truth on a bench), the four rocker
torques as bars (commanded and measured), short histories as sparklines, loop
timing and the drop counters; every number with its unit. The daemon's
liveliness token drives a "daemon gone" banner: the last values stay on screen
marked stale, never shown as a live state. It only subscribes, so it never
disturbs the daemon, and it keeps its zenoh session when the daemon restarts.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections import deque

from rich.console import Group
from rich.live import Live
from rich.panel import Panel
from rich.table import Table
from rich.text import Text

from ..control.feedforward import actuator_ratings
from ..contract import contract
from .recorder import EXPECTED as DAEMON_TOPICS     # what the daemon always publishes: a whole snapshot

DEG = 180.0 / math.pi
PEAK = max(actuator_ratings().peak)   # [N m] bar full scale: the actuators' peak torque (the calibration's)
HISTORY = 200                  # samples kept per series (4 s of 50 Hz telemetry)
SPARK = "▁▂▃▄▅▆▇█"
CORNERS = contract().corners


class MonitorState:
    def __init__(self):
        self.lock = threading.Lock()
        self.latest: dict = {}
        self.stamp: dict = {}
        self.events: list = []
        self.history = {k: deque(maxlen=HISTORY) for k in ("roll", "ay", *CORNERS)}
        self.alive: bool | None = None        # None: no liveliness news yet
        self.gone_at: float | None = None
        self.complete = threading.Event()     # set once every one of the daemon's topics has a sample

    def on_sample(self, sample) -> None:
        key = str(sample.key_expr).split("/", 2)[-1]
        try:
            payload = json.loads(sample.payload.to_string())
        except ValueError:
            return
        with self.lock:
            if key == "events":
                self.events = (self.events + [payload])[-6:]
                return
            self.latest[key] = payload
            self.stamp[key] = time.monotonic()
            if not self.complete.is_set() and all(k in self.latest for k in DAEMON_TOPICS):
                self.complete.set()
            if key == "telemetry/estimate":
                self.history["roll"].append(payload.get("roll"))
                self.history["ay"].append(payload.get("ay_meas"))
            elif key == "telemetry/torque":
                for c, v in zip(CORNERS, payload.get("commanded") or ()):
                    self.history[c].append(v)

    def on_alive(self, sample) -> None:
        import zenoh
        with self.lock:
            self.alive = sample.kind != zenoh.SampleKind.DELETE
            self.gone_at = None if self.alive else time.monotonic()


def _f(x, spec="+.2f", scale=1.0, unit=""):
    if x is None:
        return "-"
    return Text(format(x * scale, spec) + (f" {unit}" if unit else ""))


def _bar(v, width=24):
    if v is None:
        return ""
    n = int(round(min(abs(v) / PEAK, 1.0) * width))
    return ("-" if v < 0 else "+") * n


def sparkline(values, width: int = 40) -> str:
    """The last values as block characters, scaled to their own range."""
    vals = [v for v in values if v is not None and math.isfinite(v)]
    if len(vals) > width:
        step = len(vals) / width
        vals = [vals[int(i * step)] for i in range(width)]
    if not vals:
        return ""
    lo, hi = min(vals), max(vals)
    span = hi - lo or 1.0
    return "".join(SPARK[min(len(SPARK) - 1, int((v - lo) / span * len(SPARK)))] for v in vals)


def _table(title: str, columns, **kw) -> Table:
    """A table whose headers are plain text: '[deg]' is a unit, not rich markup."""
    t = Table(title=title, expand=True, **kw)
    for c in columns:
        t.add_column(Text(c), justify="right")
    return t


def render(state: MonitorState, vehicle_id: str):
    with state.lock:
        st = state.latest.get("status", {})
        est = state.latest.get("telemetry/estimate", {})
        tq = state.latest.get("telemetry/torque", {})
        lp = state.latest.get("telemetry/loop", {})
        truth = state.latest.get("plant/truth", {})
        age = time.monotonic() - max(state.stamp.values()) if state.stamp else None
        events = list(state.events)
        hist = {k: list(v) for k, v in state.history.items()}
        alive, gone_at = state.alive, state.gone_at
    parts = []
    if alive is False:
        parts.append(Text(f"DAEMON GONE: liveliness lost {time.monotonic() - gone_at:.1f} s ago; "
                          "the values below are its last, not live", style="bold white on red"))
    elif alive is None and not state.stamp:
        parts.append(Text(f"waiting for pals/{vehicle_id}/** ...", style="yellow"))
    stale = alive is False
    head = Table.grid(padding=(0, 2))
    head.add_row(Text(vehicle_id, style="bold"),
                 Text(f"state {st.get('state', '?')}{' (stale)' if stale else ''}", style="dim" if stale else "bold"),
                 Text(f"mode {st.get('mode', '?')}"), Text(f"requested {st.get('requested_mode', '?')}"),
                 Text("faults " + (",".join(st.get("faults", [])) or "-")),
                 Text("last sample " + ("-" if age is None else f"{age:.1f} s ago")))
    parts.append(head)
    att = _table("attitude and acceleration", ("", "roll [deg]", "pitch [deg]", "ay [m/s²]", "ax [m/s²]",
                                                "speed [km/h]"))
    att.add_row("measured", _f(est.get("roll"), scale=DEG), _f(est.get("pitch"), scale=DEG), _f(est.get("ay_meas")),
                _f(est.get("ax_meas")), _f(est.get("speed"), ".1f", 3.6))
    att.add_row("estimated", "", "", _f(est.get("ay_est")), _f(est.get("ax_est")), "")
    if truth:
        att.add_row("plant truth", _f(truth.get("roll"), scale=DEG), _f(truth.get("pitch"), scale=DEG),
                    _f(truth.get("ay")), _f(truth.get("ax")), _f(truth.get("vx"), ".1f", 3.6))
    parts.append(att)
    tor = Table(title=Text("rocker torque"), expand=True)
    for c in ("corner", "commanded [N·m]", "", "measured [N·m]", "ff [N·m]", "pid [N·m]", "history (commanded)"):
        tor.add_column(Text(c))
    for i, name in enumerate(CORNERS):
        cmd = (tq.get("commanded") or [None] * 4)[i]
        tor.add_row(name, _f(cmd, "+.1f"), _bar(cmd), _f((tq.get("measured") or [None] * 4)[i], "+.1f"),
                    _f((tq.get("ff") or [None] * 4)[i], "+.1f"), _f((tq.get("pid") or [None] * 4)[i], "+.1f"),
                    sparkline(hist[name]))
    parts.append(tor)
    spark = Table.grid(padding=(0, 2))
    spark.add_row(Text("roll [deg]"), Text(sparkline([None if v is None else v * DEG for v in hist["roll"]])),
                  Text(_range(hist["roll"], DEG, "deg")))
    spark.add_row(Text("ay [m/s²]"), Text(sparkline(hist["ay"])), Text(_range(hist["ay"], 1.0, "m/s²")))
    parts.append(spark)
    loop = Table.grid(padding=(0, 2))
    loop.add_row(f"cycles {lp.get('cycles', '-')}", f"overruns {lp.get('overruns', '-')}",
                 f"compute {_f(lp.get('compute_us'), '.0f', unit='µs')}",
                 f"wake {_f(lp.get('wake_latency_us'), '.0f', unit='µs')}",
                 f"telemetry dropped {lp.get('telemetry_dropped', '-')}", f"CRC errors {lp.get('crc_errors', '-')}",
                 f"counter errors {lp.get('counter_errors', '-')}")
    parts.append(loop)
    names = {0: "unknown", 1: "debug", 2: "info", 3: "warning", 4: "error", 5: "fatal"}
    ev = Text("\n".join(f"{names.get(e.get('level'), e.get('level'))}: {e.get('message', '')}" for e in events) or "-")
    parts.append(Panel(ev, title="events"))
    return Panel(Group(*parts), title="palsctl monitor")


def _range(values, scale: float, unit: str) -> str:
    vals = [v * scale for v in values if v is not None and math.isfinite(v)]
    return f"{min(vals):+.2f} .. {max(vals):+.2f} {unit} over {len(vals)} samples" if vals else ""


ONCE_BOUND_S = 3.0     # [s] --once without --seconds: the longest wait for a whole snapshot


def run(session, vehicle_id: str, seconds: float | None = None, once: bool = False, console=None) -> MonitorState:
    """Subscribe on ``session`` (closed on return) and draw until ``seconds`` pass or
    Ctrl-C; ``once``: print one snapshot as soon as every topic of the daemon has
    a sample, or what has come after ``seconds`` (default ``ONCE_BOUND_S``)."""
    state = MonitorState()
    subs = [session.declare_subscriber(f"pals/{vehicle_id}/**", state.on_sample),
            session.liveliness().declare_subscriber(f"pals/{vehicle_id}/alive/palsctl", state.on_alive, history=True)]
    try:
        if once:
            state.complete.wait(seconds or ONCE_BOUND_S)
            from rich.console import Console
            (console or Console()).print(render(state, vehicle_id))
            return state
        with Live(render(state, vehicle_id), refresh_per_second=10, console=console) as live:
            end = None if seconds is None else time.monotonic() + seconds
            while end is None or time.monotonic() < end:
                time.sleep(0.1)
                live.update(render(state, vehicle_id))
        return state
    except KeyboardInterrupt:
        return state
    finally:
        for s in subs:
            s.undeclare()
        session.close()
