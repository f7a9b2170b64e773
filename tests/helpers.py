"""Test helpers: a scripted sensor peer for the controller node, and a bus reader."""

import subprocess
import sys
from pathlib import Path

from palsctl.bus.e2e import e2e_crc
from palsctl.bus.port import BusPort
from palsctl.contract import contract
from palsctl.control.inputs import FIELDS, ControllerInputs

CONTRACT = contract()
CODEC = CONTRACT.codec
FAST = ("IMU_Accel", "IMU_Rate", "IMU_Attitude", "Ride_Height")
SLOW = ("Steering", "Driver_Pedals", "Actuator_Status")


PALSCTL = str(Path(sys.executable).with_name("palsctl"))     # the installed console script


def palsctl(*args, timeout=60):
    """``palsctl ARGS`` in its own process: the CompletedProcess (text)."""
    return subprocess.run([PALSCTL, *map(str, args)], capture_output=True, text=True, timeout=timeout)


def measurements(**kw) -> ControllerInputs:
    v = dict.fromkeys(FIELDS, 0.0)
    v.update(accel_z=9.81, vehicle_speed=20.0)
    v.update(kw)
    return ControllerInputs(**v)


class ScriptedPlant:
    """Sends the PLANT message set from a ``ControllerInputs``: fast messages every
    call, 10 ms ones every 5th, Actuator_Health every 50th. ``drop`` names
    messages to withhold; ``corrupt`` names messages sent with a bad CRC;
    ``override`` maps message -> {signal: DBC value} sent instead of the inputs'
    (raw: an out-of-range value goes out as is, with a valid CRC and counter)."""

    def __init__(self, bus):
        self.port = BusPort.for_node(bus, CODEC, "PLANT")
        self.k = 0
        self.drop: set = set()
        self.corrupt: set = set()
        self.override: dict = {}
        self.actuator_faults = 0

    def send(self, m) -> None:
        vals = CONTRACT.to_bus(m)
        vals["Actuator_Health"] = {s: (self.actuator_faults if s.startswith("Fault") else 60.0)
                                   for s in CODEC.spec("Actuator_Health").signals}
        names = list(FAST) + (list(SLOW) if self.k % 5 == 0 else []) + (["Actuator_Health"] if self.k % 50 == 0 else [])
        for name in names:
            if name in self.drop:
                continue
            spec = CODEC.spec(name)
            if name in self.override:
                data = bytearray(raw_payload(self.port.tx, name, {**vals[name], **self.override[name]}))
            else:
                data = bytearray(self.port.tx.payload(name, vals[name]))
            if name in self.corrupt:
                data[0] ^= 0x5A
            self.port.send_frame(spec.frame_id, bytes(data))
        self.k += 1


def raw_payload(tx, name: str, values) -> bytes:
    """An E2E-valid payload with ``values`` packed as they are (no saturation to
    the DBC range: what a faulty or hostile sender puts out)."""
    spec = CODEC.spec(name)
    counter = tx.next_counter(name)
    raw = bytearray(spec.message.encode({"CRC": 0, "Counter": counter, **values}, strict=False, scaling=True))
    raw[0] = e2e_crc(spec.data_id, raw)
    return bytes(raw)


class BusReader:
    """Every contract frame on ``bus`` (through the port's filter), decoded, with
    the time the test's clock gave: ``frames[name] -> [(t, values), ...]``."""

    def __init__(self, bus, node: str = "PLANT"):
        self.port = BusPort.for_node(bus, CODEC, node)
        self.frames: dict = {}

    def read(self, t: float = 0.0, timeout: float = 0.0) -> None:
        while (msg := self.port.recv(timeout)) is not None:
            spec = CODEC.by_id(msg.arbitration_id)
            if spec is not None:
                self.frames.setdefault(spec.name, []).append((t, CODEC.decode_spec(spec, msg.data)))
            timeout = 0.0

    def last(self, name: str):
        f = self.frames.get(name)
        return f[-1][1] if f else None


def one_line(out) -> str:
    """The one line a CLI error is on stderr (no traceback, nothing else)."""
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in out.stderr, out.stderr
    return lines[0]


