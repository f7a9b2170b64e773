"""The receive and send path's cost per cycle, ours apart from python-can's (issue 19, item 2).

  .venv/bin/python benchmarks/rx_speed.py [--cycles 6000] [--repeats 3] [--base REV]

The daemon_speed scenario (FF_PID, Kalman source, a scripted peer on python-can's
virtual bus, lockstep): per cycle, the medians of
* drain: ``ControlNode.drain`` (python-can recv, the port's filter, E2E, decode,
  range and plausibility checks into the receive states),
* read: ``InputReader.read`` (health, SI inputs, corner faults, mode requests);
  on a tree with the cycle kernel (``ControlStep.cycle``) the receive states'
  health and inputs are read inside it and ``read`` runs only on a Python-path
  cycle (a mode request): 0 here, the step's share is benchmarks/step_speed.py's,
* send: ``BusPort.send`` of Rocker_Torque_Cmd every cycle and Controller_Status
  when due (encode, E2E, can.Message, python-can send),
and inside them python-can's own ``bus.recv`` / ``bus.send`` (timed by a wrapper
around the bus methods; "ours" is the section minus python-can's share). The
wrappers' own cost outside what they time is in "ours": "wrappers" bounds it
per cycle (a wrapper's whole cost on a no-op times the calls per cycle); "cycle"
is the whole cycle, drain included.

``--base REV``: the same measurement on the code of git revision REV (its
palsctl exported to a temporary directory, with this tree's built kernels
whose source it shares), in interleaved
repeats with this tree's, each in its own process -- before/after side by side.
Prints medians; asserts nothing about speed.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def measure(cycles: int) -> dict:
    """One run in this process; medians [us] per cycle of each section."""
    import can
    import numpy as np

    sys.path.insert(0, str(ROOT / "tests"))
    from helpers import ScriptedPlant, flush_peer, make_node, measurements
    from palsctl.config import parse
    from palsctl.control.feedforward import default_calibration_path, load_calibration
    from palsctl.telemetry.sink import QueueSink

    cfg = parse({"bus": {"channel": "rx-speed"}, "control": {"mode": "FF_PID", "accel_source": "kalman"}})
    a, b = can.Bus(interface="virtual", channel="rx-speed"), can.Bus(interface="virtual", channel="rx-speed")
    sink = QueueSink(256)
    node = make_node(cfg, a, sink, load_calibration(default_calibration_path(), "pals-suv"))
    plant = ScriptedPlant(b)
    m = measurements(roll=0.02, steering_wheel_angle=math.radians(25.0), vehicle_speed=25.0,
                     accel_y=4.0, yaw_rate=4.0 / 25.0)
    clock = time.perf_counter_ns
    acc = {"can_recv": 0, "can_send": 0, "read": 0, "send": 0}
    calls = {"recv": 0, "send": 0}

    bus_recv, bus_send = a.recv, a.send

    def recv(timeout=None):
        calls["recv"] += 1
        t0 = clock()
        try:
            return bus_recv(timeout)
        finally:
            acc["can_recv"] += clock() - t0

    def send(msg, timeout=None):
        calls["send"] += 1
        t0 = clock()
        try:
            return bus_send(msg, timeout)
        finally:
            acc["can_send"] += clock() - t0

    a.recv, a.send = recv, send
    port_send, reader_read = node.port.send, node.reader.read

    def timed_send(*args, **kw):
        t0 = clock()
        try:
            return port_send(*args, **kw)
        finally:
            acc["send"] += clock() - t0

    def timed_read(*args, **kw):
        t0 = clock()
        try:
            return reader_read(*args, **kw)
        finally:
            acc["read"] += clock() - t0

    node.port.send, node.reader.read = timed_send, timed_read
    rows = []
    period = cfg.loop.period
    for k in range(cycles):
        plant.send(m)
        t = k * period
        for key in acc:
            acc[key] = 0
        t0 = clock()
        node.drain(t)
        drain = clock() - t0
        can_recv = acc["can_recv"]
        t0 = clock()
        node.cycle(t, period)
        rows.append((drain, can_recv, acc["read"], acc["send"], acc["can_send"], clock() - t0))
        flush_peer(k, sink, b)
    assert node.decision.mode == "FF_PID", node.decision
    a.shutdown()
    b.shutdown()
    us = np.array(rows[len(rows) // 10:], dtype=float) / 1000.0      # the first tenth: warm-up
    per_call = wrapper_cost()
    calls_per_cycle = (calls["recv"] + calls["send"]) / cycles
    drain, can_recv, read, send_, can_send, cycle = us.T
    med = lambda x: float(np.median(x))  # noqa: E731
    return {"drain": med(drain), "can_recv": med(can_recv), "drain_ours": med(drain - can_recv),
            "read": med(read), "send": med(send_), "can_send": med(can_send), "send_ours": med(send_ - can_send),
            "ours": med(drain - can_recv + read + send_ - can_send), "cycle": med(drain + cycle),
            "wrappers": per_call * calls_per_cycle}


def wrapper_cost(n: int = 20000) -> float:
    """[us] per call of a bus-method timer wrapper, all of it (an upper bound of
    the part that counts in "ours"): the wrapper around a no-op minus the bare
    no-op, the best of five."""
    clock = time.perf_counter_ns
    acc = [0]

    def f(timeout=None):
        return None

    def w(timeout=None):
        t0 = clock()
        try:
            return f(timeout)
        finally:
            acc[0] += clock() - t0
    best = float("inf")
    for _ in range(5):
        t0 = clock()
        for _ in range(n):
            w(0.0)
        wrapped = clock() - t0
        t0 = clock()
        for _ in range(n):
            f(0.0)
        best = min(best, (wrapped - (clock() - t0)) / n / 1000.0)
    return best


def export(rev: str, into: Path) -> Path:
    """Revision ``rev``'s palsctl in ``into``, with this tree's built kernels
    where their source is the same (else that kernel runs interpreted there)."""
    tar = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "palsctl", "dbc"], check=True,
                         capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=tar, check=True)
    for so in (ROOT / "palsctl").rglob("*_kernel.*.so"):
        rel = so.relative_to(ROOT)
        py = rel.parent / (rel.name.split(".")[0] + ".py")
        if (into / py).exists() and (into / py).read_bytes() == (ROOT / py).read_bytes():
            shutil.copy(so, into / rel)
        else:
            print(f"base {rev}: {py} not there or not the same source: interpreted there")
    return into


def run_in(path: Path, cycles: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(path))
    out = subprocess.run([sys.executable, __file__, "--child", str(cycles)], env=env, capture_output=True,
                         text=True)
    if out.returncode:
        raise SystemExit(f"{path}: {out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cycles", type=int, default=6000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--base", help="git revision to compare with (before)")
    ap.add_argument("--child", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(measure(args.child)))
        return
    keys = ("drain", "can_recv", "drain_ours", "read", "send", "can_send", "send_ours", "ours", "cycle", "wrappers")
    print(f"load average at start {os.getloadavg()[0]:.2f}; medians [us] per cycle over {args.cycles} cycles")
    print(f"{'run':<12}" + "".join(f"{k:>11}" for k in keys))
    with tempfile.TemporaryDirectory() as tmp:
        trees = [("this tree", ROOT)]
        if args.base:
            trees.insert(0, (f"base {args.base[:7]}", export(args.base, Path(tmp))))
        results = {name: [] for name, _ in trees}
        for _ in range(args.repeats):
            for name, path in trees:
                r = run_in(path, args.cycles)
                results[name].append(r)
                print(f"{name:<12}" + "".join(f"{r[k]:>11.1f}" for k in keys), flush=True)
        for name, rs in results.items():
            print(f"{name + ' med':<12}" + "".join(f"{sorted(x[k] for x in rs)[len(rs) // 2]:>11.1f}"
                                                   for k in keys))
    print(f"load average at end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
