"""The frame clock starts with the first trigger frame: before it the daemon
runs no cycle (its t stays 0, so a lockstep bench's telemetry starts at the
plant's t = 0) yet keeps the systemd watchdog fed and stops at once when asked;
the first trigger frame is t = 0, each further one + 1 period."""

import threading
import time

from palsctl.config import parse
from palsctl.runtime.daemon import Daemon


class Notifier:
    def __init__(self):
        self.sent = []
        self.enough = threading.Event()

    def notify(self, state):
        self.sent.append(state)
        if self.sent.count("WATCHDOG=1") >= 3:
            self.enough.set()
        return True

    def close(self):
        pass


def test_no_cycle_before_the_first_trigger_and_the_watchdog_still_fed(monkeypatch):
    monkeypatch.setenv("WATCHDOG_USEC", "200000")
    monkeypatch.delenv("WATCHDOG_PID", raising=False)
    cfg = parse({"telemetry": {"enabled": False}, "bus": {"channel": "frame-start"},
                 "loop": {"freeze_gc": False, "clock": "frame", "trigger_timeout_s": 2.0}})
    notifier = Notifier()
    d = Daemon(cfg, notifier=notifier)
    th = threading.Thread(target=d.run, daemon=True)
    th.start()
    try:
        assert notifier.enough.wait(30), notifier.sent       # pings every 0.1 s with trigger_timeout_s = 2 s
    finally:
        d.request_stop()
        th.join(timeout=30)
    assert not th.is_alive() and d.exit_cause == "stop requested"
    assert d.node.cycles == 0 and d.node.step.t == 0.0


def test_the_first_trigger_frame_is_t_zero():
    import can
    from helpers import ScriptedPlant, measurements
    cfg = parse({"telemetry": {"enabled": False}, "bus": {"channel": "frame-zero"},
                 "loop": {"freeze_gc": False, "clock": "frame", "trigger_timeout_s": 2.0}})
    seen, ran = [], threading.Event()

    def hook(dd, now):
        seen.append(now)
        if len(seen) >= 3:
            dd.request_stop()
        ran.set()
    d = Daemon(cfg, controller_hook=hook)
    bus = can.Bus(interface="virtual", channel="frame-zero")
    plant, stop = ScriptedPlant(bus), threading.Event()

    def feed():
        time.sleep(0.3)                          # the daemon idles first: that time is not on its clock
        while not stop.is_set():                 # in lockstep: the next set once the daemon ran a cycle
            ran.clear()
            plant.send(measurements())
            ran.wait(timeout=10)
    th = threading.Thread(target=feed, daemon=True)
    th.start()
    try:
        d.run()
    finally:
        stop.set()
        th.join(timeout=10)
        bus.shutdown()
    assert seen[:3] == [0.0, 0.002, 0.004], seen


def test_trigger_frames_found_waiting_are_periods_behind_counted_as_overruns():
    """Five sensor sets queued before the daemon reads (a stall, or a replay
    faster than the loop): the first trigger frame starts the clock, the four
    behind it move it on a period each and count as four skipped periods, so
    the one cycle run is at the newest set's time, 4 periods, with 4 overruns
    (before: t = 0 and none counted)."""
    import can
    from helpers import ScriptedPlant, measurements
    cfg = parse({"telemetry": {"enabled": False}, "bus": {"channel": "frame-behind"},
                 "loop": {"freeze_gc": False, "clock": "frame", "trigger_timeout_s": 2.0}})
    seen = []
    d = Daemon(cfg, controller_hook=lambda dd, now: (seen.append(now), dd.request_stop()))
    bus = can.Bus(interface="virtual", channel="frame-behind")
    plant = ScriptedPlant(bus)
    try:
        for _ in range(5):
            plant.send(measurements())
        d.run(max_cycles=1)
    finally:
        bus.shutdown()
    period = cfg.loop.period
    assert d.node.cycles == 1 and abs(seen[0] - 4 * period) < 1e-12, seen
    assert d.node.status()["overruns"] == 4, d.node.status()
