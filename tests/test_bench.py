"""End to end: the real daemon and the plant node over CAN, in lockstep."""

import subprocess
import sys
from pathlib import Path

import pytest

from palsctl.bus.netns import netns_available
from plant_sim.bench.run import run_bench


# the bench runs the daemon and the plant (processes, a netns); the users of the
# module's virtual bench share an xdist group: built once per run, on one worker
pytestmark = pytest.mark.slow
VIRTUAL_BENCH = pytest.mark.xdist_group("bench-virtual")


def check(summary):
    assert summary["bus"]["lockstep_misses"] == 0
    assert summary["bus"]["crc_errors"] == summary["bus"]["counter_errors"] == summary["bus"]["lost"] == 0
    assert summary["bench"]["outcome"] == summary["batch"]["FF_PID"]["outcome"]
    assert summary["bench_vs_batch_roll_rms_ratio"] == pytest.approx(1.0, abs=0.05)
    run = Path(summary["run_dir"])
    for name in ("timeseries.npz", "bus.log", "summary.json", "plot.png"):     # the bench plots its own run
        assert (run / name).exists(), name
    check_recording(run)
    check_story(summary)
    cantools = Path(sys.executable).with_name("cantools")
    head = "".join((run / "bus.log").open().readlines()[:50])
    out = subprocess.run([str(cantools), "decode", str(Path(__file__).resolve().parent.parent / "dbc" / "pals.dbc")],
                         input=head, capture_output=True, text=True, timeout=60)
    assert "Rocker_Torque_Cmd(" in out.stdout and "IMU_Accel(" in out.stdout


def check_story(summary):
    """The summary leads with what happened: the ladder's rungs (shares of the
    whole run), trips and latches, torque peaks beside the limits, how the daemon
    stopped -- a normal stop (its cycles done, or asked to), never an ERROR line."""
    from plant_sim.bench.story import lines
    d, tq = summary["daemon"], summary["torque"]
    assert sum(r["share"] for r in d["rungs"]) == pytest.approx(1.0, abs=1e-3)
    assert any(r["state"] == "ACTIVE" and r["mode"] == "FF_PID" for r in d["rungs"])
    assert d["stop"] in ("stop requested", f"{d['stop'].split()[0]} cycles done"), d["stop"]
    assert all(len(tq[k]) == 4 for k in ("limit_nm", "commanded_peak_nm", "delivered_peak_nm"))
    assert max(tq["commanded_peak_nm"]) <= max(tq["limit_nm"]) + 0.5
    # a controlled drive never delivers more than its rating (issue 17): 5 % for the current loop's transient
    assert all(c <= 1.05 * m for c, m in zip(tq["controlled_peak_nm"], tq["limit_nm"])), tq
    assert not any("ERROR" in line for line in summary["loop"].get("log", []))
    assert not any("-> SAFE" in e for e in summary["loop"].get("events", [])), summary["loop"]["events"]
    text = "\n".join(lines(summary))
    assert text.startswith("outcome: ") and "ladder" in text and "torque peaks [N m]" in text
    print(text)


def check_recording(run):
    """The bench's MCAP holds the daemon's telemetry and the plant's truth (tyre
    loads for plant-sim fit --from), each valid against its schema."""
    import json

    import jsonschema

    from palsctl.telemetry.recorder import read_messages
    from palsctl.telemetry.schemas import SCHEMAS
    first = {}
    for path in sorted(run.glob("*.mcap")):
        for topic, _, _, data in read_messages(path):
            first.setdefault(topic, json.loads(data))
    for key in ("plant/manoeuvre", "plant/truth", "telemetry/estimate", "telemetry/torque", "plant/summary"):
        jsonschema.validate(first[f"/pals/pals-suv/{key}"], SCHEMAS[key])
    assert first["/pals/pals-suv/plant/manoeuvre"]["name"] == "fishhook"
    check_coverage(run)


