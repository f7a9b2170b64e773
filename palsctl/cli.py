"""palsctl: the PALS controller daemon and its tools.

  palsctl run [--config /etc/palsctl/palsctl.toml]    run the controller (systemd: Type=notify)
  palsctl check-config FILE                           validate everything `run` would refuse (exit 2)
  palsctl status [--connect EP]                       live daemons (liveliness) and their status
  palsctl mode set MODE [--vid VID]                   request a mode; prints the daemon's answer
  palsctl record [--out DIR]                          zenoh telemetry -> MCAP (retention: --keep-mb/--keep-days)
  palsctl record --until-end                          a bench run, start to the plant's end-of-run marker
  palsctl record --check FILE...                      complete recordings exit 0; truncated, damaged, foreign 1
  palsctl record --repair FILE                        rewrite a crashed recording with a summary
  palsctl export FILE.mcap --csv|--parquet            one table per topic
  palsctl monitor [--connect EP]                      live terminal dashboard
  palsctl foxglove [--port 8765]                      live Foxglove WebSocket bridge
  palsctl echo KEY / palsctl hz KEY                   a key's samples / its rate (ros2 topic echo / hz)
  palsctl candump [--channel vcan0 | --log bus.log]   the bus decoded with the DBC
  palsctl replay bus.log --daemon                     a bus.log replayed into a daemon in another process
  palsctl busload [--bitrate 500000]                  bus load of dbc/pals.dbc

Without --config every default applies: virtual bus 'pals', 500 Hz, PALS-PID,
zenoh peer listening on tcp/127.0.0.1:7447 with multicast scouting off; the
tools connect there. A tool that finds no daemon says so within 3 s (exit 1);
usage and configuration errors exit 2, each with one line naming the problem.
"""

from __future__ import annotations

import argparse
import sys
import time

START = time.monotonic()        # "nothing answers within 3 s" counts from here, start-up included

from .errors import ConfigError, NoPeerError, PalsError


