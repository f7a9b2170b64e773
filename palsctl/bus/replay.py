"""``palsctl replay LOG``: a candump log (a bench's ``bus.log``) played back
onto a CAN bus, to a daemon in another process.

Only the frames of the other nodes go out (every message the DBC does not give
to PALSCTL as sender: the plant's sensor and actuator frames, a bench's mode
requests); the daemon's own commands in the log are left out, the daemon
under test sends its own. Frames keep their recorded spacing (``speed`` x
faster or slower), so the daemon's staleness and frame-clock checks see the
bus as it was.

``--daemon`` starts the daemon too, in its own process on a bus of its own:
``vcan0`` (SocketCAN) when the kernel has it, else ``udp_multicast`` inside a
private network namespace (``palsctl.bus.netns``; python-can's ``virtual`` bus
does not cross processes). The daemon runs on the frame clock and stops
``IDLE_EXIT_S`` after the last trigger frame; its stop line says how many
frames of each message it received and decoded (E2E and range checks passed).
"""

from __future__ import annotations

import ast
import math
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ..errors import ConfigError

UDP_GROUP = "239.74.163.3"      # the replay's multicast group (inside the private namespace only)
IDLE_EXIT_S = 2.0               # [s] wall: the daemon stops this long after the last replayed trigger frame
WAIT_DAEMON_S = 60.0            # [s] wall: bound on the daemon's start-up (numba's first compile included)


def read_log(codec, path: str | Path):
    """(t [s], frame id, data) of every frame in a candump log whose message the
    DBC does not give to PALSCTL to send, in the log's order."""
    from ..telemetry.tools import _LOG_LINE

    own = {s.frame_id for s in codec.sent_by("PALSCTL")}
    with open(path) as fh:
        for line in fh:
            m = _LOG_LINE.match(line)
            if m is None:
                continue
            frame_id = int(m["id"], 16)
            if frame_id in own or codec.by_id(frame_id) is None:
                continue
            yield float(m["t"]), frame_id, bytes.fromhex(m["data"])


def replay(codec, bus, path: str | Path, speed: float = 1.0) -> dict[str, int]:
    """Send the log's frames (``read_log``) on ``bus`` at their recorded spacing
    divided by ``speed``; returns the frames sent per message name."""
    import can

    sent: dict[str, int] = {}
    t0 = start = None
    for t, frame_id, data in read_log(codec, path):
        if t0 is None:
            t0, start = t, time.monotonic()
        delay = start + (t - t0) / speed - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
        name = codec.by_id(frame_id).name
        sent[name] = sent.get(name, 0) + 1
    return sent


def wait_for_daemon(endpoint: str, seconds: float = WAIT_DAEMON_S) -> None:
    """Return once a daemon's liveliness token is alive at zenoh ``endpoint`` (its
    bus is open by then); ``NoPeerError`` after ``seconds``."""
    from ..errors import NoPeerError
    from ..telemetry.zenoh_io import connect, wait_alive

    since = time.monotonic()
    session = connect([endpoint], seconds=seconds, since=since)
    try:
        if not wait_alive(session, "pals/*/alive/palsctl", max(0.0, since + seconds - time.monotonic())):
            raise NoPeerError(f"no palsctl daemon alive at {endpoint} within {seconds:.0f} s")
    finally:
        session.close()


def daemon_config(interface: str, channel: str, port: int, mode: str | None) -> str:
    """The replay daemon's configuration: the replay's bus, the frame clock (one
    cycle per replayed trigger frame), telemetry on loopback; everything else
    the shipped defaults."""
    text = (f'[bus]\ninterface = "{interface}"\nchannel = "{channel}"\n'
            f'[loop]\nclock = "frame"\ntrigger_timeout_s = 2.0\nfreeze_gc = false\n'
            f'[telemetry]\nlisten = ["tcp/127.0.0.1:{port}"]\n')
    return text + (f'[control]\nmode = "{mode}"\n' if mode else "")


STOP_LINE = re.compile(r"stopped \((?P<cause>.*?)\) after (?P<cycles>\d+) cycles.*decoded (?P<decoded>\{.*\})")


