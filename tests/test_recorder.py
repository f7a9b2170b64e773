"""palsctl record: zenoh -> MCAP with Foxglove's conventions; --check tells
good recordings from damaged and foreign files; --repair; retention; export;
the monitor."""

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import jsonschema
import pytest
from mcap.reader import make_reader

from helpers import PALSCTL, daemon_config, DaemonProcess, Lines, palsctl, wait_until
from palsctl.telemetry import recorder
from palsctl.telemetry.zenoh_io import free_loopback_port

pytestmark = pytest.mark.xdist_group("recorder")      # one worker builds the module's recording


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """Three seconds of a running daemon's telemetry, recorded by `palsctl record`."""
    tmp = tmp_path_factory.mktemp("rec")
    port = free_loopback_port()
    wall0 = time.time_ns()
    with DaemonProcess(daemon_config(tmp, port, "rec")):
        rec = subprocess.Popen([PALSCTL, "record", "--connect", f"tcp/127.0.0.1:{port}", "--out", str(tmp / "rec")],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        err = Lines(rec.stderr)
        # its subscription is matched: the events will reach it
        assert err.wait("first sample", 60), "record never got a sample: " + "".join(err.lines)
        path = next((tmp / "rec").glob("*.mcap"))
        t_ask = time.time_ns()
        for mode in ("OFF", "PID"):          # two events on the way (and mode set's acknowledgement)
            ack = palsctl("mode", "set", mode, "--connect", f"tcp/127.0.0.1:{port}")
            assert ack.returncode == 0 and f"mode {mode} accepted" in ack.stdout, ack.stderr
        t_acked = time.time_ns()

        def after_the_answers():              # on disk: both events, and >= 1 s of the loop's telemetry after them
            got = [(t.rsplit("/", 1)[-1], log_ns) for t, _, log_ns, _ in recorder.read_messages(path)]
            return (sum(topic == "events" and ns >= t_ask for topic, ns in got) >= 2
                    and sum(topic == "loop" and ns >= t_acked for topic, ns in got) >= 200)
        wait_until(after_the_answers, 120, "both mode events and 200 loop samples after them in the recording")
        rec.send_signal(signal.SIGTERM)
        rec.wait(timeout=60)
        out, err = rec.stdout.read(), err.text()
    assert rec.returncode == 0, err
    info = json.loads(out.strip().splitlines()[-1])
    return Path(info["files"][0]), info, wall0, time.time_ns()


@pytest.mark.slow
def test_record_writes_foxglove_conventions(recording):
    path, info, wall0, wall1 = recording
    assert info["messages"] > 100
    n, topics, schemas = 0, set(), {}
    with open(path, "rb") as fh:
        for schema, channel, message in make_reader(fh).iter_messages():
            payload = json.loads(message.data)
            jsonschema.validate(payload, json.loads(schema.data))
            topics.add(channel.topic)
            schemas[channel.topic] = schema.name
            # one clock domain: publish_time is the producer's wall stamp, log_time the recorder's receipt
            assert message.publish_time == payload["wall_ns"]
            assert wall0 <= message.publish_time <= message.log_time <= wall1
            n += 1
    assert n == info["messages"]
    assert all(t.startswith("/pals/pals-suv/") for t in topics), topics
    assert schemas["/pals/pals-suv/events"] == "foxglove.Log"
    assert schemas["/pals/pals-suv/telemetry/estimate"] == "pals.Estimate"


@pytest.mark.slow
def test_check_several_files_and_bad_ones(recording, tmp_path):
    path = recording[0]
    out = palsctl("record", "--check", path, path)
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout[:out.stdout.index("\n}\n") + 2])
    loop = summary["topics"]["/pals/pals-suv/telemetry/loop"]
    assert loop["count"] > 100        # and none of the numbered samples dropped (returncode 0: the seq coverage)
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(os.urandom(4096))
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    empty = tmp_path / "empty.mcap"
    _write_mcap(empty, [])
    for bad, why in ((garbage, "not an MCAP file"), (truncated, "damaged"), (empty, "missing topics")):
        out = palsctl("record", "--check", path, bad)
        assert out.returncode == 1, (bad, out.stdout)
        assert f"palsctl: {bad}: {why}" in out.stderr


def _write_mcap(path, topics, log_times_ns=None):
    f = recorder.McapFile(path, 1024)
    for t, ns in zip(topics, log_times_ns or [1] * len(topics)):
        f.write(t, {"title": "x", "type": "object"}, b"{}", ns, ns)
    f.close()


def test_check_reports_each_topics_count_duration_and_largest_gap(tmp_path):
    """--check's per-topic figures from the log times the file holds (here
    chosen, so the figures are known): messages, first-to-last and the largest
    gap between consecutive messages of one topic [s]."""
    path = tmp_path / "gaps.mcap"
    a, b = "/pals/v/telemetry/loop", "/pals/v/status"
    _write_mcap(path, [a, b, a, a, a, b], [int(t * 1e9) for t in (1.0, 1.1, 1.5, 3.0, 3.25, 4.0)])
    topics = recorder.check(path)["topics"]
    assert topics[a]["count"] == 4 and topics[b]["count"] == 2
    assert topics[a]["max_gap_s"] == pytest.approx(1.5) and topics[a]["duration_s"] == pytest.approx(2.25)
    assert topics[b]["max_gap_s"] == pytest.approx(2.9) and topics[b]["duration_s"] == pytest.approx(2.9)