def _int_in(lo: int, hi: int, what: str, unit: str = ""):
    """An argparse type: an integer in [``lo``, ``hi``]; ``what`` is what a
    non-integer is not ("a port number"), ``unit`` follows the range in the error."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{v} outside [{lo}, {hi}]{unit}")
        return v
    return parse


_bitrate = _int_in(10_000, 1_000_000, "an integer [bit/s]", " bit/s (classic CAN)")
_port = _int_in(0, 65535, "a port number")


def _mcap_file(text: str) -> str:
    """An existing file (a recording or log to read): a missing one is a usage mistake."""
    from pathlib import Path
    p = Path(text)
    if not p.exists() or p.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: {'a folder, not a file' if p.is_dir() else 'no such file'}")
    return text


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not v > 0:
        raise argparse.ArgumentTypeError(f"{v} must be > 0")
    return v


def cmd_busload(args) -> int:
    from .bus.busload import bus_load, format_table
    from .bus.codec import BusCodec

    codec = BusCodec(args.dbc)
    rates = [1_000_000, 500_000] if args.bitrate is None else [args.bitrate]
    print(format_table(codec, rates))
    _, load = bus_load(codec, rates[0])
    print(f"\nworst-case load at {rates[0] // 1000} kbit/s: {100 * load:.1f} % (<= 50 % rule: "
          f"{'ok' if load <= 0.5 else 'EXCEEDED'})")
    return 0


def cmd_run(args) -> int:
    from . import config as cfgmod
    from .runtime.daemon import Daemon
    from .runtime.journal import setup_logging

    setup_logging()
    cfg = cfgmod.load(args.config)
    preflight(cfg)                  # refuse what would only fail after the bus is open
    daemon = Daemon(cfg, idle_exit=args.idle_exit)
    daemon.install_signal_handlers()
    return daemon.run(max_cycles=args.cycles)


def preflight(cfg) -> None:
    """What `palsctl run` would refuse beyond the file's own fields (the trigger
    message and the endpoints are checked when it is loaded): the zenoh json5
    file and the TLS and user files it names."""
    from .telemetry.endpoints import check_zenoh_file

    if cfg.telemetry.enabled and cfg.telemetry.zenoh_config:
        check_zenoh_file(cfg.telemetry.zenoh_config)


def cmd_check_config(args) -> int:
    from . import config as cfgmod
    from .runtime.daemon import load_calibration_for

    cfg = cfgmod.load(args.file)
    preflight(cfg)
    cal = load_calibration_for(cfg)
    tel = cfg.telemetry
    print(f"{args.file}: valid. vehicle {cfg.vehicle_id}, bus {cfg.bus.interface}/{cfg.bus.channel}, "
          f"{cfg.loop.rate_hz:.0f} Hz {cfg.loop.clock} clock, mode {cfg.control.mode}, "
          f"calibration {'loaded' if cal else 'none (PID/OFF only)'}, zenoh "
          + ("off" if not tel.enabled else tel.zenoh_config or ", ".join(tel.listen + tel.connect)))
    return 0


def _endpoints(args, cfg) -> list[str]:
    from .telemetry.endpoints import check_endpoint

    if args.connect:
        return [check_endpoint(args.connect, "--connect")]
    return list(cfg.telemetry.connect or cfg.telemetry.listen)


def _client(args):
    """(configuration, endpoints, zenoh session) of a tool, or a one-line error."""
    from . import config as cfgmod
    from .telemetry.zenoh_io import connect

    cfg = cfgmod.load(args.config)
    eps = _endpoints(args, cfg)
    return cfg, eps, connect(eps, args.zenoh_config or "", seconds=args.wait, since=START)


def cmd_status(args) -> int:
    import json

    from .telemetry.zenoh_io import live_vehicles, query

    cfg, eps, session = _client(args)
    with session:
        vids = live_vehicles(session, timeout=args.timeout)
        wanted = [v for v in vids if args.vid in (None, v)]
        if not wanted:
            print(f"palsctl: no live daemon{'' if args.vid is None else ' for ' + args.vid} at {', '.join(eps)}"
                  + (f" (live: {', '.join(vids)})" if vids else ""), file=sys.stderr)
            return 1
        print(f"{len(wanted)} live daemon(s) at {', '.join(eps)}: {', '.join(wanted)}", file=sys.stderr)
        for vid in wanted:
            for st in query(session, f"pals/{vid}/status", timeout=args.timeout):
                print(json.dumps(dict(st, vehicle_id=vid)))
    return 0


def cmd_mode(args) -> int:
    from .contract import contract
    from .telemetry.mode_request import request_mode

    modes = contract().requestable_modes
    if args.mode not in modes:
        raise ConfigError(f"mode: {args.mode!r} not one of {', '.join(modes)}")
    cfg, eps, session = _client(args)
    with session:
        ack = request_mode(session, args.vid or cfg.vehicle_id, args.mode, args.timeout, where=", ".join(eps))
    print(ack.message, file=sys.stdout if ack.accepted else sys.stderr)
    return 0 if ack.accepted else 1


def cmd_record(args) -> int:
    import json
    from pathlib import Path

    from . import config as cfgmod
    from .runtime.journal import setup_logging
    from .telemetry import recorder

    if args.check:
        bad = 0
        for path in args.check:
            summary = recorder.check(path)
            print(json.dumps(summary, indent=2))
            for p in summary["problems"]:
                print(f"palsctl: {path}: {p}", file=sys.stderr)
            bad += bool(summary["problems"])
        return 1 if bad else 0
    if args.repair:
        n = recorder.repair(args.repair)
        print(f"{args.repair}: rewritten with a summary section, {n} messages kept")
        return 0
    setup_logging()
    cfg = cfgmod.load(args.config)
    eps = _endpoints(args, cfg)
    rec = recorder.Recorder(cfg.telemetry, args.vid or cfg.vehicle_id, Path(args.out),
                            rotate_bytes=int(args.rotate_mb * 2**20), rotate_seconds=args.rotate_s, connect=eps,
                            wait=args.wait, since=START,
                            keep_bytes=None if args.keep_mb is None else int(args.keep_mb * 2**20),
                            keep_seconds=None if args.keep_days is None else args.keep_days * 86400.0)
    why = recorder.run(rec, args.seconds, until_end=args.until_end, linger=args.linger)
    print(json.dumps({"files": [str(f) for f in rec.files], "messages": rec.received, "stopped_on": why,
                      "deleted": [str(f) for f in rec.pruned]}))
    return 0


def cmd_export(args) -> int:
    from .telemetry.export import export

    fmt = "parquet" if args.parquet else "csv"
    for path, rows in export(args.file, fmt, args.out):
        print(f"wrote {path} ({rows} rows)")
    return 0


def cmd_monitor(args) -> int:
    from .telemetry.monitor import run

    cfg, eps, session = _client(args)
    state = run(session, args.vid or cfg.vehicle_id, seconds=args.seconds, once=args.once)
    return 0 if state.latest else 1


def cmd_foxglove(args) -> int:
    import logging
    import threading

    from .telemetry.foxglove_bridge import FoxgloveBridge

    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    cfg, eps, session = _client(args)
    try:
        from .telemetry.foxglove_bridge import DAEMON_KEYS
        bridge = FoxgloveBridge(session, args.vid or "*", args.host, args.port,
                                advertise={args.vid or cfg.vehicle_id: DAEMON_KEYS})
    except RuntimeError as exc:         # the SDK's error for a port in use or a bad host
        session.close()
        raise PalsError(f"foxglove: cannot serve on {args.host}:{args.port}: {exc}") from None
    print(f"Foxglove: open ws://{args.host}:{bridge.port} (Open connection -> Foxglove WebSocket); "
          f"bridging pals/{args.vid or '*'}/** from {', '.join(eps)}", flush=True)
    stop = threading.Event()
    import signal
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        stop.wait(args.seconds)
    except KeyboardInterrupt:
        pass
    finally:
        bridge.close()
        session.close()
    print(f"forwarded {bridge.forwarded} messages on {len(bridge.channels)} channels")
    return 0


def _key_session(args):
    """(session, key expression) for the ``echo``/``hz`` tools' KEY and --vid."""
    from .telemetry.tools import key_expr

    cfg, _, session = _client(args)
    return session, key_expr(args.key, args.vid or cfg.vehicle_id)


