"""palsctl as a user meets it: every mistake of issue 12's list is one line on
stderr naming the problem and a non-zero exit (2 for usage and configuration,
1 for "nothing answers"), never a traceback; the tools find a daemon on the
default endpoint story and say within seconds when there is none; mode set
answers with the daemon's decision."""

import json
import socket
import subprocess
import time

import pytest

from helpers import PALSCTL, daemon_config, DaemonProcess, one_line
from palsctl.telemetry.zenoh_io import free_loopback_port



def palsctl(*args, timeout=60):
    t0 = time.monotonic()
    out = subprocess.run([PALSCTL, *map(str, args)], capture_output=True, text=True, timeout=timeout)
    return out, time.monotonic() - t0


@pytest.fixture(scope="module")
def dead_endpoint():
    return f"tcp/127.0.0.1:{free_loopback_port()}"          # nothing listens there


@pytest.mark.slow
@pytest.mark.parametrize("tool", [("status",), ("record", "--seconds", "1"), ("monitor", "--once"),
                                  ("foxglove", "--port", "0", "--seconds", "1"), ("mode", "set", "OFF")],
                         ids=lambda t: t[0])
def test_a_tool_with_no_daemon_says_so_in_one_line(tool, dead_endpoint):
    out, elapsed = palsctl(*tool, "--connect", dead_endpoint)
    assert out.returncode == 1
    line = one_line(out)
    assert line.startswith(f"palsctl: nothing answers at {dead_endpoint} after 3 s"), line
    print(f"\n{tool[0]}: gave up after {elapsed:.1f} s (includes interpreter start-up)")


CASES = {
    "bad endpoint protocol": (("status", "--connect", "tcpx/127.0.0.1:7447"),
                              "palsctl: error: --connect: 'tcpx/127.0.0.1:7447': protocol 'tcpx' not one of"),
    "endpoint port out of range": (("monitor", "--connect", "tcp/127.0.0.1:99999"),
                                   "palsctl: error: --connect: 'tcp/127.0.0.1:99999': port 99999 outside [1, 65535]"),
    "endpoint without port": (("record", "--connect", "tcp/localhost"),
                              "palsctl: error: --connect: 'tcp/localhost': expected host:port after 'tcp/'"),
    "busload bitrate 0": (("busload", "--bitrate", "0"),
                          "palsctl busload: error: argument --bitrate: 0 outside [10000, 1000000] bit/s"),
    "busload bitrate -1": (("busload", "--bitrate", "-1"),
                           "palsctl busload: error: argument --bitrate: -1 outside [10000, 1000000] bit/s"),
    "busload bitrate text": (("busload", "--bitrate", "fast"),
                             "palsctl busload: error: argument --bitrate: 'fast' is not an integer"),
    "unknown mode": (("mode", "set", "TURBO"),
                     "palsctl: error: mode: 'TURBO' not one of OFF, PID, FF_PID, FF_SS_PID"),
    "missing configuration": (("status", "--config", "/nonexistent/palsctl.toml"),
                              "palsctl: error: /nonexistent/palsctl.toml: no such configuration file"),
    "check a file that is not MCAP": (("export", "/dev/null", "--csv", "--out", "{tmp}/x"),
                                      "palsctl: error: /dev/null: not an MCAP file"),
    "repair a file that is not MCAP": (("record", "--repair", "/dev/null"),
                                       "palsctl: error: /dev/null: not an MCAP file"),
    "export a missing file": (("export", "{tmp}/nope.mcap", "--csv"),
                              "palsctl export: error: argument file: {tmp}/nope.mcap: no such file"),
    "export a folder": (("export", "{tmp}", "--parquet"),
                        "palsctl export: error: argument file: {tmp}: a folder, not a file"),
    "repair a missing file": (("record", "--repair", "{tmp}/nope.mcap"),
                              "palsctl record: error: argument --repair: {tmp}/nope.mcap: no such file"),
    "check a missing file": (("record", "--check", "{tmp}/nope.mcap"),
                             "palsctl record: error: argument --check: {tmp}/nope.mcap: no such file"),
    "foxglove port out of range": (("foxglove", "--port", "99999"),
                                   "palsctl foxglove: error: argument --port: 99999 outside [0, 65535]"),
    "foxglove port text": (("foxglove", "--port", "http"),
                           "palsctl foxglove: error: argument --port: 'http' is not a port number"),
    "record into a folder it cannot create": (("record", "--out", "/proc/palsctl-x", "--connect", "tcp/127.0.0.1:1"),
                                              "palsctl: error: /proc/palsctl-x: No such file or directory"),
    "echo without a key": (("echo",), "palsctl echo: error: the following arguments are required: KEY"),
    "hz of a bad endpoint": (("hz", "telemetry/estimate", "--connect", "udp/127.0.0.1"),
                             "palsctl: error: --connect: 'udp/127.0.0.1': expected host:port"),
    "candump of a missing DBC": (("candump", "--dbc", "{tmp}/nope.dbc"),
                                 "palsctl: error: {tmp}/nope.dbc: cannot load DBC strictly"),
    "replay a missing log": (("replay", "{tmp}/bus.log", "--daemon"),
                             "palsctl replay: error: argument LOG: {tmp}/bus.log: no such file"),
    "replay --daemon onto a given bus": (("replay", "/dev/null", "--daemon", "--channel", "vcan0"),
                                         "palsctl: error: --daemon starts its own daemon on a private bus"),
    "replay onto the virtual bus": (("replay", "/dev/null"),
                                    "palsctl: error: replay onto the virtual bus reaches nothing outside this process"),
    "replay at speed 0": (("replay", "/dev/null", "--speed", "0"),
                          "palsctl replay: error: argument --speed: "),
}


