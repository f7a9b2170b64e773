"""plant-sim: run the paper's manoeuvres on the simulated PALS SUV.

  plant-sim run --manoeuvre step-steer --config passive --out runs/ss
  plant-sim run --manoeuvre fishhook --mes-mph 40 --config pals --mode FF_PID
  plant-sim campaign campaigns/fishhook-robustness.toml
  plant-sim list                      manoeuvres with their parameters and duration
  plant-sim plot RUN                  a run folder, timeseries.npz, MCAP recording or candump bus.log
  plant-sim fit --from REC.mcap...    refit the compensation model from recorded drives (the daemon's telemetry)
  plant-sim envelope                  the actuator's torque-speed curves against its rating

Errors (unknown names, bad options, a palsctl or zenoh problem) are one line
and exit 2; "nothing answers" at a zenoh endpoint exits 1.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from .errors import DivergenceError, InputError, PlantSimError
from palsctl.cli import _port  # noqa: E402  (one port parser for both tools)

from palsctl.contract import contract  # noqa: E402

MODES = contract().requestable_modes      # palsctl's modes (the DBC): OFF is no torque, the others the study's schemes


def mode_label(vehicle, mode: str) -> str:
    """What a run's controller is called in tables and titles: a car without
    actuators is "passive" (it has no mode); OFF on the pals car is the bar-less car."""
    if not vehicle.configuration.actuators:
        return "passive"
    return "OFF (bar-less: zero torque)" if mode == "OFF" else mode


def _manoeuvre_options(args) -> dict:
    opts = {}
    if args.manoeuvre in ("fishhook", "j-turn"):
        opts["mes_mph"] = args.mes_mph
        opts["payload"] = args.payload
        opts["tyre"] = args.tyre
    if args.manoeuvre == "sinusoid":
        opts["frequency"] = args.frequency
        opts["amplitude"] = math.radians(args.amplitude_deg)
    return opts


def _actuator_setup(args):
    """``--fault CORNER:KIND[@START]`` (repeated) and ``--fail-safe NAME`` -> an
    ActuatorSetup (plant_sim.vehicle.faults)."""
    from .vehicle.faults import ActuatorFault, ActuatorSetup
    faults = []
    for spec in args.fault or ():
        head, _, start = spec.partition("@")
        corner, _, kind = head.partition(":")
        try:
            t0 = float(start) if start else 0.0
        except ValueError:
            raise InputError(f"--fault {spec!r}: expected CORNER:KIND[@START_S], e.g. FR:stuck@2.0") from None
        faults.append(ActuatorFault(corner.upper(), kind, t0))
    fail_safe = dict.fromkeys(contract().corners, args.fail_safe) if args.fail_safe else {}
    return ActuatorSetup(tuple(faults), fail_safe)


def _withheld(args) -> dict:
    """``--withhold MESSAGE[@START]`` (repeated): messages the controller stops receiving."""
    out = {}
    for spec in args.withhold or ():
        name, _, start = spec.partition("@")
        try:
            out[name] = float(start) if start else 0.0
        except ValueError:
            raise InputError(f"--withhold {spec!r}: expected MESSAGE[@START_S], e.g. IMU_Rate@0.5") from None
    return out


def cmd_run(args) -> int:
    from rich.console import Console

    from .scenarios.manoeuvres import get_manoeuvre
    from .vehicle.params import load_vehicle
    from .study.plot import plot_run
    from .controllers import make_controller
    from .sim import simulate
    from .study.summary import print_summary, summarize

    console = Console()
    vehicle = load_vehicle(args.config, args.payload, tyre=args.tyre)
    mode = args.mode or ("FF_PID" if vehicle.configuration.actuators else "OFF")
    if mode != "OFF" and not vehicle.configuration.actuators:
        raise InputError(f"--mode {mode}: configuration {args.config!r} has no actuators (use -c pals)")
    man = get_manoeuvre(args.manoeuvre, **_manoeuvre_options(args))
    controller = make_controller(None if mode == "OFF" else mode)
    withheld = _withheld(args)
    if withheld:
        if controller is None:
            raise InputError("--withhold: needs a controller (--mode other than OFF)")
        from palsctl.contract import contract
        unknown = set(withheld) - set(contract().input_messages) - {"Actuator_Health"}
        if unknown:
            raise InputError(f"--withhold: unknown message(s) {', '.join(sorted(unknown))}; "
                             f"known: {', '.join(contract().input_messages)}")
        controller.withheld = withheld
    diverged = None
    with console.status(f"simulating {man.name} ({man.duration:.1f} s), {mode} ..."):
        try:
            result = simulate(vehicle, man, controller=controller, actuator_model=args.actuator_model,
                              seed=args.seed, actuators=_actuator_setup(args))
        except DivergenceError as exc:      # the run up to the last good state, "indeterminate (solver)"
            diverged, result = exc, exc.result
    summary = dict(summarize(result), mode=mode_label(vehicle, mode))
    print_summary(summary, console)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        result.save_npz(out / "timeseries.npz")
        if args.csv:
            result.save_csv(out / "timeseries.csv")
        plot_run([result], out / "plot.png", title=f"{man.name}: {args.config}, {mode_label(vehicle, mode)}")
        (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
        console.print(f"wrote {out / 'timeseries.npz'}, {out / 'plot.png'}, {out / 'summary.json'}")
    if diverged is not None:
        raise diverged
    return 0


def cmd_envelope(args) -> int:
    from .study.actuator_envelope import envelope, plot, table
    from .vehicle.params import load_vehicle

    env = envelope(load_vehicle("pals"))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    plot(env, out)
    print(table(env))
    print(f"wrote {out}")
    return 0


def cmd_fit(args) -> int:
    import json

    from .study.fit import default_path, fit, write

    if args.recordings:
        return _fit_from(args)
    doc = fit()
    path = Path(args.out) if args.out else default_path()
    if args.check:
        shipped = json.loads(path.read_text())
        if shipped != doc:
            print(f"plant-sim: {path} differs from a fresh fit; run `plant-sim fit` to update it", file=sys.stderr)
            return 1
        print(f"{path}: reproduced by a fresh fit")
        return 0
    write(doc, path)
    fa = doc["fit"]
    print(f"wrote {path}")
    for axis in ("ay", "ax"):
        print(f"  {axis}: rmse [N] {fa[axis]['rmse_N']}, valid {fa[axis]['valid_range']}")
    return 0


def _fit_from(args) -> int:
    """``fit --from``: the fit on recorded bench drives, compared with the batch
    fit in the shipped calibration; ``--out`` writes a calibration with the
    recorded fit (everything else from the shipped file)."""
    from .study.fit import compare_fits, default_path, fit_recordings, write

    shipped = json.loads(default_path().read_text())
    rec = fit_recordings(args.recordings, args.source)
    diff = compare_fits(rec, shipped["fit"])
    print("runs: " + "; ".join(rec["runs"]))
    print("target: " + ("tyre-load changes from the daemon's telemetry (ride heights through the strut's "
                        "characteristic, measured torques through beta, roll-centre load transfer from ay)"
                        if rec["source"] == "telemetry" else "the plant's true tyre loads (bench only)"))
    if "target_error" in rec:
        truth = compare_fits(rec, rec["truth_fit"])
        print("the recording also holds the plant's truth: the telemetry target's error against it [N] "
              "and the two fits' model difference:")
        for axis in ("ay", "ax"):
            print(f"  {axis}: " + ", ".join(f"{c} rms {e['rms_N']:.0f} max {e['max_N']:.0f} ({100 * truth[axis][c]:.2f} %)"
                                            for c, e in rec["target_error"][axis].items()))
    worst = 0.0
    for axis in ("ay", "ax"):
        print(f"{axis}: model difference vs the batch fit (RMS, relative), and the recorded fit's RMSE [N]:")
        for c, rel in diff[axis].items():
            worst = max(worst, rel)
            print(f"  {c}: {100 * rel:5.2f} %   rmse {rec[axis]['rmse_N'][c]:8.1f} N   coefficients "
                  f"{rec[axis]['coefficients'][c]}")
    verdict = "within" if worst <= args.tolerance else "BEYOND"
    print(f"largest difference {100 * worst:.2f} %: {verdict} {100 * args.tolerance:.0f} %")
    if args.out:
        doc = dict(shipped, generated_by="plant-sim fit --from " + " ".join(map(str, args.recordings)))
        doc["fit"] = {axis: dict(shipped["fit"][axis], source=f"recorded drives ({rec['source']}): "
                                 + "; ".join(rec["runs"]),
                                 **{k: rec[axis][k] for k in ("coefficients", "rmse_N", "valid_range")})
                      for axis in ("ay", "ax")}
        write(doc, Path(args.out))
        print(f"wrote {args.out}")
    return 0 if worst <= args.tolerance or not args.check else 1


def cmd_study(args) -> int:
    import time

    from .study.report import write_report
    from .study.runs import run_all

    t0 = time.perf_counter()
    res = run_all(workers=args.workers)
    text = write_report(res, Path(args.out))
    print(text)
    print(f"study: {len(res)} runs in {time.perf_counter() - t0:.0f} s wall (not in the report); "
          f"report and figures in {args.out}/")
    return 0


def cmd_campaign(args) -> int:
    from .campaign import spec

    campaign = spec.load(args.file)
    out = Path(args.out or f"runs/campaign-{campaign.name}")
    if args.workers is not None and args.workers < 1:
        print(f"plant-sim: error: --workers: {args.workers}, expected at least 1", file=sys.stderr)
        return 2
    if args.run is not None:
        return _campaign_run(campaign, args.run, out)
    from .campaign.engine import run_campaign
    from .campaign.summary import write_summary

    print(f"campaign {campaign.name}: {campaign.runs} runs ({campaign.samples} samples x "
          f"{len(campaign.manoeuvres)} manoeuvres x {len(campaign.controllers)} controllers) into {out}/; "
          f"on {args.scheduler or 'a local Dask cluster'}")
    if args.retries < 0:
        print(f"plant-sim: error: --retries: {args.retries}, expected at least 0", file=sys.stderr)
        return 2
    try:
        res = run_campaign(campaign, out, scheduler=args.scheduler, workers=args.workers,
                           progress=not args.no_progress, fresh=args.fresh, keep_going=args.keep_going,
                           retries=args.retries, say=print)
    except KeyboardInterrupt as exc:
        from .campaign.engine import Store, Terminated

        what = "terminated (SIGTERM)" if isinstance(exc, Terminated) else "interrupted"
        print(f"\n{what}: {len(Store(out, campaign).done())} of {campaign.runs} runs saved in {out}/; "
              f"the same command resumes", file=sys.stderr)
        return 143 if isinstance(exc, Terminated) else 130
    text = write_summary(res["table"], campaign, out, res["wall_s"])
    print(text)
    rate = f", {res['runs_per_s']:.2f} runs/s after the first" if res["runs_per_s"] else ""
    print(f"campaign: {res['submitted']} runs now ({res['errored']} errored), {res['done']} already done, "
          f"{res['wall_s']:.0f} s{rate}; rows in {out}/runs.parquet, summary and figures in {out}/")
    return 0


def _campaign_run(campaign, index: int, out: Path) -> int:
    """One run of a campaign in this process: its row, time series and plot."""
    from .campaign.execute import make_row, simulate_run
    from .study.plot import plot_run

    inputs, vehicle, result, ladder = simulate_run(campaign, index)
    row = make_row(inputs, vehicle, result, ladder)
    print(json.dumps(row, indent=2, default=str))
    if hasattr(result, "save_npz"):
        folder = out / f"run-{index}"
        folder.mkdir(parents=True, exist_ok=True)
        result.save_npz(folder / "timeseries.npz")
        plot_run([result], folder / "plot.png", title=f"{campaign.name} run {index}: {row['controller']}")
        (folder / "row.json").write_text(json.dumps(row, indent=2, default=str) + "\n")
        print(f"wrote {folder}/timeseries.npz, plot.png, row.json")
    return 0


def cmd_node(args) -> int:
    import json

    import time

    import can

    from palsctl.bus.transport import BusConfig, make_bus

    from .bench.node import PlantNode, zenoh_publisher
    from .scenarios.manoeuvres import get_manoeuvre
    from .study.summary import summarize
    from .vehicle.params import load_vehicle

    opts = ({"mes_mph": args.mes_mph, "payload": args.payload, "tyre": args.tyre}
            if args.manoeuvre in ("fishhook", "j-turn") else {})
    man = get_manoeuvre(args.manoeuvre, **opts)
    vehicle = load_vehicle(args.config, args.payload, tyre=args.tyre)
    session = None
    if args.zenoh_connect:                   # before the bus: a zenoh problem leaves nothing open
        from palsctl.telemetry.endpoints import check_endpoint
        from palsctl.telemetry.zenoh_io import connect
        endpoint = check_endpoint(args.zenoh_connect, "--zenoh-connect")
        session = connect([endpoint], seconds=args.zenoh_timeout)     # the daemon may still be starting
    bus = make_bus(BusConfig(args.interface, args.channel))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        time_start = time.monotonic()
        while time.monotonic() - time_start < args.start_delay:      # give the controller time to open its bus
            bus.recv(timeout=0.05)
        node = PlantNode(vehicle, man, bus, clock=args.clock, cmd_timeout=args.cmd_timeout)
        if session is not None:
            node.publish = zenoh_publisher(session, args.vehicle_id)
            if args.wait_recorder:
                from palsctl.errors import NoPeerError
                from palsctl.telemetry.zenoh_io import wait_alive
                key = f"pals/{args.vehicle_id}/alive/recorder"
                if not wait_alive(session, key, args.zenoh_timeout):
                    raise NoPeerError(f"no recorder ({key}) at {args.zenoh_connect} after {args.zenoh_timeout:g} s")
        with can.Logger(str(out / "bus.log")) as logger:
            node.listeners.append(logger)
            result = node.run()
    finally:
        bus.shutdown()
        if session is not None:
            session.close()
    result.save_npz(out / "timeseries.npz")
    meta = dict(result.meta, summary=summarize(result))
    (out / "node.json").write_text(json.dumps(meta, indent=2, default=str))
    print(json.dumps({k: v for k, v in meta.items() if k != "summary"}))
    return 0


def _table(title: str, columns, rows, width: int | None = None):
    """A rich Table that fits the terminal (``width``: default the console's)
    by wrapping headers at words and never cutting a cell: each column is as
    wide as its longest value and its header's longest word; a table that cannot
    fit so is shown transposed (one row per column, one column per row)."""
    import shutil

    from rich.table import Table
    from rich.text import Text

    width = width or shutil.get_terminal_size((80, 24)).columns
    cells = [[str(c) for c in r] for r in rows]

    def need(heads, body):          # the narrowest table with every cell whole
        return 1 + sum(3 + max([len(w) for w in h.split()] + [len(r[k]) for r in body])
                       for k, h in enumerate(heads))
    heads = [h for h, _ in columns]
    justify = [j for _, j in columns]
    if need(heads, cells) > width and cells:
        heads, justify = ["", *(r[0] for r in cells)], ["left"] + ["right"] * len(cells)
        cells = [[h, *(r[k] for r in cells)] for k, h in enumerate(h for h, _ in columns) if k > 0]
    def number(c: str) -> bool:
        try:
            float(c)
            return True
        except ValueError:
            return False
    t = Table(title=title)
    for k, h in enumerate(heads):       # numbers whole; words whole; text may wrap between words
        widest = max([len(w) for w in h.split()]
                     + [len(r[k]) if number(r[k]) else max(map(len, r[k].split()), default=0) for r in cells])
        t.add_column(Text(h), justify=justify[k], overflow="fold", min_width=widest)
    for r in cells:
        t.add_row(*(Text(c) for c in r))         # Text: '[deg]' is a unit, not rich markup
    return t


def cmd_bench(args) -> int:
    import json

    from rich.console import Console
    from rich.text import Text

    from .bench.run import Live, run_bench
    from .bench.story import lines

    console = Console()
    if args.live and args.transport not in (None, "virtual"):
        raise PlantSimError(f"--live runs on the virtual bus (its bridge and zenoh on this host), not {args.transport}")
    live = Live(args.foxglove_port, announce=lambda line: console.print(Text(line))) if args.live else None
    zenoh_port = args.zenoh_port or (7447 if args.live else None)
    with console.status("bench: palsctl + plant node over CAN, lockstep ..."):
        s = run_bench(args.manoeuvre, args.mes_mph, args.mode, args.transport, args.out, live=live,
                      zenoh_port=zenoh_port)
    console.print(Text(f"bench: {s['manoeuvre']}, palsctl {s['mode']} over CAN ({s['transport']})", style="bold"))
    for line in lines(s):
        console.print(Text(line))
    rows = [(f"batch {k}", v["wheels"], f"{abs(v['roll_peak_deg']):.2f}", f"{v['roll_rms_deg']:.3f}")
            for k, v in s["batch"].items()]
    rows.append((f"bench: palsctl {s['mode']} over CAN", s["bench"]["wheels"],
                 f"{abs(s['bench']['roll_peak_deg']):.2f}", f"{s['bench']['roll_rms_deg']:.3f}"))
    console.print(_table(f"bench: {s['manoeuvre']} with {s['mode']} over {s['transport']}",
                         [("run", "left"), ("wheels", "left"), ("roll peak [deg]", "right"),
                          ("roll RMS [deg]", "right")], rows))
    ratio = s["bench_vs_batch_roll_rms_ratio"]
    console.print(Text(f"bench / batch roll RMS: {'- (no roll)' if ratio is None else f'{ratio:.4f}'}; "
                       f"roll peak {s['bench']['roll_peak_deg']:.2f} deg; lifts {s['bench']['two_wheel_lifts']}"))
    console.print(Text(f"bus: {json.dumps(s['bus'])}"))
    console.print(Text(f"run folder {s['run_dir']}/ (README: the run folder); {s['wall_s']:.1f} s wall"))
    return 0


def cmd_plot(args) -> int:
    from .study.plotcmd import plot

    print(f"wrote {plot(args.run)}")
    return 0


def cmd_loop(args) -> int:
    from rich.console import Console

    from .study.loop import check_stable, gains_for, identify, margins
    from .vehicle.params import load_vehicle

    axes = ("roll", "pitch") if args.axis == "both" else (args.axis,)
    chosen = {ax: gains_for(args.mode, args.gains, ax, args.kp, args.ki, args.kd, args.d_filter_hz) for ax in axes}
    for ax, g in chosen.items():         # refuse bad numbers before the identification runs
        for name, v in zip(("kp", "ki", "kd", "d_filter_hz"), g):
            if not (math.isfinite(v) and v >= 0.0) or (name == "d_filter_hz" and v <= 0.0):
                raise InputError(f"gains.{ax}.{name}: must be finite and {'positive' if name == 'd_filter_hz' else 'non-negative'}, got {v}")
    console = Console()
    vehicle = load_vehicle("pals", tyre=args.tyre)
    title = (f"{args.mode} loops, gains {args.gains}"
             + (" (edited)" if any(v is not None for v in (args.kp, args.ki, args.kd, args.d_filter_hz)) else ""))
    rows, results = [], []
    for ax in axes:
        with console.status(f"identifying the {ax} loop (multisine 0.1-60 Hz) ..."):
            plant = identify(vehicle, ax, seed=args.seed)
        m = margins(plant, *chosen[ax])
        results.append(m)
        kp, ki, kd, fd = chosen[ax]
        rows.append((ax, f"{kp:g}", f"{ki:g}", f"{kd:g}", f"{fd:g}", f"{m.phase_margin_deg:.1f}",
                     f"{m.gain_margin_db:.1f}", f"{m.peak_sensitivity:.2f}", f"{1e3 * m.delay_margin_s:.1f}",
                     f"{m.crossover_hz:.2f}", "yes" if m.stable else "NO"))
    heads = ("loop", "Kp", "Ki", "Kd", "D filter [Hz]", "PM [deg]", "GM [dB]", "Ms", "delay margin [ms]",
             "crossover [Hz]", "stable")
    console.print(_table(title, [(h, "left" if h in ("loop", "stable") else "right") for h in heads], rows))
    for m in results:
        check_stable(m, f"{args.mode} gains {args.gains}")
    return 0


def cmd_list(args) -> int:
    from .scenarios.manoeuvres import describe_all
    from .vehicle.params import configuration_names, payload_names, tyre_names

    print("manoeuvres (defaults, SI units: m/s, rad, rad/s, s, m/s^2, Hz):")
    for name, duration, params in describe_all():
        print(f"  {name:24s} {duration:7.1f} s   " + ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                                                         for k, v in params.items()))
    print("configurations: " + ", ".join(configuration_names()))
    print("payloads:       " + ", ".join(payload_names()))
    print("tyres:          " + ", ".join(tyre_names()))
    print("modes:          " + ", ".join(MODES) + "  (run --mode, bench --mode)")
    return 0


class OneLineParser(argparse.ArgumentParser):
    """Usage errors as one line naming the problem (exit 2), not a usage dump."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="plant-sim", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    run = sub.add_parser("run", help="run one manoeuvre and print its summary")
    run.add_argument("--manoeuvre", "-m", default="step-steer", help="see `plant-sim list`")
    run.add_argument("--config", "-c", default="passive", help="passive or pals")
    run.add_argument("--mode", choices=MODES, help="the controller on the pals car (default FF_PID; OFF: zero "
                     "torque, the bar-less car); the passive car has none")
    run.add_argument("--payload", default="nominal", help="nominal, light (-11 %%) or heavy (+11 %%)")
    run.add_argument("--tyre", default="road", help="road (the default) or high-grip (the first model's mu_y 1.40)")
    run.add_argument("--actuator-model", default="pmsm", help="pmsm or first-order")
    run.add_argument("--mes-mph", type=float, default=50.0, help="fishhook / j-turn entrance speed")
    run.add_argument("--frequency", type=float, default=0.6, help="sinusoid frequency [Hz]")
    run.add_argument("--amplitude-deg", type=float, default=20.0, help="sinusoid steering-wheel amplitude")
    run.add_argument("--seed", type=int, default=0, help="sensor noise seed")
    run.add_argument("--fault", action="append", metavar="CORNER:KIND[@START]",
                     help="inject an actuator fault: stuck, open or inverter (repeatable), e.g. FR:inverter@1.0")
    run.add_argument("--fail-safe", choices=("short-circuit", "open-circuit"),
                     help="every actuator's fail-safe (default: actuator.fail_safe in suv.toml)")
    run.add_argument("--withhold", action="append", metavar="MESSAGE[@START]",
                     help="the controller stops receiving MESSAGE from START s (repeatable): the degradation ladder")
    run.add_argument("--out", "-o", help="folder for timeseries.npz, plot.png, summary.json")
    run.add_argument("--csv", action="store_true", help="also write timeseries.csv")
    run.set_defaults(func=cmd_run)
    ft = sub.add_parser("fit", help="fit the compensation model and write the calibration file")
    ft.add_argument("--out", help="calibration file (default: palsctl/data/calibration.json)")
    ft.add_argument("--check", action="store_true", help="only check that a refit reproduces the file "
                    "(with --from: exit 1 if the recorded fit differs beyond --tolerance)")
    ft.add_argument("--from", dest="recordings", nargs="+", metavar="REC.mcap",
                    help="fit from recorded drives (a steady-state cornering run and constant decelerations, "
                         "each after its plant/manoeuvre marker) instead of batch runs")
    ft.add_argument("--source", choices=("telemetry", "truth"), default="telemetry",
                    help="with --from: fit the tyre-load changes derived from the daemon's telemetry (what a "
                    "vehicle records; default) or the plant's truth (a bench only)")
    ft.add_argument("--tolerance", type=float, default=0.05, help="with --from: allowed model difference [1]")
    ft.set_defaults(func=cmd_fit)
    ev = sub.add_parser("envelope", help="the actuator's torque-speed curves (controlled, short and open "
                        "circuit) against its rating: a table and a figure")
    ev.add_argument("--out", default="results/actuator_envelope.png", help="figure (PNG)")
    ev.set_defaults(func=cmd_envelope)
    st = sub.add_parser("study", help="run the paper's section IV and write results/report.md")
    st.add_argument("--out", default="results")
    st.add_argument("--workers", type=int, default=None)
    st.set_defaults(func=cmd_study)
    cp = sub.add_parser("campaign", help="robustness campaign: many closed-loop runs on Dask, Parquet + summary")
    cp.add_argument("file", help="campaign TOML (see campaigns/fishhook-robustness.toml)")
    cp.add_argument("--out", "-o", help="output folder (default runs/campaign-<name>); rerun to resume")
    cp.add_argument("--scheduler", help="an existing Dask scheduler, e.g. tcp://HOST:8786 (default: a local cluster)")
    cp.add_argument("--workers", type=int, help="local cluster worker processes (default: one per core)")
    cp.add_argument("--run", type=int, metavar="INDEX", help="only run INDEX, in this process: its row, "
                    "time series and plot (into OUT/run-INDEX/)")
    cp.add_argument("--fresh", action="store_true", help="drop the rows already in OUT and run everything")
    cp.add_argument("--no-progress", action="store_true", help="no progress bar")
    cp.add_argument("--keep-going", action="store_true", help="a run that still fails after its retries is kept "
                    "as an 'errored' row and the campaign goes on (default: the campaign stops)")
    cp.add_argument("--retries", type=int, default=2, help="times a failed run is retried, on any worker (default 2)")
    cp.set_defaults(func=cmd_campaign)
    nd = sub.add_parser("node", help="run the plant as a CAN node (the bench side of the bus)")
    nd.add_argument("--manoeuvre", "-m", default="fishhook")
    nd.add_argument("--mes-mph", type=float, default=50.0)
    nd.add_argument("--config", "-c", default="pals")
    nd.add_argument("--payload", default="nominal")
    nd.add_argument("--tyre", default="road")
    nd.add_argument("--interface", default="virtual")
    nd.add_argument("--channel", default="pals")
    nd.add_argument("--clock", default="lockstep", choices=("lockstep", "realtime"))
    nd.add_argument("--cmd-timeout", type=float, default=0.02,
                    help="zero torque after this long without a valid Rocker_Torque_Cmd [s]")
    nd.add_argument("--start-delay", type=float, default=2.0, help="wait for the controller [s]")
    nd.add_argument("--out", default="runs/node")
    nd.add_argument("--zenoh-connect", help="publish ground truth on pals/<vid>/plant/** to this endpoint")
    nd.add_argument("--zenoh-timeout", type=float, default=30.0,
                    help="wait this long for --zenoh-connect to answer (and for --wait-recorder) [s]")
    nd.add_argument("--wait-recorder", action="store_true",
                    help="start the run once a palsctl record on the same vehicle is receiving (a bench)")
    nd.add_argument("--vehicle-id", default="pals-suv")
    nd.set_defaults(func=cmd_node)
    bn = sub.add_parser("bench", help="palsctl + plant node over CAN in lockstep, with batch runs beside it")
    bn.add_argument("--manoeuvre", "-m", default="fishhook")
    bn.add_argument("--mes-mph", type=float, default=55.0,
                    help="fishhook entrance speed; 55 mph: the passive car tips up, FF-PID-non keeps its wheels down")
    bn.add_argument("--mode", default="FF_PID", choices=MODES)
    bn.add_argument("--transport", choices=("vcan", "netns", "virtual"), help="default: the best available")
    bn.add_argument("--out", default="runs")
    bn.add_argument("--live", action="store_true", help="watch it: Foxglove on ws://127.0.0.1:8765, zenoh for "
                    "palsctl monitor/echo/hz, bus.log for palsctl candump --follow; paced to real time, Ctrl-C ends it")
    bn.add_argument("--foxglove-port", type=_port, default=8765, help="with --live: the Foxglove WebSocket port")
    bn.add_argument("--zenoh-port", type=_port, help="the daemon's zenoh port on 127.0.0.1 (default: 7447 with "
                    "--live, the tools' default; else a free one)")
    bn.set_defaults(func=cmd_bench)
    pl = sub.add_parser("plot", help="plot a run folder, a timeseries.npz, an MCAP recording or a candump log")
    pl.add_argument("run")
    pl.set_defaults(func=cmd_plot)
    lp = sub.add_parser("loop", help="identify the roll and pitch loops and print their stability margins")
    lp.add_argument("--axis", choices=("roll", "pitch", "both"), default="both")
    lp.add_argument("--mode", default="PID", help="PID (PALS-PID) or FF_PID (FF-PID-non)")
    lp.add_argument("--gains", default="tuned", help="tuned (the default set) or table-ii (the paper's)")
    lp.add_argument("--kp", type=float, help="replace Kp [N m/rad] of the set")
    lp.add_argument("--ki", type=float, help="replace Ki [N m/(rad s)]")
    lp.add_argument("--kd", type=float, help="replace Kd [N m s/rad]")
    lp.add_argument("--d-filter-hz", type=float, help="replace the D term's rate filter [Hz]")
    lp.add_argument("--tyre", default="road")
    lp.add_argument("--seed", type=int, default=7, help="multisine phases and sensor noise")
    lp.set_defaults(func=cmd_loop)
    ls = sub.add_parser("list", help="manoeuvres with their parameters and duration, configurations, payloads, tyres")
    ls.set_defaults(func=cmd_list)
    return p


SIMULATES = {"run", "bench", "study", "campaign", "node", "fit", "loop"}


def compile_first() -> None:
    """On first use (numba's cache cold) say so and compile now, timed, instead
    of a silent minute inside the first run."""
    import time

    from . import numba_cache_cold
    if not numba_cache_cold():
        return
    from .campaign.engine import warm_up
    print("plant-sim: compiling the plant model with numba (first use after an install or a model edit, "
          "about 1-2 min; cached afterwards) ...", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    warm_up()
    print(f"plant-sim: compiled in {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)


def main(argv=None) -> int:
    from palsctl.errors import NoPeerError, PalsError

    args = build_parser().parse_args(argv)
    try:
        if args.command in SIMULATES:
            compile_first()
        return args.func(args)
    except NoPeerError as exc:
        print(f"plant-sim: {exc}", file=sys.stderr)
        return 1
    except (PlantSimError, PalsError) as exc:      # palsctl's errors too: the bus, the codec, zenoh
        print(f"plant-sim: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
