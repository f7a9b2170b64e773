"""Bus figures (issue 3). Prints medians; asserts nothing.

  .venv/bin/python benchmarks/bus_speed.py [--seconds 60]

1. encode + protect and decode + check of one frame (every message of the
   contract, 20 000 frames each): median and p99 per frame;
2. the full default message set with every cycle time scaled to 1 ms, between
   two processes over udp_multicast in a private network namespace: frames,
   loss, CRC/counter errors and CPU use of each side.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time

import numpy as np

from palsctl.bus.codec import BusCodec
from palsctl.bus.netns import netns_available, run_in_netns
from palsctl.bus.receive import Receiver, RxLimits, Transmitter


def codec_speed(n: int = 20000) -> None:
    codec = BusCodec()
    enc, dec = [], []
    for spec in codec.messages:
        tx = Transmitter(codec)
        rx = Receiver(codec, (spec.name,), RxLimits())
        values = {s: 0.3 * (lo + hi) + 0.1 for s, (lo, hi) in spec.limits.items()}
        frames = []
        for _ in range(n):
            t0 = time.perf_counter_ns()
            frames.append(tx.payload(spec.name, values))
            enc.append(time.perf_counter_ns() - t0)
        for f in frames:
            t0 = time.perf_counter_ns()
            rx.on_frame(spec.frame_id, f, 0.0)
            dec.append(time.perf_counter_ns() - t0)
    enc, dec = np.array(enc) / 1000, np.array(dec) / 1000
    print(f"encode + protect: median {np.median(enc):.2f} us, p99 {np.percentile(enc, 99):.2f} us "
          f"({len(enc)} frames)")
    print(f"decode + check:   median {np.median(dec):.2f} us, p99 {np.percentile(dec, 99):.2f} us")


def kilohertz(seconds: float) -> None:
    if not netns_available():
        print("1 kHz run skipped: cannot create a network namespace (needs root)")
        return
    codec = BusCodec()
    py = sys.executable
    peer = [py, "-m", "palsctl.bus.peer", "--interface", "udp_multicast", "--seconds", str(seconds),
            "--period", "0.001"]
    with tempfile.TemporaryDirectory() as tmp:
        r = run_in_netns([peer + ["--node", "PLANT", "--node", "BENCH"], peer + ["--node", "PALSCTL"]],
                         timeout=seconds + 60, workdir=tmp)
    if r.returncodes != [0, 0]:
        print("1 kHz run failed:", r.stderr)
        return
    for out in r.stdout:
        rep = json.loads(out)
        got = sum(rep["received"].values())
        print(f"side {'+'.join(rep['nodes']):<12} sent {rep['sent']:>7} frames, received {got:>7}, "
              f"lost {rep['lost']}, crc {rep['crc_errors']}, counter {rep['counter_errors']}, "
              f"CPU {rep['cpu_percent']:.1f} % of one core")
    print(f"(all {len(codec.messages)} messages at 1 ms for {seconds:.0f} s, udp_multicast in a netns)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=60.0)
    args = ap.parse_args()
    codec_speed()
    kilohertz(args.seconds)


if __name__ == "__main__":
    main()