@pytest.mark.parametrize("name", CASES)
def test_usage_errors_exit_2_with_one_line(name, tmp_path, palsctl_cli):
    """In process, through the CLI's entry point (nothing here opens a session)."""
    args, message = CASES[name]
    out = palsctl_cli(*(a.format(tmp=tmp_path) for a in args))
    assert out.returncode == 2, out.stderr
    assert one_line(out).startswith(message.format(tmp=tmp_path)), out.stderr


@pytest.mark.slow
def test_run_on_a_port_in_use_says_which(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        out, _ = palsctl("run", "--config", daemon_config(tmp_path, port, "inuse"), timeout=60)
    assert out.returncode == 2
    line = [x for x in out.stderr.splitlines() if not x.startswith(("INFO ", "WARNING "))]     # the log aside
    assert len(line) == 1 and "Traceback" not in out.stderr, out.stderr
    assert line[0].startswith(f"palsctl: error: zenoh (listen tcp/127.0.0.1:{port}): ")
    assert "Address already in use" in line[0]


@pytest.mark.slow
def test_status_lists_live_daemons_and_mode_set_answers(tmp_path):
    port = free_loopback_port()
    ep = f"tcp/127.0.0.1:{port}"
    cfg = daemon_config(tmp_path, port, "modeset", '[control]\ncalibration = "/nonexistent/calibration.json"\n')
    with DaemonProcess(cfg):
        out, _ = palsctl("status", "--connect", ep)
        assert out.returncode == 0, out.stderr
        st = [json.loads(line) for line in out.stdout.splitlines()]
        assert [s["vehicle_id"] for s in st] == ["pals-suv"] and st[0]["requested_mode"] == "PID"
        assert "1 live daemon(s) at" in out.stderr
        out, _ = palsctl("mode", "set", "FF_PID", "--connect", ep)          # no calibration: refused
        assert out.returncode == 1
        assert one_line(out) == ("pals-suv: mode request FF_PID from zenoh rejected: "
                                 "no valid calibration (PID and OFF are available)")
        out, _ = palsctl("mode", "set", "OFF", "--connect", ep)
        assert out.returncode == 0, out.stderr
        assert out.stdout.startswith("pals-suv: mode OFF accepted; now state ") and ", mode OFF," in out.stdout
        out, _ = palsctl("mode", "set", "OFF", "--connect", ep, "--vid", "other-car")
        assert out.returncode == 1 and one_line(out) == f"palsctl: no live daemon for other-car at {ep} (live: pals-suv)"
