"""palsctl: the PALS controller daemon and its tools.

  palsctl busload [--bitrate 500000] [--dbc dbc/pals.dbc]   bus load of the contract

The daemon itself (run, check-config, status, record, monitor) lands with the
controller issues.
"""

from __future__ import annotations

import argparse
import sys

from .errors import PalsError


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


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="palsctl", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    bl = sub.add_parser("busload", help="bus load of dbc/pals.dbc at its cycle times (worst-case stuffing)")
    bl.add_argument("--bitrate", type=int, help="bit/s (default: 1 Mbit/s and 500 kbit/s)")
    bl.add_argument("--dbc", help="DBC file (default: the packaged dbc/pals.dbc)")
    bl.set_defaults(func=cmd_busload)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except PalsError as exc:
        print(f"palsctl: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