@pytest.mark.slow
def test_sigkilled_recorder_is_repaired(tmp_path):
    port = free_loopback_port()
    with DaemonProcess(daemon_config(tmp_path, port, "kill")):
        rec = subprocess.Popen([PALSCTL, "record", "--connect", f"tcp/127.0.0.1:{port}", "--out",
                                str(tmp_path / "rec")], stderr=subprocess.PIPE, text=True)
        err = Lines(rec.stderr)
        assert err.wait("recording to", 60), "record never opened its file: " + "".join(err.lines)
        path = next((tmp_path / "rec").glob("*.mcap"))
        def on_disk():                              # flushed chunks: >= 300 messages, every expected topic
            msgs = list(recorder.read_messages(path))
            topics = {t.split("/", 3)[-1] for t, *_ in msgs}
            return len(msgs) >= 300 and set(recorder.EXPECTED) <= topics
        wait_until(on_disk, 120, "300 messages of every expected topic on disk", poll=0.2)
        rec.send_signal(signal.SIGKILL)
        rec.wait(timeout=10)
    kept = list(recorder.read_messages(path))
    assert all(t.startswith("/pals/pals-suv/") for t, *_ in kept)
    with open(path, "rb") as fh:
        with pytest.raises(Exception):
            make_reader(fh).get_summary().statistics     # the default reader needs the summary a kill never wrote
    out = palsctl("record", "--check", path)
    assert out.returncode == 1 and "damaged" in out.stderr
    out = palsctl("record", "--repair", path)
    assert out.returncode == 0, out.stderr
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary.statistics.message_count == len(kept) >= 300
    assert palsctl("record", "--check", path).returncode == 0
    out = palsctl("record", "--repair", path)
    assert out.returncode == 2 and "already complete" in out.stderr


def test_retention_deletes_the_oldest_beyond_size_and_age(tmp_path):
    now = time.time()
    files = []
    for i in range(5):
        p = tmp_path / f"pals-2026010{i}-000000-000.mcap"
        p.write_bytes(b"x" * 1000)
        os.utime(p, (now - 3600 * (5 - i), now - 3600 * (5 - i)))      # 5 h .. 1 h old
        files.append(p)
    other = tmp_path / "notes.txt"
    other.write_text("kept")
    assert recorder.prune(tmp_path, keep_bytes=3000, keep_seconds=None, keep=files[-1], now=now) == files[:2]
    assert recorder.prune(tmp_path, keep_bytes=None, keep_seconds=2.5 * 3600, keep=files[-1], now=now) == [files[2]]
    assert [p.exists() for p in files] == [False, False, False, True, True] and other.exists()


