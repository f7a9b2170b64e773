"""The daemon as a process: sd_notify, SIGTERM, zenoh status, and the whole loop
across processes on udp_multicast in a private network namespace."""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from helpers import PALSCTL
from palsctl.bus.netns import netns_available, run_in_netns
from palsctl.contract import contract
from palsctl.config import parse
from palsctl.safety import fault_names
from palsctl.runtime.daemon import Daemon
from palsctl.telemetry.zenoh_io import free_loopback_port

CONTRACT = contract()
HERE = Path(__file__).resolve().parent




@pytest.mark.slow
def test_sd_notify_ready_watchdog_stopping(tmp_path):
    addr = str(tmp_path / "notify.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(addr)
    sock.settimeout(60.0)                 # start-up imports scipy: slow on a loaded machine
    cfg = tmp_path / "c.toml"
    cfg.write_text('[telemetry]\nenabled = false\n[bus]\nchannel = "sdn"\n')
    env = dict(os.environ, NOTIFY_SOCKET=addr, WATCHDOG_USEC="200000")
    proc = subprocess.Popen([PALSCTL, "run", "--config", str(cfg)], env=env, stderr=subprocess.PIPE, text=True)
    msgs = []
    try:
        t_end = time.monotonic() + 60
        while time.monotonic() < t_end and sum("WATCHDOG=1" in m for _, m in msgs) < 10:
            msgs.append((time.monotonic(), sock.recv(4096).decode()))
        proc.send_signal(signal.SIGTERM)
        while not any("STOPPING=1" in m for _, m in msgs):
            msgs.append((time.monotonic(), sock.recv(4096).decode()))
        assert proc.wait(timeout=10) == 0
    finally:
        proc.kill()
        sock.close()
    states = [m for _, m in msgs]
    assert states[0].startswith("READY=1")
    assert states.count("WATCHDOG=1") >= 10
    assert "STOPPING=1" in states[-1]
    # the ping interval, in the loop's own time: test_the_loop_pings_the_watchdog_every_half_period


class LoopClock:
    """The daemon's clock (its module's ``time``) for a test: ``sleep`` advances
    it, nothing else does, so every period takes exactly its length and the
    loop's timing is the same on any machine."""

    def __init__(self):
        self.now = 1000.0

    def monotonic(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += max(0.0, seconds)


def test_the_loop_pings_the_watchdog_every_half_period(monkeypatch):
    """WATCHDOG_USEC = 200 ms: over 1 s of the loop's time (500 cycles at 500 Hz)
    the loop pings 9-10 times, each 100 ms (+ at most one period) after the last:
    at most every half watchdog period, never slower."""
    from palsctl.runtime import daemon as daemon_module
    clock = LoopClock()
    monkeypatch.setattr(daemon_module, "time", clock)
    monkeypatch.setenv("WATCHDOG_USEC", "200000")
    monkeypatch.delenv("WATCHDOG_PID", raising=False)
    cfg = parse({"telemetry": {"enabled": False}, "bus": {"channel": "wd-interval"}, "loop": {"freeze_gc": False}})
    notifier = RecordingNotifier(clock.monotonic)
    d = Daemon(cfg, notifier=notifier)
    start = clock.now
    d.run(max_cycles=500)
    period = 1.0 / cfg.loop.rate_hz
    pings = [start] + [t for t, m in notifier.sent if m == "WATCHDOG=1"]
    gaps = [b - a for a, b in zip(pings, pings[1:])]
    assert 9 <= len(gaps) <= 10 and d.watchdog_pings == len(gaps)
    assert all(0.1 - 1e-9 <= g <= 0.1 + period + 1e-9 for g in gaps), gaps


class RecordingNotifier:
    def __init__(self, clock=time.monotonic):
        self.sent = []
        self.clock = clock

    def notify(self, state):
        self.sent.append((self.clock(), state))
        return True

    def close(self):
        pass


def test_no_watchdog_pings_while_the_loop_is_stuck(monkeypatch):
    monkeypatch.setenv("WATCHDOG_USEC", "100000")
    monkeypatch.delenv("WATCHDOG_PID", raising=False)
    cfg = parse({"telemetry": {"enabled": False}, "bus": {"channel": "stall"}, "loop": {"freeze_gc": False}})
    stall = {"done": False}

    def hook(daemon, now):
        if daemon.node.cycles == 100 and not stall["done"]:
            stall["done"] = True
            stall["start"] = time.monotonic()
            time.sleep(0.6)                      # the loop is stuck in a cycle
            stall["end"] = time.monotonic()

    notifier = RecordingNotifier()
    d = Daemon(cfg, notifier=notifier, controller_hook=hook)
    d.run(max_cycles=300)
    pings = [t for t, m in notifier.sent if m == "WATCHDOG=1"]
    assert pings, "pings while running"
    assert not [t for t in pings if stall["start"] < t < stall["end"]]
    assert d.node.overruns >= 250, "the stall's missed periods are counted, not replayed"
    assert notifier.sent[-1][1] == "STOPPING=1"


@pytest.mark.slow
def test_status_over_zenoh(tmp_path):
    """`palsctl status` answers from a running daemon (started when its loop
    runs; the status queryable may still be matching: asked again, bounded)."""
    from helpers import DaemonProcess, wait_until
    port = free_loopback_port()
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[bus]\nchannel = "zst"\n[telemetry]\nlisten = ["tcp/127.0.0.1:{port}"]\n')
    answers = []

    def status():
        answers.append(subprocess.run([PALSCTL, "status", "--config", str(cfg), "--connect",
                                       f"tcp/127.0.0.1:{port}"], capture_output=True, text=True, timeout=60))
        return answers[-1].returncode == 0

    with DaemonProcess(cfg) as d:
        wait_until(status, 120, "palsctl status to answer", poll=0.5)
        assert d.stop() == 0
    st = json.loads(answers[-1].stdout)
    assert st["state"] == "INIT" and st["requested_mode"] == "PID"   # no sensors on this bus


needs_netns = pytest.mark.skipif(not netns_available(), reason="cannot create a network namespace "
                                                                 "(unshare -n needs root)")
UDP_CONFIG = ('[bus]\ninterface = "udp_multicast"\nchannel = "239.74.163.2"\n'
              '[control]\nmode = "FF_PID"\n[telemetry]\nenabled = false\n'
              '[safety]\noverrun_limit_per_s = 100000\nstale_periods = 50\nrecovery_cycles = 25\n'
              'command_timeout_s = 1.0\n')


def across_processes(tmp_path, scenario):
    """palsctl run (FF_PID, udp_multicast) started by the scripted plant in one
    private namespace; the plant waits for ACTIVE with torque on the bus, then
    runs ``scenario``. Two processes at 500 Hz on a shared, loaded VM: the overrun
    limit is raised, messages go stale only after 50 periods (100 ms for the
    IMU) and the scripted peer (which has no actuator command timeout) declares
    1 s, so a scheduling stall is not a late command: without that, three
    stalls > 18 ms in 10 s latch the daemon onto the virtual bar (DEGRADED)
    and it never shows ACTIVE. Late commands are tested in lockstep
    (tests/test_ladder.py)."""
    cfg = tmp_path / "c.toml"
    cfg.write_text(UDP_CONFIG)
    peer = [sys.executable, str(HERE / "scripted_peer.py"), scenario, "--", PALSCTL, "run", "--config", str(cfg)]
    r = run_in_netns([peer], timeout=420, workdir=tmp_path)
    assert r.returncodes == [0], r.stderr
    report = json.loads(r.stdout[0])
    assert report["active"], report
    assert report["torque_before"]["FR"] > 5 and report["torque_before"]["FL"] < -5, "left turn, right-down roll"
    assert report["bad_crc"] == 0
    return report


@pytest.mark.slow
@needs_netns
def test_lost_imu_across_processes(tmp_path):
    """When the plant stops its IMU and ride-height frames (no rung of the
    degradation ladder left) the torque goes to zero and Controller_Status says
    SAFE, IMU stale (the 50 ms bound is asserted in lockstep in test_daemon_node;
    across real processes a count, not a time: at most stale_periods (50) + the
    ramp's 20 commands + a few in flight; a stalled daemon sends fewer)."""
    report = across_processes(tmp_path, "drop-imu")
    assert report["frames_to_zero"] is not None and report["frames_to_zero"] <= 50 + 21 + 5, report
    print(f"lost IMU -> zero torque after {report['frames_to_zero']} commands, {report['zero_after_s']:.3f} s")
    assert report["status_after"]["State"] == 3 and int(report["status_after"]["Faults"]) & 1
    assert report["daemon_rc"] == 0


@pytest.mark.slow
@needs_netns
def test_sigterm_ramps_the_torque_out_on_the_bus(tmp_path):
    """SIGTERM: the torque commands on the bus fall monotonically to zero within
    the ramp (<= 21 frames of 2 ms for the 40 ms ramp), then the daemon exits 0."""
    report = across_processes(tmp_path, "sigterm")
    mags = report["magnitudes_after"]
    n = report["frames_to_zero"]
    assert n is not None and n <= 21, report
    assert all(b <= a + 1e-6 for a, b in zip(mags[:n + 1], mags[1:n + 1])), "falls, never steps up"
    assert report["daemon_rc"] == 0
    assert any("ramp-out (stop requested)" in line for line in report["daemon_log"]), report["daemon_log"]
    print(f"SIGTERM -> zero torque on the bus: {1000 * report['zero_after_s']:.1f} ms, {n} frames")


@pytest.mark.slow
@needs_netns
def test_out_of_range_probe_across_processes(tmp_path):
    """The integrator's probe of issue 10 (Roll = -150 deg, AccelY = -40.9 m/s^2,
    valid CRC and counter): the torque never reverses or grows, INPUT_RANGE is
    in Controller_Status, and as the bad frames persist the IMU goes stale and
    the ladder steps down to the virtual anti-roll bar on the (valid) ride
    heights: DEGRADED, mode VIRTUAL_ARB -- not the bar-less zero torque."""
    report = across_processes(tmp_path, "range")
    assert not report["reversed"] and report["grew"] <= 1.0, report
    assert "INPUT_RANGE" in report["faults_seen"] and "IMU_STALE" in report["faults_seen"], report
    assert "DEGRADED" in report["states_seen"] and "VIRTUAL_ARB" in report["modes_seen"], report
    assert "SAFE" not in report["states_seen"], report
    print(f"out-of-range probe: reversed {report['reversed']}, grew {report['grew']:.2f} N m, "
          f"faults {report['faults_seen']}, states {report['states_seen']}, modes {report['modes_seen']}")


@pytest.mark.slow
@needs_netns
def test_a_sigstopped_daemon_resumes_within_the_rate_limit(tmp_path):
    """The daemon is stopped (SIGSTOP) for 200 ms while the car rolls over to the
    other side, then continued: no Rocker_Torque_Cmd on the bus steps by more
    than one rate step (10 000 N m/s x 2 ms; 100 N m before issue 18), and the
    torque follows the reversed car. (The cross-process config declares a 1 s
    command timeout, so the daemon knows the peer still applies its last
    command; the fall to zero beyond the timeout is tested in lockstep,
    tests/test_stall.py.)"""
    report = across_processes(tmp_path, "sigstop")
    assert report["max_step"] <= 20.0 + 0.1, report          # one quantum of the DBC's 0.1 N m
    assert report["torque_after"]["FR"] < -5 and report["torque_after"]["FL"] > 5, report
    assert report["daemon_rc"] == 0
    print(f"SIGSTOP 200 ms: largest step {report['max_step']:.1f} N m")


@pytest.mark.slow
@needs_netns
def test_a_foreign_torque_sender_across_processes(tmp_path):
    """A second sender of Rocker_Torque_Cmd on the multicast bus (the daemon's
    own frames come back as echoes there and must not count): FOREIGN_SENDER on
    Controller_Status, DEGRADED, the daemon logs it."""
    report = across_processes(tmp_path, "foreign")
    assert "FOREIGN_SENDER" in report["faults_seen"] and "DEGRADED" in report["states_seen"], report
    assert "SAFE" not in report["states_seen"], report
    assert report["daemon_rc"] == 0


@pytest.mark.slow
@needs_netns
def test_a_stray_datagram_is_counted_and_the_daemon_goes_on(tmp_path):
    """One non-CAN datagram on the multicast group (it used to kill the daemon at
    full torque): the daemon counts it and keeps commanding torque, ACTIVE."""
    report = across_processes(tmp_path, "stray")
    assert report["commands_after"] >= 10 and report["torque_after"] > 5 and report["state_after"] == 1, report
    assert report["daemon_rc"] == 0
    log = "\n".join(report["daemon_log"])
    assert "'receive_errors': 1" in log, log


def test_watchdog_pings_on_the_frame_clock_too(monkeypatch):
    """With clock = "frame" the loop's time is the sensors' time base; the
    watchdog and STATUS must still be paced on the wall clock."""
    import threading
    import can
    from helpers import ScriptedPlant, measurements
    monkeypatch.setenv("WATCHDOG_USEC", "100000")
    monkeypatch.delenv("WATCHDOG_PID", raising=False)
    cfg = parse({"telemetry": {"enabled": False}, "bus": {"channel": "framewd"},
                 "loop": {"freeze_gc": False, "clock": "frame"}})
    notifier = RecordingNotifier()
    d = Daemon(cfg, notifier=notifier)
    bus = can.Bus(interface="virtual", channel="framewd")
    plant, stop = ScriptedPlant(bus), threading.Event()

    def feed():
        while not stop.is_set():
            plant.send(measurements())
            time.sleep(0.002)

    th = threading.Thread(target=feed, daemon=True)
    th.start()
    try:
        d.run(max_cycles=300)          # >= 0.6 s of wall time at one trigger per 2 ms
    finally:
        stop.set()
        th.join(timeout=5)
        bus.shutdown()
    assert sum(m == "WATCHDOG=1" for _, m in notifier.sent) >= 3


# --- the one shutdown path, in-process (virtual bus; the test reads the bus) ----------------
# The in-process shutdown tests are about the ramp-out, not the loop's timing: on a
# loaded machine a cycle 20 ms late is a LATE_COMMAND trip to SAFE (zero torque
# before the failure the test injects), so the trips on timing are relaxed here.
LOADED_MACHINE = {"overrun_limit_per_s": 100000, "stale_periods": 50, "command_timeout_s": 1.0}


class Feeder:
    """A scripted plant in a thread (2 ms, steady turn) and a reader of every
    Rocker_Torque_Cmd with the wall time it arrived."""

    def __init__(self, channel):
        import math
        import threading
        import can
        from helpers import BusReader, ScriptedPlant, measurements
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.plant, self.reader = ScriptedPlant(self.bus), BusReader(self.bus)
        self.m = measurements(roll=math.radians(1.5), steering_wheel_angle=math.radians(25.0), vehicle_speed=27.0,
                              accel_y=4.0, yaw_rate=4.0 / 27.0)
        self.stop = threading.Event()
        self.th = threading.Thread(target=self._run, daemon=True)
        self.th.start()

    def _run(self):
        while not self.stop.is_set():
            self.plant.send(self.m)
            self.reader.read(time.monotonic(), timeout=0.002)

    def torques_after(self, t):
        return [(tt - t, max(abs(v[s]) for s in ("TorqueFL", "TorqueFR", "TorqueRL", "TorqueRR")))
                for tt, v in self.reader.frames.get("Rocker_Torque_Cmd", []) if tt >= t]

    def wait_for_zero(self, t, timeout=30.0):
        """Until a zero torque command after ``t`` has been read (bounded; none if ``t`` is None)."""
        from helpers import wait_until
        if t is not None:
            wait_until(lambda: any(q == 0.0 for _, q in self.torques_after(t)), timeout, "a zero torque command")

    def close(self):
        self.stop.set()
        self.th.join(timeout=10)
        self.bus.shutdown()


def _ramp(feeder, t):
    after = feeder.torques_after(t)
    n = next(k for k, (_, q) in enumerate(after) if q == 0.0)
    mags = [q for _, q in after[:n + 1]]
    return n, after[n][0], mags


def _active_with_torque(daemon):
    return daemon.node.decision is not None and daemon.node.decision.state.name == "ACTIVE" \
        and min(map(abs, daemon.node.torque)) > 20


def test_an_exception_in_the_loop_ramps_out_and_exits_non_zero(caplog):
    """Any exception in a cycle: the torque on the bus falls to zero within the
    ramp (<= 21 frames), the cause is logged, run() returns 1 (systemd restarts)."""
    cfg = parse({"telemetry": {"enabled": False}, "bus": {"channel": "boom"}, "loop": {"freeze_gc": False},
                 "control": {"mode": "FF_PID"}, "safety": LOADED_MACHINE})
    feeder = Feeder("boom")
    when = {}

    def hook(daemon, now):
        if _active_with_torque(daemon) and daemon.node.cycles > 200:
            when["t"] = time.monotonic()
            raise ZeroDivisionError("injected")

    try:
        rc = Daemon(cfg, controller_hook=hook).run(max_cycles=20000)
        feeder.wait_for_zero(when.get("t"))          # the reader thread takes the last frames off the bus
    finally:
        feeder.close()
    assert rc == 1 and "t" in when
    n, t_zero, mags = _ramp(feeder, when["t"])
    assert n <= 21 and all(b <= a + 1e-6 for a, b in zip(mags, mags[1:])), mags
    assert mags[0] > 20, "the ramp starts from the torque that was on"
    assert "ZeroDivisionError in the control loop: injected" in caplog.text
    assert "ramp-out (ZeroDivisionError" in caplog.text
    during = [v["State"] for tt, v in feeder.reader.frames["Controller_Status"] if tt >= when["t"]]
    assert during and set(during) == {CONTRACT.states.index("STOPPING")}, "the ramp-out is STOPPING on the bus"
    print(f"exception -> zero torque on the bus: {1000 * t_zero:.1f} ms, {n} frames")


class FailingBus:
    """A virtual bus whose recv raises while ``failing`` (once, or for good)."""

    def __init__(self, channel):
        import can
        self.inner = can.Bus(interface="virtual", channel=channel)
        self.failing = 0            # recv calls left that raise (-1: for good)

    def recv(self, timeout=None):
        import can
        if self.failing:
            self.failing -= self.failing > 0
            raise can.CanOperationError("could not unpack received message")
        return self.inner.recv(timeout)

    def send(self, msg, timeout=None):
        self.inner.send(msg, timeout)

    def shutdown(self):
        self.inner.shutdown()


def test_receive_errors_transient_go_on_persistent_ramp_out(caplog):
    """One bad datagram: counted, the loop goes on. Receive failing for good (an
    interface down): one BusFatalError, the ramp-out on the bus, exit 1."""
    cfg = parse({"telemetry": {"enabled": False}, "bus": {"channel": "rxerr"}, "loop": {"freeze_gc": False},
                 "control": {"mode": "FF_PID"}, "safety": LOADED_MACHINE})
    feeder = Feeder("rxerr")
    bus = FailingBus("rxerr")
    when = {}

    def hook(daemon, now):
        if "one" not in when and _active_with_torque(daemon):
            when["one"] = daemon.node.cycles
            bus.failing = 1
        elif "one" in when and "t" not in when and daemon.node.cycles > when["one"] + 100:
            # what the test asserts is kept and asserted after the run: an assertion
            # raised in here would be the loop's failure, taken by its shutdown path
            when["errors_after_one"], when["active_after_one"] = daemon.port.receive_errors, \
                _active_with_torque(daemon)
            dec = daemon.node.decision
            when["seen"] = (dec.state.name, dec.mode, fault_names(dec.faults), daemon.node.torque,
                            [e.message for e in daemon.node.events][-5:])
            when["t"] = time.monotonic()
            bus.failing = -1

    try:
        d = Daemon(cfg, bus=bus, controller_hook=hook)
        rc = d.run(max_cycles=20000)
        feeder.wait_for_zero(when.get("t"))
    finally:
        feeder.close()
        bus.shutdown()
    assert "t" in when, (when, d.exit_cause)
    assert when["errors_after_one"] == 1, "one bad datagram: counted"
    assert when["active_after_one"], ("one bad datagram: the loop goes on, ACTIVE with torque", when["seen"])
    assert rc == 1, d.exit_cause
    assert "fatal bus error: receive keeps failing" in caplog.text
    n, t_zero, mags = _ramp(feeder, when["t"])
    assert n <= 21 + 25 and mags[0] > 20      # + the 50 ms the failure must persist before it is fatal
    print(f"receive failing for good -> zero torque on the bus: {1000 * t_zero:.1f} ms")


@pytest.mark.slow
def test_start_up_errors_exit_promptly_and_non_zero(tmp_path):
    """The console scripts themselves (the smoke test of test_daemon_config's
    in-process cases): a configuration the daemon cannot run (an unknown trigger
    message) ends `palsctl run` by itself with exit 2 and one line, and
    check-config refuses it alike. (A zenoh port already taken:
    test_cli_errors.py::test_run_on_a_port_in_use_says_which.)"""
    from helpers import one_line
    bad = tmp_path / "bad.toml"
    bad.write_text('[loop]\nclock = "frame"\ntrigger = "Nope"\n[telemetry]\nenabled = false\n')
    for args in (("run", "--config", str(bad)), ("check-config", str(bad))):
        out = subprocess.run([PALSCTL, *args], capture_output=True, text=True, timeout=120)
        assert out.returncode == 2, (args, out.stderr)
        assert one_line(out).startswith("palsctl: error: loop.trigger: 'Nope' not one of"), out.stderr


@pytest.mark.slow
def test_sigterm_during_start_up_ends_the_process(tmp_path):
    """SIGTERM before the loop runs ends the process, whenever it comes: at once
    (before Python has even started: the default action) or after the daemon's
    handler is installed (the handler re-raises it with the default action:
    test_a_signal_before_the_loop_ends_the_process, in process). No sleep to
    aim at the imports: on a loaded machine it can land anywhere."""
    cfg = tmp_path / "c.toml"
    cfg.write_text('[bus]\nchannel = "early"\n[telemetry]\nenabled = false\n')
    proc = subprocess.Popen([PALSCTL, "run", "--config", str(cfg)], stderr=subprocess.PIPE, text=True)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=60) in (-signal.SIGTERM, 0)


def test_a_signal_before_the_loop_ends_the_process(monkeypatch):
    """The daemon's handler, before the loop runs (opening the bus and zenoh can
    take seconds): the signal goes back to its default action and is raised
    again, so the process ends as if there were no handler."""
    calls = []
    monkeypatch.setattr(signal, "signal", lambda signum, handler: calls.append(("signal", signum, handler)))
    monkeypatch.setattr(os, "kill", lambda pid, signum: calls.append(("kill", pid, signum)))
    d = Daemon(parse({"telemetry": {"enabled": False}, "bus": {"channel": "early-inproc"}}))
    try:
        d._on_signal(signal.SIGTERM, None)
    finally:
        d.close()
    assert calls == [("signal", signal.SIGTERM, signal.SIG_DFL), ("kill", os.getpid(), signal.SIGTERM)]
    assert not d.stop_event.is_set()


def test_ramp_out_stays_on_the_frame_clock():
    """On the frame clock the ramp-out's telemetry goes on from the frame time
    base (it used to jump to time.monotonic(): 6 s -> 357 s on the last sample)."""
    from palsctl.telemetry.sink import QueueSink
    cfg = parse({"telemetry": {"enabled": False}, "bus": {"channel": "frame-ramp"},
                 "loop": {"freeze_gc": False, "clock": "frame", "trigger_timeout_s": 1.0}})
    feeder = Feeder("frame-ramp")
    d = Daemon(cfg)
    d.sink = d.node.sink = QueueSink(100000)
    try:
        d.run(max_cycles=300)
    finally:
        feeder.close()
    stamps = [p["t_ns"] for _, p, _ in d.sink.take(0.0)]
    last_cycle = d.node.step.t
    assert stamps and max(stamps) <= (last_cycle + 0.1) * 1e9, (max(stamps), last_cycle)
    # one period per trigger: a cycle each, and those found waiting behind a trigger (a loop that fell behind
    # under load: counted as overruns) one period each, without a cycle
    triggers = 300 - 1 + d.node.overruns
    assert abs(last_cycle - triggers * 0.002) < 0.05, ("the frame time base: one period per trigger",
                                                       last_cycle, d.node.overruns)
