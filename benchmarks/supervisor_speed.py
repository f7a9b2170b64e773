"""The safety supervisor's cycle before and after its arithmetic became a kernel
(issue 19 item 2), side by side in one run. Prints medians; asserts nothing.

  .venv/bin/python benchmarks/supervisor_speed.py [--cycles 20000] [--repeats 5]

0. inside the daemon's cycle (daemon_speed.py's: FF_PID, the Kalman source, a
   steady left turn on the scripted peer's bus), ``Supervisor.step`` timed by
   a wrapper, the node running the old supervisor ("before") or the new, its
   step on the Python path (the cycle kernel runs the supervisor inside it,
   where no wrapper sees it: benchmarks/step_speed.py times the whole);
then two recorded input sequences, replayed through both supervisors:
1. the daemon's steady cycle (daemon_speed.py's: FF_PID, the Kalman source, a
   steady left turn on the scripted peer's bus, every message healthy): the
   arguments of every ``Supervisor.step`` call and the command noted after it;
2. tests/test_safety_kernel.py's random scenario (stale messages, stalls,
   corner faults, derating, latches, mode requests), where events are built;
3. the call's own cost, caches warm: one steady cycle (PID, ACTIVE, every
   message of a live receiver valid) handed in again and again, its Health
   snapshot the receiver's.
"before": the object code as it was (tests/safety_oracle.py); "after":
palsctl.safety on its kernel (the Cython extension when built, else the
interpreted source: the line says which). Each repeat times both, interleaved;
the figure is the median over repeats of each repeat's per-call median, for
``step`` alone and for ``step`` + ``CornerMonitor.note_command`` (what the
control step calls per cycle).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

import can  # noqa: E402

import safety_oracle  # noqa: E402
import test_safety_kernel  # noqa: E402
from helpers import ScriptedPlant, flush_peer, make_node, measurements, python_path  # noqa: E402
from palsctl import safety, safety_kernel  # noqa: E402
from palsctl.bus.receive import Receiver, RxLimits  # noqa: E402
from palsctl.config import Config, parse  # noqa: E402
from palsctl.contract import contract  # noqa: E402
from palsctl.control.feedforward import default_calibration_path, load_calibration  # noqa: E402
from palsctl.telemetry.sink import QueueSink  # noqa: E402


def lockstep(node, plant, m, a, b, sink, cycles: int, period: float) -> None:
    """``cycles`` lockstep cycles of the daemon's steady turn (daemon_speed.py's scenario): the plant's
    sensor set, drain, cycle; the sink and the plant's side emptied every 64 cycles; then the buses
    shut down."""
    for k in range(cycles):
        plant.send(m)
        node.drain(k * period)
        node.cycle(k * period, period)
        flush_peer(k, sink, b)
    assert node.decision.mode == "FF_PID", node.decision
    a.shutdown()
    b.shutdown()


def steady(cycles: int) -> list:
    """(step's kwargs, the command noted after it) of the daemon's cycle, recorded."""
    cfg = parse({"bus": {"channel": "sup-speed"}, "control": {"mode": "FF_PID", "accel_source": "kalman"}})
    a, b = can.Bus(interface="virtual", channel="sup-speed"), can.Bus(interface="virtual", channel="sup-speed")
    sink = QueueSink(256)
    node = make_node(cfg, a, sink, load_calibration(default_calibration_path(), "pals-suv"))
    plant = ScriptedPlant(b)
    m = measurements(roll=0.02, steering_wheel_angle=math.radians(25.0), vehicle_speed=25.0,
                     accel_y=4.0, yaw_rate=4.0 / 25.0)
    sup = node.supervisor
    calls = []
    names = ("t", "dt", "health", "inputs_valid", "actuator_faults", "overruns_last_s", "estimator_ok",
             "torque_valid", "can_state", "foreign_frames", "corner_faults", "measured", "measured_new")
    real_step, real_note = sup.step, sup.corners.note_command

    def step(*args, **kw):
        calls.append([dict(zip(names, args), **kw), None])
        return real_step(*args, **kw)

    def note(torque):
        calls[-1][1] = tuple(torque)
        real_note(torque)

    sup.step, sup.corners.note_command = step, note
    with python_path():
        lockstep(node, plant, m, a, b, sink, cycles, cfg.loop.period)
    return [("step", kw, cmd) for kw, cmd in calls]


def live(module, cycles: int, channel: str) -> float:
    """Median time [us] of ``Supervisor.step`` inside the daemon's cycle (daemon_speed.py's, as in
    ``steady``), the node's supervisor built from ``module`` (the old code swapped in for "before"):
    its caches as cold as the rest of the cycle leaves them."""
    cfg = parse({"bus": {"channel": channel}, "control": {"mode": "FF_PID", "accel_source": "kalman"}})
    a, b = can.Bus(interface="virtual", channel=channel), can.Bus(interface="virtual", channel=channel)
    sink = QueueSink(256)
    node = make_node(cfg, a, sink, load_calibration(default_calibration_path(), "pals-suv"))
    old = node.step.supervisor
    sup = module.Supervisor.from_config(cfg.safety, cfg.loop.period, True)
    sup.request_mode(old.requested, 0.0, "configuration")
    node.step.supervisor = sup
    plant = ScriptedPlant(b)
    m = measurements(roll=0.02, steering_wheel_angle=math.radians(25.0), vehicle_speed=25.0,
                     accel_y=4.0, yaw_rate=4.0 / 25.0)
    times = []
    real_step, clock = sup.step, time.perf_counter_ns

    def step(*args, **kw):
        t0 = clock()
        d = real_step(*args, **kw)
        times.append(clock() - t0)
        return d

    sup.step = step
    with python_path():
        lockstep(node, plant, m, a, b, sink, cycles, cfg.loop.period)
    return float(np.median(np.array(times[cycles // 10:]) / 1000))


def replay(module, seq, requested: str, cfg: dict) -> tuple[np.ndarray, np.ndarray]:
    """Per-cycle time [us] of ``step`` alone and of ``step`` + ``note_command``."""
    sup = module.Supervisor.from_config(replace(Config().safety, **cfg), Config().loop.period, True, requested)
    note = sup.corners.note_command
    clock = time.perf_counter_ns
    t_step, t_all = [], []
    for kind, a, b in seq:
        if kind == "request":
            sup.request_mode(a, b, "bench")
            continue
        t0 = clock()
        sup.step(**a)
        t1 = clock()
        note(b)
        t2 = clock()
        t_step.append(t1 - t0)
        t_all.append(t2 - t0)
    return np.array(t_step) / 1000, np.array(t_all) / 1000


def hot(module, cycles: int) -> float:
    """Median time [ns] per ``Supervisor.step`` of 5 repeats of ``cycles`` calls on one steady report."""
    c = contract()
    rx = Receiver.for_node(c.codec, "PALSCTL", RxLimits(), c.ranges, c.steps)
    period = Config().loop.period
    sup = module.Supervisor.from_config(replace(Config().safety, recovery_cycles=1), period, True, "PID")
    t, faults, measured = 0.0, (0, 0, 0, 0), (0.0,) * 4
    for k in range(100):                      # to ACTIVE, the scale at 1
        t += period
        for name, state in rx.states.items():
            rx.on_values(name, dict.fromkeys(state.spec.signals, 0.0), t)
        health = rx.health(t)
        d = sup.step(t, period, health, True, 0, 0, True, True, "error-active", 0, faults, measured, True)
    assert d.state.name == "ACTIVE" and d.scale == 1.0, d
    step, clock, times = sup.step, time.perf_counter_ns, []
    for _ in range(5):
        t0 = clock()
        for k in range(cycles):
            t += period
            step(t, period, health, True, 0, 0, True, True, "error-active", 0, faults, measured, k % 5 == 0)
        times.append((clock() - t0) / cycles)
    return float(np.median(times))


def compare(title: str, seq, requested: str, repeats: int, cfg: dict | None = None) -> None:
    cfg = cfg or {}
    res = {"before": ([], []), "after": ([], [])}
    for _ in range(repeats):
        for name, module in (("before", safety_oracle), ("after", safety)):
            st, al = replay(module, seq, requested, cfg)
            skip = len(st) // 20                              # the warm-up
            res[name][0].append(np.median(st[skip:]))
            res[name][1].append(np.median(al[skip:]))
    b, a = (np.median(res["before"][0]), np.median(res["before"][1])), (np.median(res["after"][0]),
                                                                         np.median(res["after"][1]))
    print(f"{title} ({len(seq)} cycles, {repeats} interleaved repeats): step {b[0]:.2f} -> {a[0]:.2f} us "
          f"({b[0] / a[0]:.1f}x); step + note_command {b[1]:.2f} -> {a[1]:.2f} us ({b[1] / a[1]:.1f}x)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cycles", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    built = not safety_kernel.__file__.endswith(".py")
    print(f"safety kernel: {Path(safety_kernel.__file__).name} "
          f"({'compiled by Cython' if built else 'interpreted: not built'}); "
          f"load average {os.getloadavg()[0]:.1f}")
    res = {"before": [], "after": []}
    for k in range(args.repeats):
        for name, module in (("before", safety_oracle), ("after", safety)):
            res[name].append(live(module, args.cycles // 2, f"sup-live-{name}-{k}"))
    b, a = np.median(res["before"]), np.median(res["after"])
    print(f"inside the daemon's cycle (FF_PID, Kalman; {args.cycles // 2} cycles, {args.repeats} interleaved "
          f"repeats, timed by a wrapper): step {b:.2f} -> {a:.2f} us ({b / a:.1f}x)")
    compare("daemon's steady cycle replayed (FF_PID, Kalman)", steady(args.cycles), "FF_PID", args.repeats)
    seq = list(test_safety_kernel.scenario(1, args.cycles))
    compare("random faults scenario (PID requested)", seq, "PID", args.repeats,
            dict(recovery_cycles=5, latch_trips=3, latch_window_s=1.0))
    res = {"before": [], "after": []}
    for _ in range(args.repeats):
        for name, module in (("before", safety_oracle), ("after", safety)):
            res[name].append(hot(module, args.cycles))
    b, a = np.median(res["before"]), np.median(res["after"])
    print(f"one steady report again and again (PID, ACTIVE; {args.cycles} calls x 5, {args.repeats} interleaved "
          f"repeats): step {b / 1000:.2f} -> {a / 1000:.2f} us ({b / a:.1f}x)")
    print(f"load average {os.getloadavg()[0]:.1f} after")


if __name__ == "__main__":
    main()