@pytest.mark.slow
def test_export_csv_and_parquet(recording, tmp_path):
    import csv

    import pyarrow.parquet as pq
    path = recording[0]
    out = palsctl("export", path, "--csv", "--out", tmp_path / "csv")
    assert out.returncode == 0, out.stderr
    with open(tmp_path / "csv" / "pals_pals-suv_telemetry_torque.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) > 100
    assert {"log_time_ns", "t_ns", "wall_ns", "commanded_fl", "commanded_rr", "measured_fl"} <= set(rows[0])
    out = palsctl("export", path, "--parquet", "--out", tmp_path / "pq")
    assert out.returncode == 0, out.stderr
    t = pq.read_table(tmp_path / "pq" / "pals_pals-suv_events.parquet")
    assert {"timestamp_sec", "timestamp_nsec", "level", "message"} <= set(t.column_names)
    assert t.num_rows >= 1 and set(t.column("level").to_pylist()) <= {1, 2, 3, 4, 5}
    import pyarrow as pa
    tq = pq.read_table(tmp_path / "pq" / "pals_pals-suv_telemetry_torque.parquet")
    assert tq.schema.field("t").type == pa.timestamp("ns")          # t_ns as a time column, first
    assert tq.column_names[0] == "t" and tq.column("t")[0].value == tq.column("t_ns")[0].as_py()
    assert tq.schema.field("commanded_fl").metadata[b"unit"] == b"N m"      # units in the field metadata
    assert tq.schema.field("log_time_ns").metadata[b"unit"] == b"ns"
    assert tq.schema.metadata[b"time_base"] == b"monotonic"


def test_monitor_snapshot_is_whole_once_every_daemon_topic_came():
    """What `monitor --once` waits for (bounded by --seconds): a sample of each
    of the daemon's topics; events and the plant's truth are not needed."""
    from types import SimpleNamespace

    from palsctl.telemetry.monitor import MonitorState

    def sample(key):
        return SimpleNamespace(key_expr=f"pals/pals-suv/{key}",
                               payload=SimpleNamespace(to_string=lambda: json.dumps({"t_ns": 0})))
    state = MonitorState()
    for key in ("status", "telemetry/estimate", "events", "plant/truth", "telemetry/torque"):
        state.on_sample(sample(key))
        assert not state.complete.is_set(), key
    state.on_sample(sample("telemetry/loop"))
    assert state.complete.is_set()


@pytest.mark.slow
def test_monitor_snapshot(tmp_path):
    port = free_loopback_port()
    with DaemonProcess(daemon_config(tmp_path, port, "mon")):
        # --once prints as soon as every daemon topic has come; --seconds only bounds the wait
        out = palsctl("monitor", "--connect", f"tcp/127.0.0.1:{port}", "--once", "--seconds", 60, timeout=120)
    assert out.returncode == 0, out.stderr
    text = out.stdout
    assert "palsctl monitor" in text and "state INIT" in text and "rocker torque" in text
    assert "[km/h]" in text and "[deg]" in text and "[N·m]" in text      # units, not eaten as rich markup


@pytest.mark.slow
def test_monitor_says_when_the_daemon_is_gone(tmp_path):
    from rich.console import Console

    from palsctl.telemetry.monitor import MonitorState, render
    from palsctl.telemetry.zenoh_io import connect
    port = free_loopback_port()
    d = DaemonProcess(daemon_config(tmp_path, port, "gone"))
    state = MonitorState()
    session = connect([f"tcp/127.0.0.1:{port}"])
    subs = [session.declare_subscriber("pals/pals-suv/**", state.on_sample),
            session.liveliness().declare_subscriber("pals/pals-suv/alive/palsctl", state.on_alive, history=True)]
    try:
        wait_until(lambda: "status" in state.latest and state.alive is True, 60, "a status and the liveliness token")
        d.stop()
        wait_until(lambda: state.alive is False, 60, "the liveliness token to go")
        console = Console(width=140, record=True)
        console.print(render(state, "pals-suv"))
        text = console.export_text()
    finally:
        d.stop()
        for s in subs:
            s.undeclare()
        session.close()
    assert state.alive is False
    assert "DAEMON GONE" in text and "(stale)" in text


@pytest.mark.slow
def test_plot_a_run_and_a_recording(tmp_path, recording):
    from plant_sim.study.plotcmd import plot
    from plant_sim.scenarios.manoeuvres import StepSteer
    from plant_sim.vehicle.params import load_vehicle
    from plant_sim.sim import simulate
    r = simulate(load_vehicle("passive"), StepSteer())
    r.save_npz(tmp_path / "timeseries.npz")
    png = plot(tmp_path)
    assert png.exists() and png.stat().st_size > 10000
    assert plot(recording[0]).exists()


@pytest.mark.slow
def test_monitor_keeps_working_when_the_daemon_restarts(tmp_path):
    from palsctl.telemetry.monitor import MonitorState
    from palsctl.telemetry.zenoh_io import connect
    port = free_loopback_port()
    cfg = daemon_config(tmp_path, port, "restart")
    seen = []
    d = DaemonProcess(cfg)
    state = MonitorState()
    session = connect([f"tcp/127.0.0.1:{port}"])
    sub = session.declare_subscriber("pals/pals-suv/telemetry/loop",
                                     lambda s: (state.on_sample(s), seen.append(json.loads(s.payload.to_string())["cycles"])))
    try:
        # long enough that the restarted daemon's count is lower
        wait_until(lambda: seen and seen[-1] >= 2500, 120, "the loop's cycle count to reach 2500")
        d.stop()
        n_before = len(seen)
        d = DaemonProcess(cfg)
        wait_until(lambda: len(seen) > n_before + 50, 60, "50 samples from the restarted daemon")
    finally:
        d.stop()
        sub.undeclare()
        session.close()
    after = seen[n_before:]
    assert after and min(after) < max(seen[:n_before]), "samples from the restarted daemon (its cycle count restarted)"


def test_monitor_shows_plant_truth_and_history_with_units():
    from rich.console import Console

    from palsctl.telemetry.monitor import MonitorState, render, sparkline
    state = MonitorState()
    state.alive = True
    for k in range(50):
        state.latest["telemetry/estimate"] = {"roll": 0.01 * k, "pitch": -0.02, "ay_meas": 0.1 * k, "ay_est": 0.1 * k,
                                              "ax_meas": 0.0, "ax_est": 0.0, "speed": 27.78}
        state.history["roll"].append(0.01 * k)
        state.history["ay"].append(0.1 * k)
    state.latest["plant/truth"] = {"roll": 0.0873, "pitch": -0.01, "ay": 4.0, "ax": 0.0, "vx": 27.78}
    state.stamp["plant/truth"] = 0.0
    console = Console(width=160, record=True)
    console.print(render(state, "pals-suv"))
    text = console.export_text()
    assert "plant truth" in text and "+5.00" in text          # truth roll 0.0873 rad in deg
    assert "100.0" in text                                    # 27.78 m/s in the [km/h] column
    assert sparkline([0.0, 1.0, 2.0]) == "▁▅█" and sparkline(state.history["roll"]) in text
    assert "DAEMON GONE" not in text
