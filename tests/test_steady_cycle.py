"""The steady cycle allocates nothing that stays (issue 19 item 5): after a
warm-up, 3000 cycles of the daemon's step (``ControlStep.cycle``: the cycle
kernel and the Python around it; FF_PID, the Kalman source, every
input message each cycle, measured torques moving) leave the interpreter's
count of allocated blocks where it was; and the daemon's loop freezes the
garbage collector after start-up, so what start-up allocated is never scanned
and no collection runs inside the loop.

``sys.getallocatedblocks`` is the figure tracemalloc's snapshots diff, without
tracing every allocation (tracemalloc costs ~47 ms a cycle here: 3000 cycles
would take minutes). Measured on the shape refactor: 25 blocks over the first
3000 cycles after the ramp (one-time: caches and dicts reaching their size),
then 1-2 blocks per 3000 cycles.
"""

import gc
import math
import sys

from palsctl.config import parse
from palsctl.contract import contract
from palsctl.control.inputs import FIELDS, ControllerInputs
from palsctl.runtime.daemon import Daemon
from palsctl.runtime.step import ControlStep, InputReader, load_calibration_for

C = contract()
GROWTH = 20          # [blocks] over 3000 cycles: a per-cycle leak of one object is 3000


def _driver(mode="FF_PID"):
    cfg = parse({"control": {"mode": mode}})
    step, reader = ControlStep(cfg, load_calibration_for(cfg), C), InputReader(cfg, C)
    send = [s for s in C.codec.messages if "PLANT" in s.senders and "PALSCTL" in s.receivers]
    health = dict.fromkeys(C.codec.spec("Actuator_Health").signals, 0)

    def cycle(k):
        t = k * cfg.loop.period
        s = math.sin(2 * math.pi * 0.5 * t)
        v = dict.fromkeys(FIELDS, 0.0)
        v.update(accel_z=9.81, vehicle_speed=25.0, roll=0.02 * s, roll_rate=0.06 * math.cos(math.pi * t),
                 accel_y=3.0 * s, yaw_rate=0.12 * s, steering_wheel_angle=0.3 * s,
                 meas_torque_fl=20 * s + 0.3 * math.sin(7 * k), meas_torque_fr=-20 * s + 0.3 * math.cos(5 * k),
                 meas_torque_rl=10 * s + 0.3 * math.sin(3 * k), meas_torque_rr=-10 * s + 0.3 * math.cos(11 * k))
        values = C.to_bus(ControllerInputs(**v))
        values["Actuator_Health"] = health
        for spec in send:
            reader.rx.on_values(spec.name, C.codec.quantise_spec(spec, values[spec.name]), t)
        return step.cycle(reader, t, cfg.loop.period)      # the daemon's and the batch's entry: the cycle kernel
    return cycle


def test_the_steady_cycle_keeps_no_new_blocks():
    cycle = _driver()
    for k in range(600):                  # INIT, the ramp, the estimator settling
        out = cycle(k)
    assert out.decision.state.name == "ACTIVE" and out.decision.mode == "FF_PID"
    for k in range(600, 3600):            # one-time growth (caches, dicts reaching their size): 25 blocks
        cycle(k)
    gc.collect()
    before = sys.getallocatedblocks()
    for k in range(3600, 6600):
        out = cycle(k)
    gc.collect()
    growth = sys.getallocatedblocks() - before
    assert out.decision.state.name == "ACTIVE"
    assert growth < GROWTH, f"{growth} blocks more after 3000 cycles"


def test_the_daemon_loop_freezes_the_collector_after_start_up():
    cfg = parse({"telemetry": {"enabled": False}, "bus": {"channel": "gc-freeze"}, "loop": {"freeze_gc": True}})
    seen = []

    def hook(d, now):
        seen.append((gc.isenabled(), gc.get_freeze_count()))
        if len(seen) >= 3:
            d.request_stop()
    try:
        Daemon(cfg, controller_hook=hook).run(max_cycles=50)
    finally:
        gc.unfreeze()
        gc.enable()
    assert seen and all(not enabled and frozen > 0 for enabled, frozen in seen), seen
