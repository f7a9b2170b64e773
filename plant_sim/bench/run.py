"""``plant-sim bench`` (``make bench``): the real daemon closing the loop with the
plant node over a CAN bus, in lockstep.

Bus: ``vcan0`` when the kernel has it; else ``udp_multicast`` inside a private
network namespace when this process may create one (two processes: ``palsctl
run`` and ``plant-sim node``); else the in-process virtual bus with the daemon
in a thread. The daemon runs unchanged except for its configuration:
``clock = "frame"`` (one cycle per sensor set) so the pair is deterministic.
Beside the bench run, the batch simulator runs passive, PALS-PID and the same
scheme for comparison. Writes a run folder with the time series, a candump log
of the bus, a plot and a summary.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
import time
from pathlib import Path

import can
import numpy as np

from ..study import metrics
from ..scenarios.manoeuvres import get_manoeuvre
from ..vehicle.params import load_vehicle
from ..study.plot import plot_run
from ..sim import _FZ, _LIFT, LOG_CHANNELS, Result, simulate
from ..vehicle.events import lift_events
from ..study.summary import summarize
from palsctl.config import default_period
from palsctl.telemetry.zenoh_io import free_loopback_port

DEG = 180.0 / math.pi
UDP_GROUP = "239.74.163.2"
IDLE_EXIT_S = 3.0           # [s] wall: the daemon stops this long after the plant's last frame
RECORD_LINGER_S = 1.0       # [s] wall: the recorder goes on after the end marker (and the daemon's ramp-out)


def choose_transport() -> str:
    from palsctl.bus.netns import netns_available
    from palsctl.bus.transport import vcan_available
    if vcan_available("vcan0"):
        return "vcan"
    if netns_available():
        return "netns"
    return "virtual"


def daemon_config(interface: str, channel: str, mode: str, port: int) -> str:
    """The bench's daemon configuration: the bus, the frame clock and telemetry are
    the bench's; gains and torque limits are the shipped defaults, as in the batch
    runs beside it."""
    return (f'[bus]\ninterface = "{interface}"\nchannel = "{channel}"\n'
            f'[loop]\nclock = "frame"\ntrigger_timeout_s = 2.0\nfreeze_gc = false\n'
            f'[control]\nmode = "{mode}"\n'        # limits, gains, safety: the shipped defaults, as the batch runs
            f'[telemetry]\nlisten = ["tcp/127.0.0.1:{port}"]\nrate_hz = 100\nqueue_size = 4096\n')


class Live:
    """``bench --live``: the in-process bench paced to real time, watchable while
    it runs: a Foxglove bridge on ``ws://host:foxglove_port`` with every channel
    (daemon and plant) advertised from the start, zenoh on ``zenoh_port`` for
    ``palsctl monitor``/``echo``/``hz``, ``bus.log`` for ``palsctl candump
    --follow``. ``announce(line)`` tells the user where; Ctrl-C ends the run
    early (the plant still publishes its end marker, the recording stays whole)."""

    def __init__(self, foxglove_port: int = 8765, host: str = "127.0.0.1", announce=print):
        self.foxglove_port, self.host, self.announce = foxglove_port, host, announce


def _virtual(man, mode, vehicle, run_dir, progress, port, live: Live | None = None):
    from palsctl.config import load
    from palsctl.runtime.daemon import Daemon

    from palsctl.telemetry.recorder import Recorder
    from palsctl.telemetry.zenoh_io import connect, wait_alive

    from .node import PlantNode, zenoh_publisher
    cfg_path = run_dir / "palsctl.toml"
    cfg_path.write_text(daemon_config("virtual", "bench", mode, port))
    cfg = load(cfg_path)
    ctl_bus, plant_bus = can.Bus(interface="virtual", channel="bench"), can.Bus(interface="virtual", channel="bench")
    daemon = Daemon(cfg, bus=ctl_bus)
    recorder = Recorder(cfg.telemetry, cfg.vehicle_id, run_dir, connect=[f"tcp/127.0.0.1:{port}"])
    truth = connect([f"tcp/127.0.0.1:{port}"])          # the plant's ground truth on pals/<vid>/plant/**
    th = threading.Thread(target=daemon.run, name="palsctl", daemon=True)
    th.start()
    wait_alive(truth, f"pals/{cfg.vehicle_id}/alive/recorder", 30.0)     # the recorder's subscription is in place
    node = PlantNode(vehicle, man, plant_bus, pace=live is not None)
    node.publish = zenoh_publisher(truth, cfg.vehicle_id)
    bridge, old_sigint = None, None
    if live is not None:
        import signal

        from palsctl.errors import PalsError
        from palsctl.telemetry.foxglove_bridge import DAEMON_KEYS, PLANT_KEYS, FoxgloveBridge
        try:
            bridge = FoxgloveBridge(truth, cfg.vehicle_id, live.host, live.foxglove_port,
                                    advertise={cfg.vehicle_id: DAEMON_KEYS + PLANT_KEYS})
        except RuntimeError as exc:          # the SDK's error for a port in use
            daemon.request_stop()
            th.join(timeout=10)
            truth.close()
            recorder.close()
            raise PalsError(f"foxglove: cannot serve on {live.host}:{live.foxglove_port}: {exc}") from None
        live.announce(f"Foxglove: open ws://{live.host}:{bridge.port} (Open connection -> Foxglove WebSocket; "
                      "layout palsctl/data/foxglove-layout.json)")
        live.announce(f"zenoh: tcp/127.0.0.1:{port}  (palsctl monitor / echo KEY / hz KEY --connect "
                      f"tcp/127.0.0.1:{port})")
        live.announce(f"bus: palsctl candump --log {run_dir / 'bus.log'} --follow")
        live.announce(f"running {man.name} ({man.duration:.1f} s, paced to real time); Ctrl-C ends it early")
        old_sigint = signal.signal(signal.SIGINT, lambda *_: node.request_stop())
    try:
        with can.Logger(str(run_dir / "bus.log")) as logger:
            node.listeners.append(logger)
            result = node.run(progress)
    finally:
        if old_sigint is not None:
            signal.signal(signal.SIGINT, old_sigint)
    daemon.request_stop()
    th.join(timeout=10)
    if not recorder.ended.wait(10.0):       # the plant's end-of-run marker reached the recorder
        raise RuntimeError("the recorder did not receive the plant's end-of-run marker within 10 s")
    time.sleep(RECORD_LINGER_S)             # the daemon's ramp-out on its way
    if bridge is not None:
        bridge.close()
    truth.close()
    recorder.close()
    plant_bus.shutdown()
    ctl_bus.shutdown()
    loop = {"cycles": daemon.node.cycles, "overruns": daemon.node.overruns,
            "telemetry_offered": daemon.sink.offered, "telemetry_dropped": daemon.sink.dropped,
            "recorded_messages": recorder.received, "recording": [str(f) for f in recorder.files],
            "events": [e.message for e in daemon.node.events]}
    return result, loop


def _processes(man_name, man_opts, mode, run_dir, transport, port):
    from palsctl.bus.netns import run_in_netns
    interface, channel = ("socketcan", "vcan0") if transport == "vcan" else ("udp_multicast", UDP_GROUP)
    cfg_path = run_dir / "palsctl.toml"
    cfg_path.write_text(daemon_config(interface, channel, mode, port))
    man = get_manoeuvre(man_name, **man_opts)
    cycles = int(math.ceil(man.duration / default_period())) + 1     # one per sensor set the plant sends: a normal stop
    bindir = Path(sys.executable).parent
    daemon = [str(bindir / "palsctl"), "run", "--config", str(cfg_path), "--cycles", str(cycles),
              "--idle-exit", str(IDLE_EXIT_S)]
    node = [str(bindir / "plant-sim"), "node", "--manoeuvre", man_name, "--interface", interface,
            "--channel", channel, "--out", str(run_dir)]
    for k, v in man_opts.items():
        node += [f"--{k.replace('_', '-')}", str(v)]
    node += ["--zenoh-connect", f"tcp/127.0.0.1:{port}", "--wait-recorder", "--zenoh-timeout", "120"]
    record = [str(bindir / "palsctl"), "record", "--connect", f"tcp/127.0.0.1:{port}", "--wait", "60",
              "--out", str(run_dir), "--until-end", "--linger", str(IDLE_EXIT_S + RECORD_LINGER_S),
              "--seconds", str(man.duration * 20 + 100)]      # the bound if the plant never ends its run
    if transport == "netns":
        r = run_in_netns([daemon, node, record], timeout=man.duration * 20 + 120, workdir=run_dir)
        rcs, errs = r.returncodes, r.stderr
    else:
        pd = subprocess.Popen(daemon, stderr=subprocess.PIPE, text=True)
        time.sleep(1.0)
        pr = subprocess.Popen(record, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        pn = subprocess.run(node, capture_output=True, text=True)
        _, derr = pd.communicate(timeout=60)
        pr.communicate(timeout=IDLE_EXIT_S + RECORD_LINGER_S + 30)       # it stops on the end marker
        rcs, errs = [pd.returncode, pn.returncode], [derr, pn.stderr]
    if rcs[1] != 0:
        raise RuntimeError(f"plant node failed ({rcs}): {errs[1][-2000:]}")
    return json.loads((run_dir / "node.json").read_text()), errs[0]


def wheels(summary: dict) -> str:
    """What happened, in words (``plant_sim.vehicle.events.classify`` via the
    run's summary): wheels down / two-wheel lift / tip-up / rollover, and the
    spin-out beside it when the car spun."""
    return summary["outcome_text"]


def _ratio(a: float, b: float) -> float | None:
    """a / b, or None when the reference is zero (a manoeuvre without roll)."""
    return float(a / b) if b > 0 else None


def _result_from_npz(path: Path, vehicle, man, summary: dict) -> Result:
    """The plant node's run (its ``timeseries.npz`` and summary, written by another
    process) as a Result, for the same figure as an in-process run."""
    d = np.load(path)
    data = np.column_stack([d[c] for c in LOG_CHANNELS])
    events = lift_events(data[:, 0], data[:, _FZ:_FZ + 4], data[:, _LIFT:_LIFT + 4])
    return Result(vehicle, man, "palsctl over CAN", data, events, summary.get("outcome") == "rollover",
                  summary.get("rollover_time_s"), summary.get("wall_s", 0.0))


def run_bench(manoeuvre: str = "fishhook", mes_mph: float = 55.0, mode: str = "FF_PID",
              transport: str | None = None, out: str | Path = "runs", progress=None,
              options: dict | None = None, zenoh_port: int | None = None, live: Live | None = None) -> dict:
    """One bench run and its batch comparison. ``options``: the manoeuvre's
    parameters (default: ``mes_mph`` for the fishhook); ``zenoh_port``: where the
    daemon listens (default: a free loopback port), e.g. for a Foxglove bridge;
    ``live``: watch it while it runs (``Live``: in-process on the virtual bus,
    so the bridge and zenoh are on this host's loopback)."""
    from ..controllers import make_controller
    if live is not None:
        transport = "virtual"
    transport = transport or choose_transport()
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run_dir = Path(out) / f"bench-{manoeuvre}-{stamp}"
    again = 1
    while run_dir.exists():                 # two runs in the same second
        run_dir = Path(out) / f"bench-{manoeuvre}-{stamp}-{again}"
        again += 1
    run_dir.mkdir(parents=True)
    port = zenoh_port or free_loopback_port()
    opts = options if options is not None else ({"mes_mph": mes_mph} if manoeuvre == "fishhook" else {})
    man = get_manoeuvre(manoeuvre, **opts)
    pals = load_vehicle("pals")
    wall0 = time.perf_counter()
    if transport == "virtual":
        result, loop = _virtual(man, mode, pals, run_dir, progress, port, live)
        node_meta = result.meta
        bench_roll = result["roll"]
        bench_summary = summarize(result)
        result.save_npz(run_dir / "timeseries.npz")
    else:
        node_meta, daemon_log = _processes(manoeuvre, opts, mode, run_dir, transport, port)
        loop = {"log": daemon_log.strip().splitlines()[-3:],
                "recording": [str(p) for p in sorted(run_dir.glob("*.mcap"))]}
        bench_summary = node_meta["summary"]
        result = _result_from_npz(run_dir / "timeseries.npz", pals, man, bench_summary)
        bench_roll = result["roll"]
    bench_wall = time.perf_counter() - wall0
    batch = {}
    for label, config, ctl in (("passive", "passive", None), ("PALS-PID", "pals", "PID"), (mode, "pals", mode)):
        batch[label] = simulate(load_vehicle(config), man, controller=make_controller(ctl), seed=0)
    batch_summaries = {k: summarize(r) for k, r in batch.items()}
    ref = batch[mode]
    n = min(len(ref.t), len(bench_roll))
    summary = {
        "transport": transport, "manoeuvre": man.name, "mode": mode, "run_dir": str(run_dir),
        "bench": {k: bench_summary[k] for k in ("outcome", "roll_rms_deg", "roll_peak_deg", "pitch_rms_deg",
                                                "pitch_peak_deg", "two_wheel_lifts", "tip_ups", "torque_peak_nm",
                                                "actuator_energy_drawn_j", "winding_temp_max_c")
                  if k in bench_summary} | {"wheels": wheels(bench_summary)},
        "bench_vs_batch_roll_rms_ratio": _ratio(metrics.rms(bench_roll[:n]), metrics.rms(ref["roll"][:n])),
        "batch": {k: {"outcome": s["outcome"], "wheels": wheels(s), "roll_rms_deg": s["roll_rms_deg"],
                      "roll_peak_deg": s["roll_peak_deg"]} for k, s in batch_summaries.items()},
        "bus": {k: node_meta.get(k) for k in ("commands", "lockstep_misses", "command_timeouts", "crc_errors",
                                              "counter_errors", "lost")},
        "loop": loop, "wall_s": bench_wall,
    }
    from palsctl.config import load as load_config

    from . import story
    summary["daemon"] = story.ladder(sorted(run_dir.glob("*.mcap")), float(result.t[-1]))
    summary["torque"] = story.torque(result.corners("t_cmd"), result.corners("t_lss"), result.corners("mode"),
                                     load_config(run_dir / "palsctl.toml").limits.torque_nm)
    plot_run([result, batch["passive"]], run_dir / "plot.png", title=f"bench: {man.name}, {mode} over CAN")
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    return summary