def cmd_echo(args) -> int:
    from .telemetry.tools import echo

    session, expr = _key_session(args)
    with session:
        n = echo(session, expr, count=args.count, seconds=args.seconds)
    if n == 0 and args.seconds is not None:
        print(f"palsctl: no sample on {expr} in {args.seconds:g} s", file=sys.stderr)
        return 1
    return 0


def cmd_hz(args) -> int:
    from .telemetry.tools import hz

    session, expr = _key_session(args)
    with session:
        seen = hz(session, expr, seconds=args.seconds, every=args.every)
    return 0 if seen or args.seconds is None else 1


def cmd_candump(args) -> int:
    from . import config as cfgmod
    from .bus.codec import BusCodec
    from .bus.transport import BusConfig, make_bus
    from .telemetry.tools import candump_bus, candump_log

    codec = BusCodec(args.dbc)
    names = set(args.message or ())
    unknown = names - {m.name for m in codec.messages}
    if unknown:
        raise ConfigError(f"--message: {', '.join(sorted(unknown))} not in the DBC")
    if args.log:
        candump_log(codec, args.log, follow=args.follow, seconds=args.seconds, names=names)
        return 0
    cfg = cfgmod.load(args.config)
    bus_cfg = BusConfig(args.interface or cfg.bus.interface, args.channel or cfg.bus.channel, cfg.bus.bitrate)
    bus = make_bus(bus_cfg)
    try:
        candump_bus(codec, bus, seconds=args.seconds, names=names)
    finally:
        bus.shutdown()
    return 0


def cmd_replay(args) -> int:
    import json

    from .bus import replay as rp
    from .bus.codec import BusCodec

    codec = BusCodec(args.dbc)
    if args.daemon:
        if args.interface or args.channel or args.wait_for:
            raise ConfigError("--daemon starts its own daemon on a private bus: no --interface, --channel, --wait-for")
        r = rp.replay_into_daemon(args.log, args.speed, args.mode)
        if r["returncodes"][1] != 0 or r["daemon"] is None:
            print(f"palsctl: error: replay --daemon failed (exit codes daemon {r['returncodes'][0]}, replay "
                  f"{r['returncodes'][1]}): {(r['stderr'][1] or r['stderr'][0]).strip().splitlines()[-1:]}",
                  file=sys.stderr)
            return 1
        print("\n".join(rp.summary_lines(r)))
        print("daemon: " + r["daemon"]["line"])
        return 0
    from . import config as cfgmod
    from .bus.transport import BusConfig, make_bus

    cfg = cfgmod.load(args.config)
    bus_cfg = BusConfig(args.interface or cfg.bus.interface, args.channel or cfg.bus.channel, cfg.bus.bitrate)
    if bus_cfg.interface == "virtual":
        raise ConfigError("replay onto the virtual bus reaches nothing outside this process: --daemon, or a "
                          "bus another process shares (--interface socketcan --channel vcan0)")
    if args.wait_for:
        rp.wait_for_daemon(args.wait_for)
    bus = make_bus(bus_cfg)
    try:
        sent = rp.replay(codec, bus, args.log, args.speed)
    finally:
        bus.shutdown()
    print(json.dumps(sent) if args.json else
          f"replayed {sum(sent.values())} frames: " + ", ".join(f"{n} {k}" for n, k in sorted(sent.items())))
    return 0