def check_coverage(run):
    """``record --check``: the file holds the whole run, every declared topic
    within 1 % of duration x rate, the run ended (its end marker recorded)."""
    from palsctl.telemetry.recorder import check as check_file
    (path,) = sorted(run.glob("*.mcap"))
    c = check_file(path)
    assert c["problems"] == [], c["problems"]
    (r,) = c["declared"]
    assert r["ended"] and r["time_base"] == "simulated"
    assert r["duration_s"] == pytest.approx(r["declared_duration_s"], abs=0.005)
    want = {f"/pals/pals-suv/{k}" for k in ("plant/truth", "telemetry/estimate", "telemetry/torque",
                                             "telemetry/loop", "status")}
    assert want <= set(r["topics"])
    for topic, t in r["topics"].items():
        assert t["coverage"] >= 0.99 and (topic.endswith("/status") or t["coverage"] <= 1.01), (topic, t)
        print(f"{topic}: {t['count']} messages, declared {t['expected']} ({t['rate_hz']:g} Hz x {r['duration_s']:.3f} s)")


@pytest.fixture(scope="module")
def virtual_bench(tmp_path_factory):
    return run_bench("fishhook", 50.0, "FF_PID", "virtual", tmp_path_factory.mktemp("bench"))


@VIRTUAL_BENCH
def test_fishhook_50mph_ff_pid_on_the_virtual_bus(virtual_bench):
    check(virtual_bench)


def test_check_fails_on_a_recording_truncated_by_hand(virtual_bench, tmp_path):
    """The bench's recording cut at 60 % of its bytes: ``record --check`` fails
    (damaged); repaired (a complete MCAP again, what a crashed recorder leaves
    after ``--repair``) it still fails: the run's end marker and 40 % of every
    declared topic are missing."""
    import shutil
    from palsctl.telemetry.recorder import check as check_file, repair
    (src,) = sorted(Path(virtual_bench["run_dir"]).glob("*.mcap"))
    cut = tmp_path / src.name
    shutil.copy(src, cut)
    with cut.open("r+b") as fh:
        fh.truncate(int(src.stat().st_size * 0.6))
    assert any("damaged" in p for p in check_file(cut)["problems"])
    repair(cut)
    problems = check_file(cut)["problems"]
    assert not any("damaged" in p for p in problems)
    assert any("no end-of-run marker" in p for p in problems), problems
    assert any("telemetry/estimate holds" in p for p in problems), problems


def test_plant_truth_and_daemon_estimate_share_the_simulated_clock(virtual_bench):
    """One clock on the lockstep bench: the daemon's telemetry starts at t_ns = 0
    with the plant's first sensor set (it used to carry the idle time before the
    plant started, +10 s in make bench) and lands on the plant's stamps (the same
    k x 2 ms, to the ns: the tables join on t_ns); the lag of the daemon's
    measured roll behind the plant's true roll, fitted on t_ns, is the attitude
    sensor's own (first-order filter + transport delay, suv.toml [sensors])
    within one loop period."""
    import json
    import math
    import numpy as np
    from palsctl.telemetry.recorder import read_messages
    from plant_sim.vehicle.params import load_vehicle
    (path,) = sorted(Path(virtual_bench["run_dir"]).glob("*.mcap"))
    truth, est = {}, {}
    for topic, _, _, data in read_messages(path):
        d = json.loads(data)
        if topic.endswith("/plant/truth"):
            truth[d["t_ns"]] = d["roll"]
        elif topic.endswith("/telemetry/estimate"):
            est[d["t_ns"]] = d["roll"]
    period_ns = 2_000_000
    assert min(est) == min(truth) == 0
    common = set(truth) & set(est)
    assert len(common) >= 0.99 * len(truth), (len(common), len(truth))
    tt, rt = np.array(sorted(truth)) / 1e9, np.array([truth[k] for k in sorted(truth)])
    te, re = np.array(sorted(est)) / 1e9, np.array([est[k] for k in sorted(est)])
    inside = tt <= te[-1] - 0.05
    shifts = np.arange(-0.02, 0.04, 0.0005)
    rms = [float(np.sqrt(np.mean((np.interp(tt[inside] + s, te, re) - rt[inside]) ** 2))) for s in shifts]
    lag = float(shifts[int(np.argmin(rms))])
    sen = load_vehicle("pals").sensors
    expected = 1.0 / (2 * math.pi * sen.attitude_filter_cutoff) + sen.attitude_delay
    print(f"measured roll behind true roll on t_ns: {1000 * lag:.1f} ms (sensor: {1000 * expected:.1f} ms)")
    assert abs(lag - expected) <= period_ns / 1e9


