"""Daemon figures (issues 5, 19). Prints medians and ratios; asserts nothing about speed.

  .venv/bin/python benchmarks/daemon_speed.py [--seconds 30] [--baseline GIT_REF]

1. per-cycle compute (drain + decode all inputs, estimate, control, supervise,
   gate, encode, send, enqueue telemetry), FF_PID, in lockstep against a
   scripted peer on python-can's virtual bus, with the driver-input model and
   with the Kalman filter as acceleration source. Legs, each in a fresh
   interpreter, interleaved: this build's kernels compiled (the Cython
   extensions, as the wheel builds them), the same sources interpreted
   (tests/source_first.py), and with ``--baseline`` another commit's daemon
   (e.g. the one before the kernels). python-can's own recv and send (on the
   ECU: the SocketCAN system calls) are given apart from our share.
   `cyclictest` runs beside it the whole time (its wake latency says how loaded
   the machine was while the figure was taken);
2. wake latency of the real timer loop (500 Hz) beside `cyclictest` (rt-tests)
   run at the same time with the same policy (SCHED_OTHER unless --fifo), same
   period: p50 / p99 / max of both and the p99 ratio;
3. resident memory at start and after the run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

# the tests' helpers of the tree under test (a --baseline leg: that commit's), and this tree's
# source_first (which the baseline may not have)
sys.path.insert(0, str(Path(os.environ.get("DAEMON_SPEED_TREE", Path(__file__).resolve().parent.parent)) / "tests"))
sys.path.append(str(Path(__file__).resolve().parent.parent / "tests"))
if "--interpreted" in sys.argv:         # before palsctl is imported (tests/source_first.py)
    from source_first import prefer_sources
    prefer_sources()

import can  # noqa: E402

import cyclictest  # noqa: E402

from helpers import ScriptedPlant, make_node, measurements  # noqa: E402
from source_first import kernel_kinds  # noqa: E402
from palsctl.config import default_period, parse  # noqa: E402
from palsctl.control.feedforward import default_calibration_path, load_calibration  # noqa: E402
from palsctl.runtime.daemon import Daemon  # noqa: E402
from palsctl.telemetry.sink import QueueSink  # noqa: E402


def rss_mb() -> float:
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def compute_leg(accel_source: str, n: int) -> dict:
    """``n`` cycles of drain + cycle in this process; per cycle [ns]: the whole
    cycle and python-can's share (the virtual bus's own recv and send, which on
    an ECU are the SocketCAN system calls). Measured by wrapping the bus's two
    methods (a wrapper costs ~0.1 us a call, counted in python-can's share)."""
    cfg = parse({"bus": {"channel": "bench-c"}, "control": {"mode": "FF_PID", "accel_source": accel_source}})
    a, b = can.Bus(interface="virtual", channel="bench-c"), can.Bus(interface="virtual", channel="bench-c")
    io = [0]

    def timed(method):
        def call(*args, **kw):
            t0 = time.perf_counter_ns()
            try:
                return method(*args, **kw)
            finally:
                io[0] += time.perf_counter_ns() - t0
        return call

    a.recv, a.send = timed(a.recv), timed(a.send)
    sink = QueueSink(256)
    node = make_node(cfg, a, sink, load_calibration(default_calibration_path(), "pals-suv"))
    plant = ScriptedPlant(b)
    # a steady left turn whose IMU, gyro and steering agree, so every mode runs in full (FF_PID, ACTIVE)
    m = measurements(roll=0.02, steering_wheel_angle=math.radians(25.0), vehicle_speed=25.0,
                     accel_y=4.0, yaw_rate=4.0 / 25.0)
    total, can_io = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    period = cfg.loop.period
    for k in range(n):
        plant.send(m)
        t = k * period
        io[0] = 0
        t0 = time.perf_counter_ns()
        node.drain(t)
        node.cycle(t, period)
        total[k] = time.perf_counter_ns() - t0
        can_io[k] = io[0]
        if k % 64 == 0:
            sink.take(0.0)
            while b.recv(timeout=0.0) is not None:
                pass
    assert node.decision.mode == "FF_PID", node.decision     # the figure is for the full feedforward path
    a.shutdown()
    b.shutdown()
    warm = min(1000, n // 5)
    return {"total_us": (total[warm:] / 1000).tolist(), "io_us": (can_io[warm:] / 1000).tolist()}


def run_leg(tree: Path, interpreted: bool, accel_source: str, n: int) -> dict:
    """A compute leg in a fresh interpreter on the sources of ``tree``."""
    argv = [sys.executable, __file__, "--leg", accel_source, "--cycles", str(n)]
    if interpreted:
        argv.append("--interpreted")
    env = dict(os.environ, PYTHONPATH=str(tree), DAEMON_SPEED_TREE=str(tree))
    out = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=1800, cwd=tree)
    if out.returncode != 0:
        raise SystemExit(f"leg failed ({tree}, interpreted={interpreted}): {out.stderr[-1500:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def baseline_tree(ref: str) -> Path:
    """A worktree of git ref ``ref`` (e.g. the commit before the kernels) with its
    Cython extensions built in place (if it has any), under /tmp; reused when it exists."""
    repo = Path(__file__).resolve().parent.parent
    sha = subprocess.run(["git", "rev-parse", "--short", ref], cwd=repo, capture_output=True, text=True,
                         check=True).stdout.strip()
    tree = Path(tempfile.gettempdir()) / f"palsctl-baseline-{sha}"
    if not tree.exists():
        subprocess.run(["git", "worktree", "add", "--detach", str(tree), sha], cwd=repo, check=True,
                       capture_output=True)
        if (tree / "setup.py").exists():       # (a commit before the kernels has nothing to build)
            subprocess.run([sys.executable, "setup.py", "-q", "build_ext", "--inplace"], cwd=tree, check=True,
                           capture_output=True)
    return tree


def compute(accel_source: str, baseline: list | None, rounds: int, n: int) -> None:
    """The per-cycle figures of this build compiled, this build interpreted and
    (``baseline``) other commits' builds, each leg in its own interpreter,
    interleaved over ``rounds`` rounds so that the machine's load falls on all
    alike; medians over all cycles of a kind."""
    here = Path(__file__).resolve().parent.parent
    legs = [("compiled", here, False, n), ("interpreted", here, True, max(n // 10, 300))]
    for ref in baseline or ():
        legs.append((f"baseline {ref}", baseline_tree(ref), False, n))
    got = {name: {"total_us": [], "io_us": [], "kernels": {}} for name, *_ in legs}
    for _ in range(rounds):
        for name, tree, interpreted, cycles in legs:
            r = run_leg(tree, interpreted, accel_source, cycles)
            for k in ("total_us", "io_us"):
                got[name][k] += r[k]
            got[name]["kernels"] = r.get("kernels", {})
    med = {}
    for name, r in got.items():
        total, io_us = np.array(r["total_us"]), np.array(r["io_us"])
        ours = total - io_us
        med[name] = np.median(total), np.median(ours)
        print(f"  {name:24s} per cycle median {np.median(total):6.1f} us, p99 {np.percentile(total, 99):6.1f} us "
              f"| python-can recv+send {np.median(io_us):5.1f} us | ours {np.median(ours):6.1f} us, "
              f"p99 {np.percentile(ours, 99):6.1f} us ({len(total)} cycles)")
        kinds = r["kernels"]
        print(f"  {'':24s} kernels: " + (", ".join(f"{k} {v}" for k, v in kinds.items()) or "none"))
    c = med["compiled"]
    for name, (tot, ours) in med.items():
        if name != "compiled":
            print(f"  {name} / compiled: whole cycle {tot / c[0]:.1f}x, ours {ours / c[1]:.1f}x")


def latency(seconds: float, fifo: bool) -> None:
    cfg = parse({"bus": {"channel": "bench-l"}, "telemetry": {"enabled": False},
                 "loop": {"realtime": fifo, "priority": 80}})
    n = int(seconds * cfg.loop.rate_hz)
    # preallocated and written through (np.zeros pages are only made resident when first
    # written, which would show up as growth): the probe itself must not grow the RSS
    lat = np.full(n + 10, -1, dtype=np.int64)

    def hook(dm, now):
        k = dm.node.cycles - 1
        if k < len(lat):
            lat[k] = dm.node.wake_latency_ns

    d = Daemon(cfg, controller_hook=hook)
    cyc = cyclictest.start(seconds, round(1e6 * cfg.loop.period), priority=80 if fifo else None)
    start_rss = rss_mb()
    d.run(max_cycles=n)
    end_rss = rss_mb()
    us = lat[round(cfg.loop.rate_hz):d.node.cycles] / 1000      # the first second is start-up
    print(f"palsctl loop wake latency ({'SCHED_FIFO 80' if fifo else 'SCHED_OTHER'}), {len(us)} cycles: "
          f"p50 {np.median(us):.0f} us, p99 {np.percentile(us, 99):.0f} us, max {us.max():.0f} us; "
          f"overruns {d.node.overruns}")
    if cyc is not None:
        out, _ = cyc.communicate(timeout=seconds + 60)
        vals = cyclictest.latencies_us(out)
        if len(vals):
            p50, p99 = np.median(vals), np.percentile(vals, 99)
            print(f"cyclictest same period, same time:                    p50 {p50:.0f} us, p99 {p99:.0f} us, "
                  f"max {cyclictest.max_us(out)} us")
            print(f"p99 ratio palsctl / cyclictest: {np.percentile(us, 99) / max(p99, 1):.1f}")
    else:
        print("cyclictest not installed (apt-get install rt-tests): no side-by-side figure")
    print(f"RSS: {start_rss:.0f} MB at start of the loop, {end_rss:.0f} MB after {seconds:.0f} s "
          f"(growth {end_rss - start_rss:+.1f} MB)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=30.0, help="the wake-latency probe's length [s]")
    ap.add_argument("--fifo", action="store_true", help="SCHED_FIFO for both (needs root/CAP_SYS_NICE)")
    ap.add_argument("--baseline", metavar="GIT_REF", action="append",
                    help="also time this commit's daemon, side by side (a worktree under /tmp, its kernels "
                         "built); repeatable")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds of the compute legs")
    ap.add_argument("--cycles", type=int, default=10000, help="cycles per compute leg (the interpreted: a tenth)")
    ap.add_argument("--leg", choices=("driver", "kalman"), help=argparse.SUPPRESS)     # one leg, JSON out
    ap.add_argument("--interpreted", action="store_true", help=argparse.SUPPRESS)      # handled at import
    args = ap.parse_args()
    if args.leg:
        r = compute_leg(args.leg, args.cycles)
        print(json.dumps(dict(r, kernels=kernel_kinds())))
        return
    # stopped when the compute runs end
    cyc = cyclictest.start(3600.0, round(1e6 * default_period()), priority=80 if args.fifo else None)
    print(f"load average {os.getloadavg()[0]:.1f} at start; each leg a fresh interpreter, {args.rounds} rounds "
          f"interleaved; FF_PID, ACTIVE, drain + cycle (decode, estimate, supervise, control, gate, encode, "
          f"send, telemetry offered)")
    for source in ("driver", "kalman"):
        print(f"accel_source {source}:")
        compute(source, args.baseline, args.rounds, args.cycles)
    if cyc is not None:
        out = cyclictest.stop(cyc)
        vals = cyclictest.latencies_us(out)
        if len(vals):
            print(f"cyclictest during the compute runs ({len(vals)} wake-ups): p50 {np.median(vals):.0f} us, "
                  f"p99 {np.percentile(vals, 99):.0f} us, max {cyclictest.max_us(out)} us")
    print(f"load average {os.getloadavg()[0]:.1f} at the end of the compute runs")
    latency(args.seconds, args.fifo)


if __name__ == "__main__":
    main()
