"""Journal priorities: sd-daemon <N> prefixes when stderr is the journal, and one
mapping from the supervisor's event levels to log levels."""

import logging
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from helpers import PALSCTL, measurements, ScriptedPlant

from palsctl.config import parse
from palsctl.runtime.daemon import Daemon
from palsctl.runtime.journal import EVENT_LEVELS, JournalFormatter, stderr_is_journal, syslog_priority
from palsctl.telemetry.schemas import LOG_LEVELS, SCHEMAS



def journal_stream(path: Path) -> str:
    st = os.stat(path)
    return f"{st.st_dev}:{st.st_ino}"


def test_syslog_priorities():
    assert [syslog_priority(x) for x in (logging.CRITICAL, logging.ERROR, logging.WARNING, logging.INFO,
                                         logging.DEBUG)] == [2, 3, 4, 6, 7]
    assert syslog_priority(logging.WARNING + 5) == 4      # a custom level between two takes the lower one's


def test_every_line_of_a_record_carries_its_priority():
    try:
        raise ValueError("boom")
    except ValueError:
        rec = logging.LogRecord("palsctl", logging.ERROR, __file__, 1, "first\nsecond", None, sys.exc_info())
    lines = JournalFormatter("%(name)s: %(message)s").format(rec).splitlines()
    assert len(lines) > 3 and all(line.startswith("<3>") for line in lines)   # message and traceback
    assert lines[0] == "<3>palsctl: first"


def test_stderr_is_the_journal_only_when_journal_stream_names_it(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.write_text("")
    b.write_text("")
    with open(a, "w") as fa:
        assert stderr_is_journal(fa, {"JOURNAL_STREAM": journal_stream(a)})
        assert not stderr_is_journal(fa, {"JOURNAL_STREAM": journal_stream(b)})   # inherited, redirected
        assert not stderr_is_journal(fa, {})
        assert not stderr_is_journal(fa, {"JOURNAL_STREAM": "garbage"})


def test_event_levels_are_the_telemetry_levels_in_the_same_order():
    """Every event level has a journal level and a foxglove.Log level the events
    schema allows, and the two agree in order (info < warning < error in both)."""
    enum = set(SCHEMAS["events"]["properties"]["level"]["enum"])
    assert set(EVENT_LEVELS) == set(LOG_LEVELS) and {LOG_LEVELS[k] for k in EVENT_LEVELS} <= enum
    assert sorted(EVENT_LEVELS, key=EVENT_LEVELS.get) == sorted(LOG_LEVELS, key=LOG_LEVELS.get)
    assert EVENT_LEVELS["error"] == logging.ERROR and EVENT_LEVELS["warning"] == logging.WARNING


@pytest.mark.slow
def test_palsctl_run_under_the_journal_prefixes_every_line(tmp_path):
    """The console script with stderr as a 'journal stream': every line has a
    priority; a real-time setting that does not apply is a warning (<4>), the
    start-up lines info (<6>)."""
    cfg = tmp_path / "c.toml"
    cfg.write_text('[bus]\nchannel = "journal"\n[telemetry]\nenabled = false\n[loop]\ncpu = 1023\n')
    err = tmp_path / "stderr"
    with open(err, "w") as f:
        env = dict(os.environ, JOURNAL_STREAM=journal_stream(err))
        r = subprocess.run([PALSCTL, "run", "--config", str(cfg), "--cycles", "20"], stderr=f, env=env,
                           timeout=60)
    lines = err.read_text().splitlines()
    assert r.returncode == 0, lines
    assert lines and all(re.match(r"<[0-7]>\S", line) for line in lines), lines
    assert any(line.startswith("<4>palsctl.realtime: CPU affinity 1023 not applied") for line in lines), lines
    assert any(line.startswith("<6>palsctl: palsctl running") for line in lines), lines


def test_a_transition_has_the_same_level_in_the_log_as_in_the_events(caplog):
    """Frame clock: reach ACTIVE, then the sensor node falls silent (every
    input lost: no rung of the ladder is left) and the supervisor goes SAFE.
    Every event is logged at the level the events carry; -> SAFE is an error in
    both."""
    cfg = parse({"telemetry": {"enabled": False}, "bus": {"channel": "journal-events"}, "control": {"mode": "PID"},
                 "loop": {"freeze_gc": False, "clock": "frame", "trigger_timeout_s": 0.05}})
    import can
    from helpers import FAST, SLOW
    bus = can.Bus(interface="virtual", channel="journal-events")
    plant, stop = ScriptedPlant(bus), threading.Event()

    def feed():
        while not stop.is_set():
            plant.send(measurements())
            time.sleep(0.002)

    def hook(d, now):
        state = d.node.decision.state.name
        if state == "ACTIVE":
            plant.drop = set(FAST) | set(SLOW) | {"Actuator_Health"}
        elif state == "SAFE" and plant.drop:
            d.request_stop()

    d = Daemon(cfg, controller_hook=hook)
    th = threading.Thread(target=feed, daemon=True)
    th.start()
    try:
        with caplog.at_level(logging.INFO, logger="palsctl"):
            d.run(max_cycles=2000)
    finally:
        stop.set()
        th.join(timeout=5)
        bus.shutdown()
    logged = {r.getMessage(): r.levelno for r in caplog.records if r.name == "palsctl"}
    events = list(d.node.events)
    safe = [e for e in events if "-> SAFE" in e.message]
    assert safe and safe[0].level == "error" and logged[safe[0].message] == logging.ERROR
    for e in events[:events.index(safe[0]) + 1]:      # the loop's; the shutdown ramp's are not logged (yet)
        assert logged[e.message] == EVENT_LEVELS[e.level], e