def read_log(path):
    """(t, frame id, direction) of every line of a candump log."""
    out = []
    for line in Path(path).read_text().splitlines():
        stamp, _, frame, direction = line.split()
        out.append((float(stamp.strip("()")), int(frame.split("#")[0], 16), direction))
    return out


@VIRTUAL_BENCH
def test_bench_log_carries_simulated_time_direction_and_status_on_time(virtual_bench):
    """bus.log: every frame stamped with the simulated time (from 0, never
    backwards) and its direction seen from the plant (T sent, R received);
    Controller_Status within 1 % of one per 10 ms of simulated time."""
    from helpers import CODEC
    frames = read_log(Path(virtual_bench["run_dir"]) / "bus.log")
    times = [t for t, _, _ in frames]
    assert times[0] == 0.0 and all(b >= a for a, b in zip(times, times[1:]))
    direction = {CODEC.by_id(i).name: d for _, i, d in frames}
    assert direction["IMU_Accel"] == "T" and direction["Rocker_Torque_Cmd"] == "R"
    status = [t for t, i, _ in frames if i == CODEC.spec("Controller_Status").frame_id]
    expected = (times[-1] - times[0]) / 0.010
    assert len(status) == pytest.approx(expected, rel=0.01), (len(status), expected)
    print(f"bench log: {len(status)} Controller_Status over {times[-1]:.3f} s simulated ({expected:.1f} due)")


@VIRTUAL_BENCH
def test_bench_log_replays_into_a_daemon_with_can_player(virtual_bench, monkeypatch):
    """``python -m can.player bus.log`` (virtual bus) into a daemon on the frame
    clock: the replay finishes in the log's own time, the daemon runs at most one
    cycle per replayed trigger frame (behind the replay it takes the backlog in
    one cycle, no catch-up burst), reaches ACTIVE and commands torque (or, where
    a loaded machine stalled the replay's process, leaves its rung for overruns
    and late commands alone) and stops on its own when the frames end."""
    import threading
    import time
    import can
    import can.player
    from palsctl.config import parse
    from palsctl.runtime.daemon import Daemon
    from helpers import BusReader, CODEC
    full = Path(virtual_bench["run_dir"]) / "bus.log"
    log = full.with_name("plant-side.log")      # the plant's frames only: the recorded daemon's commands on
    log.write_text("".join(line + "\n" for line in full.read_text().splitlines()     # the bus would be a
                           if line.split()[-1] == "T"))                            # foreign sender (issue 18)
    frames = read_log(log)
    triggers = sum(i == CODEC.spec("Ride_Height").frame_id for _, i, _ in frames)
    cfg = parse({"bus": {"channel": "replay"}, "loop": {"clock": "frame", "freeze_gc": False,
                                                        "trigger_timeout_s": 2.0},
                 "control": {"mode": "FF_PID"}, "telemetry": {"enabled": False}})
    watch = can.Bus(interface="virtual", channel="replay")
    reader = BusReader(watch)
    daemon = Daemon(cfg, idle_exit=1.0)
    monkeypatch.setattr("sys.argv", ["can.player", "-i", "virtual", "-c", "replay", str(log)])
    done = {}

    def play():
        t0 = time.monotonic()
        can.player.main()
        done["wall_s"] = time.monotonic() - t0

    th = threading.Thread(target=play)
    th.start()
    try:
        rc = daemon.run(max_cycles=triggers + 10)
    finally:
        th.join(timeout=120)
        reader.read()
        watch.shutdown()
    # finished within the bounded join: the bug this guards against waited for the log's absolute stamps (decades)
    assert "wall_s" in done, "can.player finished within the 120 s join, in the log's own time"
    assert rc == 0 and 0 < daemon.node.cycles <= triggers and "no trigger frame" in daemon.exit_cause
    # ACTIVE and torque -- unless the machine starved this process: can.player then sends the backlog in a
    # burst (it sleeps to the log's absolute times), the daemon finds triggers waiting behind a trigger
    # (overruns) and late commands, and it must say so rather than run on inputs it is late for
    messages = [e.message for e in daemon.node.events]
    left = [m for m in messages if "-> DEGRADED" in m or "-> SAFE" in m]
    reached = any("-> ACTIVE" in m for m in messages)
    assert reached or (daemon.node.overruns and left), messages[:12]     # only a starved loop misses ACTIVE
    assert all("OVERRUN" in m or "LATE_COMMAND" in m for m in left), messages[:12]   # and nothing else
    if reached and not left:
        assert max(max(abs(v[s]) for s in CODEC.spec("Rocker_Torque_Cmd").signals)
                   for _, v in reader.frames["Rocker_Torque_Cmd"]) > 20
    print(f"can.player replayed {len(frames)} frames ({frames[-1][0]:.2f} s) in {done['wall_s']:.2f} s; "
          f"daemon: {daemon.node.cycles} cycles for {triggers} trigger frames")


