"""``palsctl monitor``: a live terminal dashboard over zenoh (rich).

Shows mode, state and faults, roll and pitch, the lateral acceleration estimate
against the measurement, the four rocker torques as bars (commanded and
measured), loop timing and the drop counters. It only subscribes, so it never
disturbs the daemon, and it keeps its zenoh session when the daemon restarts
(the panel says how old the last sample is).
"""

from __future__ import annotations

import json
import math
import threading
import time

import zenoh
from rich.console import Group
from rich.live import Live
from rich.panel import Panel
from rich.table import Table

DEG = 180.0 / math.pi
PEAK = 273.0


class MonitorState:
    def __init__(self):
        self.lock = threading.Lock()
        self.latest: dict = {}
        self.stamp: dict = {}
        self.events: list = []

    def on_sample(self, sample) -> None:
        key = str(sample.key_expr).split("/", 2)[-1]
        try:
            payload = json.loads(sample.payload.to_string())
        except ValueError:
            return
        with self.lock:
            if key == "events":
                self.events = (self.events + [payload])[-6:]
            else:
                self.latest[key] = payload
                self.stamp[key] = time.monotonic()


def _f(x, spec="+.2f", scale=1.0):
    return "-" if x is None else format(x * scale, spec)


def _bar(v, width=24):
    if v is None:
        return ""
    n = int(round(min(abs(v) / PEAK, 1.0) * width))
    return ("-" if v < 0 else "+") * n


def render(state: MonitorState, vehicle_id: str):
    with state.lock:
        st = state.latest.get("status", {})
        est = state.latest.get("telemetry/estimate", {})
        tq = state.latest.get("telemetry/torque", {})
        lp = state.latest.get("telemetry/loop", {})
        age = time.monotonic() - max(state.stamp.values()) if state.stamp else None
        events = list(state.events)
    head = Table.grid(padding=(0, 2))
    head.add_row(f"[b]{vehicle_id}[/b]", f"state [b]{st.get('state', '?')}[/b]", f"mode [b]{st.get('mode', '?')}[/b]",
                 f"requested {st.get('requested_mode', '?')}", "faults " + (",".join(st.get("faults", [])) or "-"),
                 "last sample " + ("-" if age is None else f"{age:.1f} s ago"))
    att = Table(title="attitude and acceleration", expand=True)
    for c in ("roll [deg]", "pitch [deg]", "ay meas", "ay est", "ax meas", "ax est", "speed [km/h]"):
        att.add_column(c, justify="right")
    att.add_row(_f(est.get("roll"), scale=DEG), _f(est.get("pitch"), scale=DEG), _f(est.get("ay_meas")),
                _f(est.get("ay_est")), _f(est.get("ax_meas")), _f(est.get("ax_est")),
                _f(est.get("speed"), ".1f", 3.6))
    tor = Table(title="rocker torque [N m]", expand=True)
    for c in ("corner", "commanded", "", "measured", "ff", "pid"):
        tor.add_column(c)
    for i, name in enumerate(("FL", "FR", "RL", "RR")):
        cmd = (tq.get("commanded") or [None] * 4)[i]
        tor.add_row(name, _f(cmd, "+.1f"), _bar(cmd), _f((tq.get("measured") or [None] * 4)[i], "+.1f"),
                    _f((tq.get("ff") or [None] * 4)[i], "+.1f"), _f((tq.get("pid") or [None] * 4)[i], "+.1f"))
    loop = Table.grid(padding=(0, 2))
    loop.add_row(f"cycles {lp.get('cycles', '-')}", f"overruns {lp.get('overruns', '-')}",
                 f"compute {_f(lp.get('compute_us'), '.0f')} us", f"wake {_f(lp.get('wake_latency_us'), '.0f')} us",
                 f"telemetry dropped {lp.get('telemetry_dropped', '-')}", f"CRC {lp.get('crc_errors', '-')}",
                 f"counter {lp.get('counter_errors', '-')}")
    ev = "\n".join(f"{e.get('level', '')}: {e.get('message', '')}" for e in events) or "-"
    return Panel(Group(head, att, tor, loop, Panel(ev, title="events")), title="palsctl monitor")


def open_session(endpoints) -> zenoh.Session:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps(list(endpoints)))
    conf.insert_json5("scouting/multicast/enabled", "false")
    from .zenoh_io import open_with_retry
    return open_with_retry(conf, 15.0)


def run(vehicle_id: str, endpoints, seconds: float | None = None, once: bool = False, console=None) -> MonitorState:
    state = MonitorState()
    session = open_session(endpoints)
    sub = session.declare_subscriber(f"pals/{vehicle_id}/**", state.on_sample)
    try:
        if once:
            time.sleep(seconds or 1.0)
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
        sub.undeclare()
        session.close()