def parse_stop_line(stderr: str) -> dict | None:
    """The daemon's stop line as {cause, cycles, decoded {message: frames}}, or None."""
    for line in reversed(stderr.splitlines()):
        m = STOP_LINE.search(line)
        if m:
            return {"cause": m["cause"], "cycles": int(m["cycles"]), "decoded": ast.literal_eval(m["decoded"]),
                    "line": line.strip()}
    return None


def replay_into_daemon(path: str | Path, speed: float = 1.0, mode: str | None = None) -> dict:
    """Start ``palsctl run`` in another process on a private bus (``vcan0``, else
    ``udp_multicast`` in a private network namespace), replay ``path`` into it
    with ``palsctl replay`` (a third process) once the daemon is up, and wait for
    the daemon to stop. Returns the transport, the frames sent per message, the
    daemon's stop line parsed (``parse_stop_line``) and both processes' exit codes."""
    from ..telemetry.zenoh_io import free_loopback_port
    from .netns import netns_available, run_in_netns
    from .transport import vcan_available

    exe = str(Path(sys.executable).with_name("palsctl"))
    duration = _log_span(path) / speed
    timeout = WAIT_DAEMON_S + duration + IDLE_EXIT_S + 30.0
    with tempfile.TemporaryDirectory(prefix="palsctl-replay-") as tmp:
        work = Path(tmp)
        if vcan_available("vcan0"):
            transport, interface, channel, port = "vcan0", "socketcan", "vcan0", free_loopback_port()
        elif netns_available():
            transport, interface, channel, port = "udp_multicast in a private netns", "udp_multicast", UDP_GROUP, 7447
        else:
            raise ConfigError("replay --daemon needs vcan0 or a private network namespace (unshare -n, ip); "
                              "neither is available here: replay onto a bus with --interface/--channel")
        cfg = work / "palsctl.toml"
        cfg.write_text(daemon_config(interface, channel, port, mode))
        daemon = [exe, "run", "--config", str(cfg), "--idle-exit", str(IDLE_EXIT_S)]
        player = [exe, "replay", str(Path(path).resolve()), "--interface", interface, "--channel", channel,
                  "--speed", str(speed), "--wait-for", f"tcp/127.0.0.1:{port}", "--json"]
        if interface == "udp_multicast":
            r = run_in_netns([daemon, player], timeout=timeout, workdir=work)
            rcs, outs, errs = r.returncodes, r.stdout, r.stderr
        else:
            pd = subprocess.Popen(daemon, stderr=subprocess.PIPE, text=True)
            pp = subprocess.run(player, capture_output=True, text=True, timeout=timeout)
            _, derr = pd.communicate(timeout=timeout)
            rcs, outs, errs = [pd.returncode, pp.returncode], ["", pp.stdout], [derr, pp.stderr]
    import json
    sent = json.loads(outs[1]) if rcs[1] == 0 and outs[1].strip() else None
    return {"transport": transport, "sent": sent, "daemon": parse_stop_line(errs[0]), "returncodes": rcs,
            "stderr": errs}


def _log_span(path: str | Path) -> float:
    """Seconds between the log's first and last frame [s] (0 for an empty log)."""
    from ..telemetry.tools import _LOG_LINE

    first = last = None
    with open(path) as fh:
        for line in fh:
            m = _LOG_LINE.match(line)
            if m:
                last = float(m["t"])
                first = last if first is None else first
    return 0.0 if first is None else max(0.0, last - first)


def summary_lines(r: dict) -> list[str]:
    """What ``palsctl replay --daemon`` prints: per message, frames replayed and
    frames the daemon decoded."""
    sent, d = r["sent"] or {}, r["daemon"]
    lines = [f"replay into a daemon in another process over {r['transport']}:"]
    decoded = d["decoded"] if d else {}
    for name in sorted(sent):
        lines.append(f"  {name:<24} replayed {sent[name]:>7}   decoded by the daemon {decoded.get(name, 0):>7}")
    total_s, total_d = sum(sent.values()), sum(decoded.get(n, 0) for n in sent)
    share = 100.0 * total_d / total_s if total_s else math.nan
    lines.append(f"  total {total_s} frames replayed, {total_d} decoded ({share:.1f} %); daemon: "
                 + (f"{d['cycles']} cycles, stopped ({d['cause']})" if d else "no stop line"))
    return lines