@pytest.mark.skipif(not netns_available(), reason="cannot create a network namespace (unshare -n needs root)")
def test_fishhook_50mph_ff_pid_across_processes_on_udp_multicast(tmp_path):
    s = run_bench("fishhook", 50.0, "FF_PID", "netns", tmp_path)
    check(s)
    v = run_bench("fishhook", 50.0, "FF_PID", "virtual", tmp_path / "v")
    # same outcome; the figures agree to 1e-5 (only the INIT window can differ with start-up order)
    assert s["bench"]["roll_rms_deg"] == pytest.approx(v["bench"]["roll_rms_deg"], rel=1e-3)


@pytest.mark.skipif(not netns_available(), reason="cannot create a network namespace (unshare -n needs root)")
def test_sigkilled_daemon_fails_safe_and_recovers(tmp_path):
    """The plant zeroes torque when palsctl dies (SIGKILL), counts it, and a
    restarted daemon commands torque again (ACTIVE or DEGRADED); nothing hangs."""
    import json
    from palsctl.bus.netns import run_in_netns
    probe = Path(__file__).with_name("kill_probe.py")
    # the bound is above the probe's own (120 + 10 + 120 s for its steps, 30 s for the
    # last daemon's exit): a slow machine fails in the probe, which says at which step
    r = run_in_netns([[sys.executable, str(probe), str(tmp_path)]], timeout=420, workdir=tmp_path)
    assert r.returncodes == [0], r.stderr
    v = json.loads(r.stdout[0].strip().splitlines()[-1])
    assert v["torque_before"] > 5.0, r.stderr
    # an ordering, not a latency: every poll on which the plant had timed the
    # commands out applied zero torque (how soon after the kill is printed)
    assert v["polls_timed_out"] > 0 and v["max_torque_timed_out"] == 0.0, v
    print(f"SIGKILL -> zero torque at the plant after {v['zero_after_kill_s']} s")
    assert v["timeouts"] >= 1
    assert v["running_after_restart"] and v["torque_after_restart"] > 5.0
    assert v["daemon_b_exit"] == 0


def test_a_plant_stall_does_not_break_the_lockstep(tmp_path, monkeypatch):
    """The plant stops for 60 ms mid-manoeuvre (a VM stall, a GC pause): the
    daemon on the frame clock must wait for the next trigger, not run a cycle on
    wall time and answer that step twice (bench config: loop.trigger_timeout_s)."""
    import time
    from plant_sim.vehicle.sensors import SensorModel
    sample, calls = SensorModel.sample, [0]

    def stalling(self, *args):
        calls[0] += 1
        if calls[0] in (800, 1600):
            time.sleep(0.06)
        return sample(self, *args)

    monkeypatch.setattr(SensorModel, "sample", stalling)
    s = run_bench("fishhook", 50.0, "FF_PID", "virtual", tmp_path)
    check(s)
    # no ACTIVE -> SAFE at all: not in the stalls, not at the end (the stop ends the daemon's wait at once)
    assert not any("-> SAFE" in e for e in s["loop"]["events"]), s["loop"]["events"]
