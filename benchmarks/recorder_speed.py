"""Recorder figures (issue 6). Prints figures; asserts nothing.

  .venv/bin/python benchmarks/recorder_speed.py [--seconds 600]

`palsctl run` publishing telemetry at the loop's full 500 Hz (estimate, torque,
loop, plus status and events) and `palsctl record` subscribed over loopback
zenoh: samples offered / published by the daemon vs recorded, the recorder's
peak RSS, and MB per minute of MCAP.
"""

from __future__ import annotations

import argparse
import json
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def rss_mb(pid: int) -> float:
    try:
        for line in open(f"/proc/{pid}/status"):
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return 0.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=600.0)
    args = ap.parse_args()
    from palsctl.telemetry.zenoh_io import free_loopback_port
    port = free_loopback_port()
    bindir = Path(sys.executable).parent
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "c.toml"
        cfg.write_text(f'[bus]\nchannel = "recbench"\n[telemetry]\nlisten = ["tcp/127.0.0.1:{port}"]\n'
                       f'rate_hz = 500\nqueue_size = 4096\n')
        d = subprocess.Popen([str(bindir / "palsctl"), "run", "--config", str(cfg)], stderr=subprocess.PIPE, text=True)
        r = None
        try:
            time.sleep(2.0)
            r = subprocess.Popen([str(bindir / "palsctl"), "record", "--connect", f"tcp/127.0.0.1:{port}",
                                  "--out", tmp, "--seconds", str(args.seconds)], stdout=subprocess.PIPE,
                                 stderr=subprocess.DEVNULL, text=True)
            peak, first = 0.0, None
            t0 = time.monotonic()
            while r.poll() is None:
                time.sleep(1.0)
                m = rss_mb(r.pid)
                peak = max(peak, m)
                if first is None and time.monotonic() - t0 > 10:
                    first = m
            out, _ = r.communicate()
            d.send_signal(signal.SIGTERM)
            _, err = d.communicate(timeout=30)
            info = json.loads(out.strip().splitlines()[-1])
            size = sum(Path(f).stat().st_size for f in info["files"]) / 2**20
        finally:                      # Ctrl-C: no daemon or recorder left behind
            for p in (r, d):
                if p is not None and p.poll() is None:
                    p.terminate()
                    p.wait(timeout=30)
        from palsctl.telemetry.recorder import read_messages
        last, missing = {}, 0
        for f in info["files"]:
            for topic, _, _, payload in read_messages(f):
                seq = json.loads(payload).get("seq")
                if seq is not None and topic in last:
                    missing += max(0, seq - last[topic] - 1)
                last[topic] = seq
    stats = re.search(r"offered (\d+), dropped (\d+), published (\d+)", err)
    offered, dropped, published = (int(x) for x in stats.groups()) if stats else (0, 0, 0)
    print(f"{args.seconds:.0f} s of telemetry at 500 Hz: daemon offered {offered}, dropped in its queue {dropped}, "
          f"published {published}; recorder wrote {info['messages']} messages, "
          f"{missing} missing inside its window (sequence gaps)")
    print(f"recorder RSS: {first or 0:.0f} MB after 10 s, peak {peak:.0f} MB; MCAP {size:.1f} MB "
          f"= {size / (args.seconds / 60):.2f} MB/min")


if __name__ == "__main__":
    main()
