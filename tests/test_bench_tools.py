"""The bench engineer's tools: ``palsctl echo`` and ``palsctl hz`` over zenoh
(ros2 topic echo / hz), ``palsctl candump`` decoding a candump log with the DBC."""

import json
import subprocess

import pytest

from helpers import CODEC, PALSCTL, daemon_config, DaemonProcess, palsctl
from palsctl.telemetry.zenoh_io import free_loopback_port



@pytest.fixture(scope="module")
def daemon(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("tools")
    port = free_loopback_port()
    with DaemonProcess(daemon_config(tmp, port, "tools")):
        yield f"tcp/127.0.0.1:{port}"


@pytest.mark.slow
def test_echo_prints_samples_as_json_lines(daemon):
    out = palsctl("echo", "telemetry/estimate", "-n", "5", "--connect", daemon)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    assert len(lines) == 5
    docs = [json.loads(x) for x in lines]
    assert all({"t_ns", "wall_ns", "seq", "roll", "ay_meas"} <= set(d) for d in docs)
    out = palsctl("echo", "telemetry/*", "-n", "6", "--connect", daemon)      # a key expression: the key on each line
    keys = {json.loads(x)["key"] for x in out.stdout.strip().splitlines()}
    assert keys <= {f"pals/pals-suv/telemetry/{k}" for k in ("estimate", "torque", "loop")} and len(keys) >= 2


@pytest.mark.slow
def test_hz_reports_the_rate_on_the_producer_clock(tmp_path):
    """A producer stamping t_ns every 5 ms (200 Hz on its clock) at whatever pace
    this machine allows: hz says 200.00 Hz (t_ns) with a 5.00 ms period."""
    import threading
    import zenoh
    from palsctl.config import TelemetryConfig
    from palsctl.telemetry.zenoh_io import put_json, zenoh_config
    port = free_loopback_port()
    session = zenoh.open(zenoh_config(TelemetryConfig(listen=[f"tcp/127.0.0.1:{port}"])))
    stop = threading.Event()

    def produce():
        k = 0
        while not stop.wait(0.002):
            put_json(session, "pals/pals-suv", "telemetry/estimate", {"t_ns": k * 5_000_000, "roll": 0.0}, k)
            k += 1
    th = threading.Thread(target=produce, daemon=True)
    th.start()
    try:
        out = palsctl("hz", "telemetry/estimate", "--seconds", "3", "--every", "1", "--connect",
                      f"tcp/127.0.0.1:{port}")
    finally:
        stop.set()
        th.join(timeout=10)
        session.close()
    assert out.returncode == 0, out.stderr
    print(out.stdout)
    lines = [x for x in out.stdout.splitlines() if "Hz (t_ns)" in x]
    assert lines, out.stdout
    assert lines[-1].split()[:2] == ["pals/pals-suv/telemetry/estimate", "200.00"]
    assert "min 5.00 ms  max 5.00 ms  std 0.00 ms" in lines[-1] and "Hz received" in lines[-1]


@pytest.mark.slow
def test_candump_decodes_a_log_with_the_dbc(tmp_path):
    data = CODEC.encode("Rocker_Torque_Cmd", {"TorqueFL": 12.5, "TorqueFR": -3.0, "TorqueRL": 0.0, "TorqueRR": 100.0},
                        counter=1)
    fid = CODEC.spec("Rocker_Torque_Cmd").frame_id
    log = tmp_path / "bus.log"
    log.write_text(f"(0.002000) pals {fid:03X}#{data.hex().upper()} R\n(0.004000) pals 7FF#00 T\n")
    out = palsctl("candump", "--log", log)
    assert out.returncode == 0, out.stderr
    first, second = out.stdout.splitlines()
    assert "Rocker_Torque_Cmd" in first and "TorqueFL=12.5 Nm" in first and "TorqueRR=100 Nm" in first
    assert first.split()[:2] == ["0.0020", "R"]
    assert "not in the DBC" in second
    only = palsctl("candump", "--log", log, "-m", "IMU_Accel")
    assert only.returncode == 0 and only.stdout == ""


@pytest.mark.slow
def test_candump_follows_a_log_being_written(tmp_path):
    """``candump --log bus.log --follow`` (a live bench's bus view): a frame
    appended after it started is printed."""
    spec = CODEC.spec("IMU_Accel")
    frame = CODEC.encode("IMU_Accel", {s: 0.5 for s in spec.signals}, counter=0).hex().upper()
    log = tmp_path / "bus.log"
    log.write_text(f"(0.000000) pals {spec.frame_id:03X}#{frame} T\n")
    proc = subprocess.Popen([PALSCTL, "candump", "--log", str(log), "--follow", "--seconds", "60"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stdout.readline()               # it has read the file so far
        with log.open("a") as fh:
            fh.write(f"(0.002000) pals {spec.frame_id:03X}#{frame} T\n")
        second = proc.stdout.readline()
    finally:
        proc.terminate()
        proc.communicate(timeout=30)
    assert first.split()[:3] == ["0.0000", "T", f"{spec.frame_id:03X}"] and "IMU_Accel" in first
    assert second.split()[0] == "0.0020" and "AccelX=0.5" in second