def python_path():
    """The control step on its Python path (``InputReader.read`` + ``ControlStep.__call__``) on every
    cycle, no cycle kernel bound: the reference the kernel is held to, and where ``Supervisor.step``
    is a call of its own (a context manager)."""
    from unittest import mock
    from palsctl.runtime.step import ControlStep
    return mock.patch.object(ControlStep, "_bind", lambda self, reader: None)


def flush_peer(k: int, sink, bus, every: int = 64) -> None:
    """Every ``every`` cycles of a lockstep benchmark: the telemetry taken and the peer's receive queue
    emptied (the daemon's commands it does not read), so neither grows over the run."""
    if k % every == 0:
        sink.take(0.0)
        while bus.recv(timeout=0.0) is not None:
            pass


def wait_until(condition, timeout: float, what: str, poll: float = 0.05):
    """Poll ``condition()`` until it is true; fail naming ``what`` after ``timeout``
    seconds. For a state another process or thread reaches (a file on disk, a
    sample received) that no event announces."""
    import time
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(poll)


def last_frame(bus, name, timeout=0.0):
    """Drain ``bus``; decoded values of the last ``name`` frame (None if none)."""
    r = BusReader(bus)
    r.read(timeout=timeout)
    return r.last(name)


def make_node(cfg, bus, sink, calibration):
    """A ControlNode on ``bus`` through the daemon's port."""
    from palsctl.runtime.node import ControlNode
    return ControlNode(cfg, BusPort.for_node(bus, CODEC, "PALSCTL"), sink, calibration)


class Lines:
    """Every line of a child's text stream, read by a thread as they come, so a
    test can wait for one (bounded) without blocking on a silent child."""

    def __init__(self, stream):
        import threading
        self.lines: list[str] = []
        self._cond = threading.Condition()
        self._eof = False

        def read():
            for line in stream:
                with self._cond:
                    self.lines.append(line)
                    self._cond.notify_all()
            with self._cond:
                self._eof = True
                self._cond.notify_all()

        self._thread = threading.Thread(target=read, daemon=True)
        self._thread.start()

    def wait(self, text: str, timeout: float) -> bool:
        """True once a line holds ``text``; False at the end of the stream or after ``timeout`` s."""
        with self._cond:
            return self._cond.wait_for(lambda: any(text in x for x in self.lines) or self._eof, timeout) \
                and any(text in x for x in self.lines)

    def text(self, timeout: float = 10.0) -> str:
        """Everything read, once the stream ended (or after ``timeout`` s)."""
        self._thread.join(timeout)
        with self._cond:
            return "".join(self.lines)


class DaemonProcess:
    """``palsctl run`` in a subprocess, started when its loop is running (its
    "palsctl running" log line: synchronised on readiness, not a sleep); stderr
    is kept in ``log``. A context manager that ends it with SIGTERM."""

    def __init__(self, config_path, *extra, timeout: float = 60.0):
        import subprocess
        import sys
        from pathlib import Path

        self.proc = subprocess.Popen([str(Path(sys.executable).with_name("palsctl")), "run", "--config",
                                      str(config_path), *extra], stderr=subprocess.PIPE, text=True)
        self._stderr = Lines(self.proc.stderr)
        self.log = self._stderr.lines
        if not self._stderr.wait("palsctl running", timeout) or self.proc.poll() is not None:
            self.stop()
            raise RuntimeError("palsctl run did not start: " + "".join(self.log)[-2000:])

    def stop(self) -> int:
        import signal
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        return self.proc.wait(timeout=30)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


def daemon_config(tmp_path, port: int, channel: str, extra: str = "") -> "Path":  # noqa: F821
    """A bench configuration on a virtual bus with zenoh listening on a free loopback port."""
    cfg = tmp_path / f"{channel}.toml"
    cfg.write_text(f'[bus]\nchannel = "{channel}"\n[loop]\nfreeze_gc = false\n'
                   f'[telemetry]\nlisten = ["tcp/127.0.0.1:{port}"]\nrate_hz = 200\n' + extra)
    return cfg
