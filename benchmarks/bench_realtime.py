"""Realtime bench figures (issue 6). Prints figures; asserts nothing.

  .venv/bin/python benchmarks/bench_realtime.py [--seconds 60]

Inside a private network namespace (udp_multicast): the plant node on the wall
clock at 500 Hz and `palsctl run` (``--daemon-clock frame``: one cycle per
sensor set, as the bench runs it; ``timer``: its own 500 Hz deadlines, so the
latency includes the phase between the two free-running clocks, 0-2 ms), with
`cyclictest` on the same period at the same time, and ``--burners N``
CPU-burning processes beside them (the loaded ECU, or this shared VM). The
daemon runs the shipped safety settings in FF_PID with the Kalman source.
Reports the plant's late ticks, the daemon's overruns, the command latency --
from the plant sending a sensor set to receiving the first torque command after
it -- p50/p99/max, and the supervisor as the plant sees it on
``Controller_Status``: SAFE transitions per minute and the shares of the time
(after the first ACTIVE) ACTIVE, a rung commanding torque, the requested rung
(FF_PID, ACTIVE or DEGRADED) commanding it; why it left its rung (its journal), and for
each SAFE entry the plant's own longest silence in the 100 ms before it
against the stale timeout (a sender that did not run, not a controller that
was late), with the hypervisor's steal time over the run (/proc/stat).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

PROBE = r'''
import json, os, re, signal, subprocess, sys, time, numpy as np
import cyclictest
from pathlib import Path
from palsctl.bus.transport import BusConfig, make_bus
from palsctl.config import default_period
from plant_sim.scenarios.manoeuvres import SlowRampSteer
from plant_sim.bench.node import PlantNode
from plant_sim.vehicle.params import load_vehicle
seconds = float(sys.argv[1]); tmp = Path(sys.argv[2]); clock = sys.argv[3]; fifo = sys.argv[5] == "fifo"
cfg = tmp / "c.toml"
cfg.write_text('[bus]\ninterface = "udp_multicast"\nchannel = "239.74.163.2"\n[telemetry]\nenabled = false\n'
               f'[control]\nmode = "FF_PID"\naccel_source = "kalman"\n[loop]\nclock = "{clock}"\n'
               + ('realtime = "required"\npriority = 50\nlock_memory = true\n' if fifo else ''))
if fifo:                                           # the plant as the ECU's peers would run: above the burners
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(49))
# the burners and the daemon start as normal tasks (a child inherits the probe's SCHED_FIFO: burners at
# 49 would starve everything); the daemon raises itself to its configured priority
burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"], preexec_fn=cyclictest.normal_child)
           for _ in range(int(sys.argv[4]))]
palsctl = str(Path(sys.executable).with_name("palsctl"))
d = subprocess.Popen([palsctl, "run", "--config", str(cfg)], stderr=subprocess.PIPE, text=True,
                     preexec_fn=cyclictest.normal_child)
cyc = cyclictest.start(seconds, round(1e6 * default_period()), priority=50 if fifo else None)   # the daemon's
done = False
sent, lat, late, states = [None], [], [0], []      # states: (monotonic time, state, mode) per Controller_Status
set_times = []                                     # monotonic time of each sensor set the plant sent
def cpu_times():                                   # /proc/stat's cpu line: (steal, all) [jiffies]
    f = [int(x) for x in open("/proc/stat").readline().split()[1:]]
    return f[7], sum(f[:8])
cpu0 = cpu_times()
import gc
gc_ms = []                                         # the plant process's own garbage collections [ms]
def gc_watch(phase, info, _t=[0.0]):
    if phase == "start":
        _t[0] = time.perf_counter()
    else:
        gc_ms.append((time.perf_counter() - _t[0]) * 1e3)
gc.callbacks.append(gc_watch)
try:                                               # whatever fails, no burner or daemon outlives the probe
    time.sleep(2.0)
    bus = make_bus(BusConfig("udp_multicast", "239.74.163.2"))
    node = PlantNode(load_vehicle("pals"), SlowRampSteer(angle=0.6, ramp_time=seconds, t_start=0.5), bus,
                     clock="realtime")
    orig_send, orig_poll = node.port.send, node._poll
    def send(name, values, t=None):
        orig_send(name, values, t)
        if name == "Ride_Height":
            sent[0] = time.monotonic()
            set_times.append(sent[0])
    def poll(t, timeout):
        if timeout <= 0:
            late[0] += 1
        return orig_poll(t, timeout)
    node.port.send = send
    orig_on_frame = node.rx.on_frame
    status_id = node.codec.spec("Controller_Status").frame_id
    cmd_id = node.codec.spec("Rocker_Torque_Cmd").frame_id
    def on_frame(fid, data, t):
        res = orig_on_frame(fid, data, t)
        if fid == cmd_id and sent[0] is not None:
            lat.append(time.monotonic() - sent[0]); sent[0] = None
        if fid == status_id and node.rx.values("Controller_Status") is not None:
            v = node.rx.values("Controller_Status")
            states.append((time.monotonic(), int(v["State"]), int(v["Mode"])))
        return res
    node.rx.on_frame = on_frame
    node._poll = poll
    node.run()
    bus.shutdown()
    done = True
finally:
    for b in burners:
        b.kill()
    if d.poll() is None:
        d.send_signal(signal.SIGTERM)
    if cyc is not None and not done:
        cyc.kill()
_, err = d.communicate(timeout=20)
cpu1 = cpu_times()
ACTIVE, DEGRADED, SAFE = 1, 2, 3
FF_PID = node.contract.mode_values["FF_PID"]      # the requested mode (the config above)
first = next((i for i, (_, s, _) in enumerate(states) if s == ACTIVE), None)
run = states[first:] if first is not None else []
span = run[-1][0] - run[0][0] if len(run) > 1 else 0.0
active = sum(b[0] - a[0] for a, b in zip(run, run[1:]) if a[1] == ACTIVE)
running = sum(b[0] - a[0] for a, b in zip(run, run[1:]) if a[1] in (ACTIVE, DEGRADED))   # a rung commands torque
requested = sum(b[0] - a[0] for a, b in zip(run, run[1:]) if a[1] in (ACTIVE, DEGRADED) and a[2] == FF_PID)
safe_entries = sum(1 for a, b in zip(run, run[1:]) if b[1] == SAFE and a[1] != SAFE)
over = re.search(r"(\d+) overruns", err)
out = {"latency_us": [float(x) for x in np.percentile(np.array(lat) * 1e6, [50, 99, 100])],
       "commands": len(lat), "plant_late_ticks": late[0], "daemon_overruns": int(over.group(1)) if over else None,
       "status_frames": len(states), "span_s": span, "active_share": active / span if span else None,
       "running_share": running / span if span else None, "requested_share": requested / span if span else None,
       "safe_per_min": safe_entries / span * 60.0 if span else None}
# why the daemon left its rung: its journal's state changes into SAFE / DEGRADED, reasons counted
why = {}
for line in err.splitlines():
    m = re.search(r"state \w+ -> (SAFE|DEGRADED): (.*)$", line)
    if m:
        reason = re.sub(r"[-+]?\d+(\.\d+)?", "#", m.group(2))[:120]
        why[f"{m.group(1)}: {reason}"] = why.get(f"{m.group(1)}: {reason}", 0) + 1
out["left_rung"] = sorted(why.items(), key=lambda kv: -kv[1])[:8]
# each SAFE entry against the plant's own silence just before it (the 100 ms before the Controller_Status
# frame that first said SAFE, and up to it): a sensor set missing for longer than the stale timeout is the sender
# (and whatever stalled it) going quiet, not the controller; and the hypervisor's steal time over the run
sets = np.array(set_times)
gaps = []
for a, b in zip(run, run[1:]):
    if b[1] == SAFE and a[1] != SAFE:
        w = sets[(sets > b[0] - 0.1) & (sets <= b[0])]
        before = sets[sets <= b[0] - 0.1]
        w = np.concatenate([before[-1:], w, [b[0]]])      # (to the report itself: a silence still going on)
        gaps.append(float(np.diff(w).max() * 1e3) if len(w) > 1 else None)
out["safe_plant_gap_ms"] = gaps
out["stale_timeout_ms"] = float(sys.argv[6])
out["steal_share"] = (cpu1[0] - cpu0[0]) / max(cpu1[1] - cpu0[1], 1)
out["plant_gc_ms"] = [len(gc_ms), max(gc_ms, default=0.0), sum(g > 5.0 for g in gc_ms)]
if cyc is not None:
    text = cyc.communicate(timeout=seconds + 60)[0]
    vals = cyclictest.latencies_us(text)
    mx = cyclictest.max_us(text)
    out["cyclictest_us"] = ([float(x) for x in np.percentile(vals, [50, 99])] + [float(mx) if mx.isdigit() else None]
                            if len(vals) else None)
print(json.dumps(out))
'''


def main() -> None:
    from palsctl.bus.netns import netns_available, run_in_netns
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--daemon-clock", choices=("frame", "timer"), default="frame")
    ap.add_argument("--burners", type=int, default=0, help="CPU-burning processes beside the bench")
    ap.add_argument("--fifo", action="store_true",
                    help='SCHED_FIFO: the daemon with loop.realtime = "required" (priority 50), the plant at 49 '
                         "(needs root/CAP_SYS_NICE); the burners stay SCHED_OTHER")
    args = ap.parse_args()
    if not netns_available():
        print("needs a private network namespace (root)")
        return
    with tempfile.TemporaryDirectory() as tmp:
        probe = Path(tmp) / "probe.py"
        probe.write_text(f"import sys\nsys.path.insert(0, {str(Path(__file__).resolve().parent)!r})\n" + PROBE)
        from palsctl.config import Config, default_period
        stale_ms = Config().safety.stale_periods * default_period() * 1e3      # the 2 ms sensor messages'
        argv = [sys.executable, str(probe), str(args.seconds), tmp, args.daemon_clock, str(args.burners),
                "fifo" if args.fifo else "other", str(stale_ms)]
        r = run_in_netns([argv], timeout=args.seconds * 3 + 120, workdir=tmp)
    if r.returncodes != [0]:
        print("failed:", r.returncodes, r.stderr[0][-2000:], r.stdout[0][-2000:])
        return
    v = json.loads(r.stdout[0].strip().splitlines()[-1])
    p50, p99, mx = v["latency_us"]
    from palsctl.config import default_period
    print(f"realtime {1 / default_period():.0f} Hz, daemon clock {args.daemon_clock}, {'SCHED_FIFO' if args.fifo else 'SCHED_OTHER'}, "
          f"{args.burners} CPU burners, "
          f"{args.seconds:.0f} s over udp_multicast: "
          f"command latency p50 {p50:.0f} us, "
          f"p99 {p99:.0f} us, max {mx:.0f} us ({v['commands']} commands)")
    print(f"plant late ticks {v['plant_late_ticks']}, daemon overruns {v['daemon_overruns']}")
    if v["active_share"] is None:
        print(f"supervisor: never ACTIVE ({v['status_frames']} Controller_Status frames)")
    else:
        print(f"supervisor over {v['span_s']:.0f} s after the first ACTIVE: {v['safe_per_min']:.1f} SAFE transitions "
              f"per minute, ACTIVE {100 * v['active_share']:.1f} % of the time, a rung commanding torque "
              f"(ACTIVE or DEGRADED) {100 * v['running_share']:.1f} %, the requested one (FF_PID) "
              f"{100 * v['requested_share']:.1f} %")
    if v.get("cyclictest_us"):
        print(f"cyclictest at the same time, same period: p50 {v['cyclictest_us'][0]:.0f} us, "
              f"p99 {v['cyclictest_us'][1]:.0f} us, max {v['cyclictest_us'][2]} us")
    for reason, n in v.get("left_rung", []):
        print(f"  {n:4d} x {reason}")
    gaps = [g for g in v["safe_plant_gap_ms"] if g is not None]
    if gaps:
        quiet = sum(g > v["stale_timeout_ms"] for g in gaps)
        print(f"SAFE entries after the plant itself sent no sensor set for longer than the stale timeout "
              f"({v['stale_timeout_ms']:.0f} ms): {quiet} of {len(gaps)}; the plant's longest silence in the "
              f"100 ms before each: {', '.join(f'{g:.1f}' for g in gaps)} ms")
    print(f"hypervisor steal time over the run (/proc/stat): {100 * v['steal_share']:.1f} % of all CPU time")
    n, longest, slow = v["plant_gc_ms"]
    print(f"the plant process's garbage collections: {n}, longest {longest:.1f} ms, {slow} over 5 ms")


if __name__ == "__main__":
    main()