def _tool(sub, name, help_, func, vid=True):
    """A subcommand that talks to a daemon over zenoh."""
    p = sub.add_parser(name, help=help_)
    p.add_argument("--config", "-c", help="the daemon's configuration (vehicle id, zenoh endpoints)")
    p.add_argument("--connect", help="zenoh endpoint of the daemon (default: the configuration's, "
                   "tcp/127.0.0.1:7447)")
    p.add_argument("--zenoh-config", help="a zenoh json5 client file (TLS, user/password) instead of --connect")
    p.add_argument("--wait", type=_positive, default=3.0, help="give up when nothing answers for this long [s] "
                   "(longer for a daemon that is still starting)")
    if vid:
        p.add_argument("--vid", help="vehicle id (default: the configuration's)")
    p.set_defaults(func=func)
    return p


class OneLineParser(argparse.ArgumentParser):
    """Usage errors as one line naming the problem (exit 2), not a usage dump."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="palsctl", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    run = sub.add_parser("run", help="run the controller daemon")
    run.add_argument("--config", "-c", help="TOML configuration (default: built-in bench defaults)")
    run.add_argument("--cycles", type=int, help="stop after this many cycles (tests, benchmarks)")
    run.add_argument("--idle-exit", type=float, help="with clock = frame: stop after this many seconds "
                     "without a trigger frame (a bench's end)")
    run.set_defaults(func=cmd_run)
    cc = sub.add_parser("check-config", help="validate a configuration, its calibration and its zenoh files")
    cc.add_argument("file")
    cc.set_defaults(func=cmd_check_config)
    stp = _tool(sub, "status", "live daemons (liveliness) and their status, one JSON line each", cmd_status)
    stp.add_argument("--timeout", type=_positive, default=2.0, help="[s]")
    mo = sub.add_parser("mode", help="control a running daemon")
    mosub = mo.add_subparsers(dest="action", required=True, parser_class=OneLineParser)
    ms = _tool(mosub, "set", "request a mode (OFF, PID, FF_PID, FF_SS_PID) and print the daemon's answer", cmd_mode)
    ms.add_argument("mode")
    ms.add_argument("--timeout", type=_positive, default=3.0, help="wait this long for the answer [s]")
    rc = _tool(sub, "record", "record the daemon's zenoh telemetry to MCAP (opens in Foxglove)", cmd_record)
    rc.add_argument("--out", default="recordings")
    rc.add_argument("--seconds", type=_positive, help="stop after this long of wall time (default: until SIGTERM)")
    rc.add_argument("--until-end", action="store_true",
                    help="stop on the bench plant's end-of-run marker (plant/summary), after --linger")
    rc.add_argument("--linger", type=_positive, default=1.0,
                    help="with --until-end: keep recording this long after the marker [s] (messages on their way)")
    rc.add_argument("--rotate-mb", type=_positive, default=256.0, help="start a new file at this size [MiB]")
    rc.add_argument("--rotate-s", type=_positive, default=3600.0, help="start a new file at this age [s]")
    rc.add_argument("--keep-mb", type=_positive, help="retention: delete the oldest recordings beyond this [MiB]")
    rc.add_argument("--keep-days", type=_positive, help="retention: delete recordings older than this [days]")
    rc.add_argument("--check", nargs="+", metavar="FILE", type=_mcap_file,
                    help="summarise recordings; exit 0 only if all are complete MCAP with the daemon's topics")
    rc.add_argument("--repair", metavar="FILE", type=_mcap_file, help="rewrite a crashed recording with a summary section")
    ex = sub.add_parser("export", help="an MCAP recording as one CSV or Parquet table per topic")
    ex.add_argument("file", type=_mcap_file)
    fmt = ex.add_mutually_exclusive_group(required=True)
    fmt.add_argument("--csv", action="store_true")
    fmt.add_argument("--parquet", action="store_true")
    ex.add_argument("--out", help="folder (default: FILE without .mcap)")
    ex.set_defaults(func=cmd_export)
    mon = _tool(sub, "monitor", "live terminal dashboard of a running daemon (zenoh)", cmd_monitor)
    mon.add_argument("--seconds", type=_positive, help="run this long (default: until Ctrl-C)")
    mon.add_argument("--once", action="store_true", help="print one snapshot as soon as the daemon's status and "
                     "telemetry have come, waiting at most --seconds")
    fx = _tool(sub, "foxglove", "bridge pals/<vid>/** to Foxglove's WebSocket protocol (foxglove-sdk)",
               cmd_foxglove)
    fx.add_argument("--host", default="127.0.0.1", help="address to serve on")
    fx.add_argument("--port", type=_port, default=8765, help="port to serve on (0: any free port)")
    fx.add_argument("--seconds", type=_positive, help="stop after this long (default: until SIGTERM/Ctrl-C)")
    ec = _tool(sub, "echo", "print every sample of a key as one JSON line (ros2 topic echo)", cmd_echo)
    ec.add_argument("key", metavar="KEY", help="e.g. telemetry/estimate, status, events, plant/truth, telemetry/*")
    ec.add_argument("-n", "--count", type=int, help="stop after this many samples")
    ec.add_argument("--seconds", type=_positive, help="stop after this long (exit 1 if nothing came)")
    hzp = _tool(sub, "hz", "rate of a key on the producer's clock and on receipt (ros2 topic hz)", cmd_hz)
    hzp.add_argument("key", metavar="KEY", help="e.g. telemetry/estimate, telemetry/*, plant/truth")
    hzp.add_argument("--seconds", type=_positive, help="stop after this long (default: until Ctrl-C)")
    hzp.add_argument("--every", type=_positive, default=1.0, help="print every this many seconds")
    cd = sub.add_parser("candump", help="frames of a bus or a candump log, decoded with the DBC")
    cd.add_argument("--config", "-c", help="the daemon's configuration: its [bus] (default: virtual 'pals')")
    cd.add_argument("--interface", help="python-can interface, e.g. socketcan (default: the configuration's)")
    cd.add_argument("--channel", help="e.g. vcan0, can0 (default: the configuration's)")
    cd.add_argument("--log", type=_mcap_file, metavar="FILE", help="a candump log instead of a bus, e.g. a bench's bus.log")
    cd.add_argument("--follow", action="store_true", help="with --log: keep reading as the file grows")
    cd.add_argument("--message", "-m", action="append", help="only this message (repeatable)")
    cd.add_argument("--seconds", type=_positive, help="stop after this long (default: until Ctrl-C or the log's end)")
    cd.add_argument("--dbc", help="DBC file (default: the packaged dbc/pals.dbc)")
    cd.set_defaults(func=cmd_candump)
    rp = sub.add_parser("replay", help="play a candump log (a bench's bus.log) back onto a bus, to a daemon")
    rp.add_argument("log", type=_mcap_file, metavar="LOG", help="candump log, e.g. runs/bench-.../bus.log")
    rp.add_argument("--daemon", action="store_true", help="start a daemon in another process on a private bus "
                    "(vcan0, else udp_multicast in a private netns) and replay into it; prints what it decoded")
    rp.add_argument("--mode", help="with --daemon: the daemon's mode (default: the shipped default)")
    rp.add_argument("--config", "-c", help="the configuration whose [bus] to replay onto (default: virtual 'pals')")
    rp.add_argument("--interface", help="python-can interface, e.g. socketcan (default: the configuration's)")
    rp.add_argument("--channel", help="e.g. vcan0 (default: the configuration's)")
    rp.add_argument("--speed", type=_positive, default=1.0, help="replay this many times faster than recorded")
    rp.add_argument("--wait-for", metavar="ENDPOINT", help="start once a daemon is alive at this zenoh endpoint")
    rp.add_argument("--json", action="store_true", help="print the frames sent per message as JSON")
    rp.add_argument("--dbc", help="DBC file (default: the packaged dbc/pals.dbc)")
    rp.set_defaults(func=cmd_replay)
    bl = sub.add_parser("busload", help="bus load of dbc/pals.dbc at its cycle times (worst-case stuffing)")
    bl.add_argument("--bitrate", type=_bitrate, help="bit/s (default: 1 Mbit/s and 500 kbit/s)")
    bl.add_argument("--dbc", help="DBC file (default: the packaged dbc/pals.dbc)")
    bl.set_defaults(func=cmd_busload)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except NoPeerError as exc:
        print(f"palsctl: {exc}", file=sys.stderr)
        return 1
    except PalsError as exc:
        print(f"palsctl: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:             # `palsctl candump --log bus.log | head`: the reader is done
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:
        if exc.filename is None:        # not a file mistake: a real failure, with its traceback
            raise
        print(f"palsctl: error: {exc.filename}: {exc.strerror}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
